"""``python -m leaderboard build``: ``LEADERBOARD.md`` and a static page, ``site/index.html``, from the scored results.

The input is what ``python -m leaderboard score`` stores in ``leaderboard/results/``:

- ``summary.csv``, one row per (preset, learner, metric): ``preset, learner, kind, n_seeds, metric, mean, low,
  high``, where ``kind`` is ``learner``, ``submitted`` (an outside run that ``submit`` validated and replayed) or
  ``reference`` (spec 4.4: the planner is the ceiling, greedy-reactive
  what local sensing gives without learning; random search is scored as a learner, the floor) and
  ``low, high`` the bootstrap 95 % interval over seeds (empty where there is none, e.g. a budget a run did not
  reach, or a reference row that has only ``best_refined_end``);
- ``runs.csv`` (optional), one row per run: every column shown as stored on the page (a folded table per
  preset), and the number of runs and env versions per preset in both outputs;
- ``figures/*.png``, shown in name order with a caption for the known names (the file name otherwise);
- ``claims.csv`` (optional): the paper's claims tested on the stored results (``leaderboard.claims``), shown as a
  table of their verdicts and evidence.

Both outputs show what is stored, nothing recomputed: per preset, one table with a row per learner, sorted by
the best refined fraction at the largest frame budget that every learner of the preset reached (so that rows
are compared at equal frames; ``best_refined_end`` when there is no such budget), reference rows last and
marked; a column per stored metric, each cell the mean over seeds and its interval, and the number of seeds of
the row (a cell with a different number of seeds says so). Then the ladder (``ladder_table``): a row per rung
of either task family, a column per learner meant for every rung (``LADDER_LEARNERS``), each cell the mean best
refined fraction at the end of the runs; ``--readme`` writes it into a README's ``ladder`` block too.

``site/index.html`` is self-contained: inline CSS and JavaScript, no external URL, the figures copied into
``site/figures/`` and referenced relatively, so it opens from the disk (``file://``) with no server; its
Content-Security-Policy lets the browser load nothing else (an attempt would be an error in the console). A click on
a column header sorts the table (numbers numerically, missing values last; reference rows stay below the
learners); every cell carries the raw values in data attributes (``data-value`` the mean, ``data-low``,
``data-high``, ``data-n-seeds``; rows ``data-learner`` and ``data-kind``). The files carry no time: the same
results build the same bytes (``stamp`` adds a line of text, e.g. a commit, when wanted). ``--screenshot``
opens the built page in a headless Chromium (:mod:`leaderboard.browser`), fails if an image did not load or the
console shows an error, and saves ``site/screenshot.png`` next to the page.

``add_arguments(parser)`` and ``run(args)`` are the ``build`` subcommand of ``python -m leaderboard``;
``main(argv)`` runs it alone.
"""

from __future__ import annotations

import argparse
import html
import math
import numbers
import os
import re
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import pandas as pd

from leaderboard.claims import CLAIM_COLUMNS
from leaderboard.figures import figure_caption
from leaderboard.score import REFINED_COLUMNS, SUMMARY_COLUMNS, past_budget
from mining_env.config import PRESETS, WHOLE_MAP_SUFFIX
from moiim.run.storage import write_bytes_atomic

KINDS = ("learner", "submitted", "reference")
"""The package's learners (what ``sweep`` produced), outside runs (``submit``: replayed, marked), reference rows."""
BUDGET_COLUMNS = REFINED_COLUMNS[:-1]
"""The fixed frame budgets of the refined fraction, smallest first (``best_refined_end`` is the last column)."""

ROLES = {"planner": "ceiling", "greedy-reactive": "no learning", "random-search": "floor"}
"""What the reference rows (and random search) stand for, shown beside their name (spec 4.4)."""


# Formats of a value ``x`` of a cell whose mean is ``mean`` (an interval is written with the mean's decimals).
def _percent(x: float, mean: float) -> str:
    return f"{100 * x:.1f}"


def _fixed(digits: int) -> Callable[[float, float], str]:
    return lambda x, mean: f"{x:.{digits}f}"


def _significant(x: float, mean: float) -> str:
    """Three significant digits of the mean, e.g. 0.128, 0.00412, 12.3; the same decimals for its interval."""
    magnitude = math.floor(math.log10(abs(mean))) if mean and math.isfinite(mean) else 0
    return f"{x:.{min(max(2 - magnitude, 0), 12)}f}"


def _millions(x: float, mean: float) -> str:
    return f"{x / 1e6:.2f}"


@dataclass(frozen=True)
class Column:
    metric: str
    title: str
    format: Callable[[float, float], str]
    interval: bool = True


COLUMNS = (
    Column("frames", "frames (M)", _millions, interval=False),
    Column("best_refined_0.5M", "refined at 0.5 M (%)", _percent),
    Column("best_refined_1.0M", "refined at 1.0 M (%)", _percent),
    Column("best_refined_1.5M", "refined at 1.5 M (%)", _percent),
    Column("best_refined_end", "refined at the end (%)", _percent),
    Column("hypervolume", "hypervolume", _fixed(3)),
    Column("expected_utility", "expected utility", _fixed(3)),
    Column("cardinality", "front size", _fixed(1)),
    Column("action_variance", "action variance", _significant),
)
"""The metrics of ``summary.csv`` in table order; a stored metric not listed here gets a column after them."""

@dataclass(frozen=True)
class Cell:
    mean: float
    low: float
    high: float
    n_seeds: int


@dataclass(frozen=True)
class Row:
    learner: str
    kind: str
    seeds: int
    cells: dict


@dataclass(frozen=True)
class Table:
    preset: str
    rows: list
    sort_metric: str


@dataclass(frozen=True)
class Figure:
    name: str
    caption: str
    data: bytes
    width: int
    height: int


def _finite(x: float) -> bool:
    return x is not None and not (isinstance(x, float) and math.isnan(x))


def _number(text: str) -> float:
    """A stored number, parsed exactly (Python's ``float``); empty or ``nan`` is NaN."""
    text = text.strip()
    return math.nan if text.lower() in ("", "nan") else float(text)


def _typed(column: pd.Series) -> pd.Series:
    """A column of strings as integers, else as floats (parsed exactly), else left as text."""
    for parse in (int, _number):
        try:
            return column.map(parse)
        except ValueError:
            continue
    return column


def _read_csv(path: Path) -> pd.DataFrame:
    """Every field as the text stored; numbers are parsed by :func:`_typed`, so that a mean is the exact value
    written (pandas's fast parser may differ in the last digit) and a name like ``NA`` stays a name."""
    return pd.read_csv(path, dtype=str, keep_default_na=False)


def load_summary(path: str | os.PathLike) -> pd.DataFrame:
    """``summary.csv``, checked: the columns, kinds, one row per (preset, learner, metric), one kind per
    learner and preset."""
    path = Path(path)
    frame = _read_csv(path)
    missing = [c for c in SUMMARY_COLUMNS if c not in frame.columns]
    if missing:
        raise ValueError(f"{path}: missing columns {missing}; expected {list(SUMMARY_COLUMNS)}")
    for c in ("n_seeds", "mean", "low", "high"):
        try:
            frame[c] = frame[c].map(_number)
        except ValueError as error:
            raise ValueError(f"{path}: column {c!r} holds a value that is not a number ({error})") from None
    bad = sorted(set(frame["kind"]) - set(KINDS))
    if bad:
        raise ValueError(f"{path}: kind {bad[0]!r} is invalid: expected one of {list(KINDS)}")
    duplicated = frame.duplicated(["preset", "learner", "metric"])
    if duplicated.any():
        first = frame[duplicated].iloc[0]
        raise ValueError(f"{path}: more than one row for preset {first['preset']!r}, learner "
                         f"{first['learner']!r}, metric {first['metric']!r}")
    kinds = frame.groupby(["preset", "learner"])["kind"].nunique()
    if (kinds > 1).any():
        preset, learner = kinds[kinds > 1].index[0]
        raise ValueError(f"{path}: learner {learner!r} on preset {preset!r} is both a learner and a reference")
    return frame


def columns_of(summary: pd.DataFrame) -> list[Column]:
    """The columns the stored metrics fill: those of :data:`COLUMNS` in order, then any other metric."""
    stored = set(summary["metric"])
    known = [c for c in COLUMNS if c.metric in stored]
    extra = sorted(stored - {c.metric for c in COLUMNS})
    return known + [Column(m, m, _significant) for m in extra]


def _has(row: Row, metric: str) -> bool:
    return metric in row.cells and _finite(row.cells[metric].mean)


def _has_budget(row: Row) -> bool:
    return any(_has(row, metric) for metric in BUDGET_COLUMNS)


def sort_metric(rows: Sequence[Row]) -> str:
    """The largest budget at which every learner row has a mean (``best_refined_end`` if there is none). A row with
    no value at any budget (a run started from another run's networks, whose frames begin past them) does not
    count: it sorts after the rows that have one."""
    learners = [r for r in rows if r.kind == "learner"] or [r for r in rows if r.kind != "reference"] or list(rows)
    learners = [r for r in learners if _has_budget(r)] or learners
    for metric in reversed(BUDGET_COLUMNS):
        if learners and all(_has(r, metric) for r in learners):
            return metric
    return "best_refined_end"


def _sorted(rows: list[Row], metric: str) -> list[Row]:
    def key(row: Row):
        cell = row.cells.get(metric)
        value = cell.mean if cell is not None and _finite(cell.mean) else None
        return (row.kind == "reference", value is None, -(value or 0.0), row.learner)  # submitted among learners

    return sorted(rows, key=key)


def tables_of(summary: pd.DataFrame) -> list[Table]:
    """One :class:`Table` per preset (in name order), its rows sorted as the module docstring says."""
    tables = []
    for preset, group in sorted(summary.groupby("preset", sort=False), key=lambda item: item[0]):
        rows = []
        for learner, cells in group.groupby("learner", sort=False):
            by_metric = {r.metric: Cell(float(r.mean), float(r.low), float(r.high),
                                        int(r.n_seeds) if _finite(r.n_seeds) else 0)
                         for r in cells.itertuples(index=False)}
            rows.append(Row(str(learner), str(cells["kind"].iloc[0]),
                            max((c.n_seeds for c in by_metric.values()), default=0), by_metric))
        metric = sort_metric(rows)
        tables.append(Table(str(preset), _sorted(rows, metric), metric))
    return tables


def load_figures(directory: Path) -> list[Figure]:
    """The PNGs of ``directory`` in name order, with their captions and pixel sizes (from the PNG header)."""
    figures = []
    for path in sorted(directory.glob("*.png")) if directory.is_dir() else []:
        data = path.read_bytes()
        if data[:8] != b"\x89PNG\r\n\x1a\n" or data[12:16] != b"IHDR":
            raise ValueError(f"{path} is not a PNG file")
        width, height = struct.unpack(">II", data[16:24])
        figures.append(Figure(path.name, figure_caption(path.name), data, width, height))
    return figures


def _cell_text(column: Column, cell: Cell | None, seeds: int) -> str:
    if cell is None or not _finite(cell.mean):
        return "–"
    text = column.format(cell.mean, cell.mean)
    if column.interval and _finite(cell.low) and _finite(cell.high):
        text += f" [{column.format(cell.low, cell.mean)}, {column.format(cell.high, cell.mean)}]"
    if cell.n_seeds != seeds:
        text += f" ({cell.n_seeds} seed{'s' if cell.n_seeds != 1 else ''})"
    return text


def _sort_note(table: Table) -> str:
    if table.sort_metric in BUDGET_COLUMNS:
        budget = table.sort_metric.removeprefix("best_refined_").replace("M", " M")
        how = f"the best refined fraction at {budget} frames, the largest budget every learner reached"
        if any(r.kind != "reference" and not _has_budget(r) for r in table.rows):
            how += " (rows with no value at any budget, runs that started past them, after the others)"
    else:
        how = "the best refined fraction at the end of the runs (no budget is reached by every learner)"
    references = "; reference rows (not learners) last" if any(r.kind == "reference" for r in table.rows) else ""
    return f"Sorted by {how}{references}."


def _intervals_note(results: str, code: Callable[[str], str], em: Callable[[str], str]) -> str:
    return (f"Each cell is the mean over seeds and, in brackets, its 95 % bootstrap confidence interval over "
            f"seeds, as {code('python -m leaderboard score')} stores them in {code(results + '/summary.csv')} "
            f"(one row per run in {code(results + '/runs.csv')}); {em('seeds')} is the number of seeds of the "
            f"row, and a cell with another number of seeds says so. Refined: the best team's fraction of ores "
            f"refined (%); –: not stored.")


def _relative(target: Path, start: Path) -> str:
    return Path(os.path.relpath(target.resolve(), start.resolve())).as_posix()


def _md_escape(text: str) -> str:
    return text.replace("\\", "\\\\").replace("|", "\\|").replace("*", "\\*").replace("_", "\\_")


def _role(row: Row) -> str | None:
    """What the row stands for, shown beside its name: ``reference: ceiling``, ``floor``, ..."""
    role = ROLES.get(row.learner)
    if row.kind == "reference":
        return f"reference: {role}" if role else "reference"
    if row.kind == "submitted":
        return "submitted: its front and best team replayed"
    return role


def _md_learner(row: Row) -> str:
    name = _md_escape(row.learner)
    name = f"*{name}*" if row.kind == "reference" else name
    role = _role(row)
    return f"{name} ({role})" if role else name


_CLAIMS_NOTE = ("Each claim of the paper, tested on the presets that hold its runs (`leaderboard.claims`): a "
                "comparison's difference is the mean over seeds of the paired per-seed difference (a seed is a "
                "layout), with its 95 % bootstrap interval; *holds* when every comparison is above 0, *does not "
                "hold* when one is below 0 or 0 on every seed, *cannot be told apart* otherwise. Refined "
                "fractions in %.")


def render_markdown(tables: Sequence[Table], columns: Sequence[Column], figures: Sequence[tuple[str, str]],
                    results: str, page: str, runs: pd.DataFrame | None, stamp: str | None = None,
                    claims: pd.DataFrame | None = None) -> str:
    """``LEADERBOARD.md``: ``figures`` are (caption, relative path) pairs; ``results`` the results directory
    and ``page`` the static page as the reader finds them from the file."""
    lines = ["# Leaderboard", ""]
    if stamp:
        lines += [stamp, ""]
    lines += ["Written by `python -m leaderboard build` from the scored results; not edited by hand. The same "
              f"tables, sortable, and the figures: [`{page}`]({page}).", "",
              _intervals_note(results, lambda t: f"`{t}`", lambda t: f"*{t}*"), ""]
    if not tables:
        lines += ["No results are stored yet.", ""]
    for table in tables:
        lines += [f"## {_md_escape(heading(table.preset))}", "",
                  _sort_note(table) + _runs_note(runs, table.preset) + _fronts_note(runs, table.preset), ""]
        header = ["learner", "seeds"] + [c.title for c in columns]
        lines.append("| " + " | ".join(header) + " |")
        lines.append("|" + "|".join([":--", "--:"] + ["--:"] * len(columns)) + "|")
        for row in table.rows:
            cells = [_md_learner(row), str(row.seeds)]
            cells += [_cell_text(c, row.cells.get(c.metric), row.seeds) for c in columns]
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    ladder = _stored_ladder(runs)
    if ladder is not None:
        lines += ["## The ladder", "", LADDER_NOTE, "", _ladder_markdown(ladder)]
    if claims is not None and len(claims):
        lines += ["## The paper's claims", "", _CLAIMS_NOTE, "", "| claim | preset | verdict | evidence |",
                  "|:--|:--|:--|:--|"]
        lines += [f"| {_md_escape(row.statement)} (fig. {row.figure}) | {_md_escape(row.preset)} | **{row.verdict}** "
                  f"| {_md_escape(row.evidence)} |" for row in claims.itertuples(index=False)]
        lines.append("")
    if figures:
        lines += ["## Figures", ""]
        for text, path in figures:
            lines += [f"![{_md_escape(text)}]({path})", "", f"*{_md_escape(text)}*", ""]
    return "\n".join(lines)


def heading(preset: str) -> str:
    """A preset's table title: its name and its task family."""
    family = "whole-map sensing" if preset.endswith(WHOLE_MAP_SUFFIX) else "observation radius 10-14"
    return f"{preset} ({family})"


def _fronts_note(runs: pd.DataFrame | None, preset: str) -> str:
    """Names the learners whose every final front is one team: their hypervolume scores that team alone."""
    rows = _runs_of(runs, preset)
    if rows is None or "cardinality" not in rows.columns:
        return ""
    if "source" in rows.columns:  # a reference row plays one team by design
        rows = rows[rows["source"] != "reference"]
    if not len(rows):
        return ""
    single = sorted(str(learner) for learner, group in rows.groupby("learner") if (group["cardinality"] == 1).all())
    if not single:
        return ""
    who = "Every learner's final front" if len(single) == rows["learner"].nunique() else \
        f"The final front of {', '.join(single)}"
    return f" {who} is one team on every seed (front size 1): the hypervolume then scores one team, not a trade-off."


def _runs_of(runs: pd.DataFrame | None, preset: str) -> pd.DataFrame | None:
    if runs is None or "preset" not in runs.columns:
        return None
    return runs[runs["preset"].astype(str) == preset]


def _runs_note(runs: pd.DataFrame | None, preset: str) -> str:
    rows = _runs_of(runs, preset)
    if rows is None:
        return ""
    note = f" {len(rows)} run{'s' if len(rows) != 1 else ''} stored"
    if "env_version" in rows.columns and len(rows):
        versions = sorted({str(v) for v in rows["env_version"]})
        note += f", env version {', '.join(versions)}"
    return note + "."


def _raw(x) -> str:
    """The exact stored value, as ``data-value`` carries it: ``repr`` of a float round-trips; NaN is ``NaN``."""
    if isinstance(x, (bool, np.bool_)):
        return str(bool(x))
    if isinstance(x, numbers.Integral):
        return str(int(x))
    if isinstance(x, numbers.Real):
        x = float(x)
        return "NaN" if math.isnan(x) else repr(x)
    return str(x)


def _attr(name: str, value) -> str:
    return f' {name}="{html.escape(_raw(value), quote=True)}"'


STYLE = """
body { font: 14px/1.45 system-ui, -apple-system, "Segoe UI", sans-serif; margin: 1.5rem; color: #1b1f24;
       background: #fff; }
h1 { font-size: 1.6rem; } h2 { font-size: 1.25rem; margin-top: 2.2rem; }
p.note { color: #4a525c; max-width: 60rem; }
.scroll { overflow-x: auto; }
table { border-collapse: collapse; font-variant-numeric: tabular-nums; margin: 0.6rem 0; }
th, td { padding: 0.3rem 0.55rem; border-bottom: 1px solid #d8dde3; white-space: nowrap; text-align: left; }
td.num { text-align: right; }
thead th { background: #f3f5f7; white-space: normal; vertical-align: bottom; max-width: 8.5rem; }
thead th[data-type="number"] { text-align: right; }
tbody th { font-weight: 600; }
th button { font: inherit; font-weight: 600; border: 0; background: none; padding: 0; cursor: pointer;
            color: inherit; }
th[aria-sort="ascending"] button::after { content: " \\25B2"; }
th[aria-sort="descending"] button::after { content: " \\25BC"; }
tbody.references tr { background: #f8f6ef; font-style: italic; }
tbody.references tr:first-child > * { border-top: 2px solid #b9b29a; }
.role { color: #6b7280; font-size: 0.85em; font-style: normal; }
.seeds { color: #8a6d00; font-size: 0.85em; }
details { margin: 0.4rem 0 1rem; } summary { cursor: pointer; color: #4a525c; }
figure { margin: 1.5rem 0; } figure img { max-width: 100%; height: auto; border: 1px solid #e3e6ea; }
figcaption { color: #4a525c; margin-top: 0.3rem; }
table.claims td { white-space: normal; vertical-align: top; max-width: 32rem; } td.evidence { font-size: 0.85em; }
"""

SCRIPT = """
(function () {
  "use strict";
  function key(cell, numeric) {
    var raw = cell.getAttribute("data-value");
    if (raw === null) { raw = cell.textContent; }
    if (!numeric) { return raw; }
    var x = parseFloat(raw);
    return isNaN(x) ? null : x;
  }
  function sortBy(table, th) {
    var index = Array.prototype.indexOf.call(th.parentNode.children, th);
    var numeric = th.getAttribute("data-type") === "number";
    var now = th.getAttribute("aria-sort");
    var dir = (now === "ascending") ? "descending" : (now === "descending") ? "ascending"
            : (numeric ? "descending" : "ascending");
    Array.prototype.forEach.call(table.tHead.rows[0].cells, function (h) { h.setAttribute("aria-sort", "none"); });
    th.setAttribute("aria-sort", dir);
    var sign = dir === "ascending" ? 1 : -1;
    Array.prototype.forEach.call(table.tBodies, function (body) {
      var items = Array.prototype.map.call(body.rows, function (row, i) {
        return {row: row, i: i, k: key(row.cells[index], numeric)};
      });
      items.sort(function (a, b) {
        if (a.k === null || b.k === null) {
          return (a.k === null) === (b.k === null) ? a.i - b.i : (a.k === null ? 1 : -1);
        }
        var c = numeric ? a.k - b.k : (a.k < b.k ? -1 : a.k > b.k ? 1 : 0);
        return c !== 0 ? sign * c : a.i - b.i;
      });
      items.forEach(function (item) { body.appendChild(item.row); });
    });
  }
  Array.prototype.forEach.call(document.querySelectorAll("table.sortable"), function (table) {
    Array.prototype.forEach.call(table.tHead.rows[0].cells, function (th) {
      th.addEventListener("click", function () { sortBy(table, th); });
    });
  });
})();
"""


def _th(title: str, kind: str, sorted_by: bool = False, extra: str = "") -> str:
    order = "descending" if sorted_by else "none"
    return (f'<th scope="col" data-type="{kind}" aria-sort="{order}"{extra}>'
            f'<button type="button">{html.escape(title)}</button></th>')


def _html_row(row: Row, columns: Sequence[Column]) -> str:
    label = html.escape(row.learner)
    role = _role(row)
    if role:
        label += f' <span class="role">({html.escape(role)})</span>'
    cells = [f'<th scope="row" class="learner"{_attr("data-value", row.learner)}>{label}</th>',
             f'<td class="num seeds-col"{_attr("data-value", row.seeds)}>{row.seeds}</td>']
    for column in columns:
        cell = row.cells.get(column.metric)
        attrs = _attr("data-metric", column.metric)
        if cell is None:
            attrs += _attr("data-value", float("nan"))
            text = "–"
        else:
            attrs += (_attr("data-value", cell.mean) + _attr("data-low", cell.low) + _attr("data-high", cell.high)
                      + _attr("data-n-seeds", cell.n_seeds))
            text = html.escape(_cell_text(column, cell, row.seeds))
            text = re.sub(r" \((\d+ seeds?)\)$", r' <span class="seeds">(\1)</span>', text)
            if _finite(cell.mean):
                interval = (f", 95 % interval [{_raw(cell.low)}, {_raw(cell.high)}]"
                            if _finite(cell.low) and _finite(cell.high) else "")
                attrs += _attr("title", f"mean {_raw(cell.mean)} over {cell.n_seeds} seeds{interval}")
        cells.append(f'<td class="num"{attrs}>{text}</td>')
    return (f'<tr{_attr("data-learner", row.learner)}{_attr("data-kind", row.kind)}>' + "".join(cells) + "</tr>")


def _html_table(table: Table, columns: Sequence[Column]) -> list[str]:
    slug = re.sub(r"[^\w.-]+", "-", table.preset)
    head = [_th("learner", "text"), _th("seeds", "number")]
    head += [_th(c.title, "number", sorted_by=c.metric == table.sort_metric, extra=_attr("data-metric", c.metric))
             for c in columns]
    out = [f'<div class="scroll"><table class="leaderboard sortable" id="table-{html.escape(slug)}"'
           f'{_attr("data-preset", table.preset)}>', "<thead><tr>" + "".join(head) + "</tr></thead>"]
    for kinds, css in ((("learner", "submitted"), "learners"), (("reference",), "references")):
        rows = [r for r in table.rows if r.kind in kinds]
        if rows:
            out.append(f'<tbody class="{css}">')
            out += [_html_row(r, columns) for r in rows]
            out.append("</tbody>")
    out.append("</table></div>")
    return out


def _format_run_value(x) -> tuple[str, bool]:
    """A stored value of ``runs.csv`` as shown, and whether it is a number."""
    if isinstance(x, (bool, np.bool_)) or not isinstance(x, numbers.Real):
        return str(x), False
    if isinstance(x, numbers.Integral):
        return str(int(x)), True
    x = float(x)
    if math.isnan(x):
        return "–", True
    return (str(int(x)) if x.is_integer() and abs(x) < 1e15 else f"{x:.4g}"), True


def _html_runs(runs: pd.DataFrame) -> list[str]:
    order = [c for c in ("learner", "seed") if c in runs.columns]
    runs = runs.sort_values(order, kind="stable") if order else runs
    numeric = {c: pd.api.types.is_numeric_dtype(runs[c]) for c in runs.columns}
    head = "".join(_th(c, "number" if numeric[c] else "text") for c in runs.columns)
    out = [f"<details><summary>{len(runs)} run{'s' if len(runs) != 1 else ''} stored (runs.csv)</summary>",
           '<div class="scroll"><table class="runs sortable">', f"<thead><tr>{head}</tr></thead>", "<tbody>"]
    for values in runs.itertuples(index=False):
        cells = []
        for value in values:
            text, is_number = _format_run_value(value)
            css = ' class="num"' if is_number else ""
            cells.append(f'<td{css}{_attr("data-value", value)}>{html.escape(text)}</td>')
        out.append("<tr>" + "".join(cells) + "</tr>")
    out += ["</tbody></table></div>", "</details>"]
    return out


def _html_ladder(cells: pd.DataFrame) -> list[str]:
    seeds = _most_seeds(cells)
    out = ['<section id="ladder"><h2>The ladder</h2>',
           f'<p class="note">{html.escape(LADDER_NOTE.replace("`", ""))}</p>',
           '<div class="scroll"><table class="ladder"><thead><tr><th>rung</th>'
           + "".join(f"<th>{html.escape(learner)}</th>" for learner in cells.columns) + "</tr></thead><tbody>"]
    for preset, row in cells.iterrows():
        out.append(f'<tr{_attr("data-preset", preset)}><td>{html.escape(preset)}</td>' + "".join(
            f'<td class="num"{_attr("data-value", "" if cell is None else cell[0])}>'
            f"{html.escape(_ladder_text(cell, seeds))}</td>" for cell in row) + "</tr>")
    out += ["</tbody></table></div>", "</section>"]
    return out


def render_html(tables: Sequence[Table], columns: Sequence[Column], figures: Sequence[Figure],
                runs: pd.DataFrame | None, results: str, stamp: str | None = None,
                claims: pd.DataFrame | None = None) -> str:
    """``index.html``: the figures are referenced as ``figures/NAME``."""
    csp = ("default-src 'none'; img-src 'self'; style-src 'unsafe-inline'; script-src 'unsafe-inline'; "
           "base-uri 'none'; form-action 'none'")
    out = ["<!DOCTYPE html>", '<html lang="en">', "<head>", '<meta charset="utf-8">',
           f'<meta http-equiv="Content-Security-Policy" content="{csp}">',
           '<meta name="viewport" content="width=device-width, initial-scale=1">',
           "<title>Cooperative mining: leaderboard</title>", f"<style>{STYLE}</style>", "</head>", "<body>",
           "<h1>Cooperative mining: leaderboard</h1>"]
    if stamp:
        out.append(f'<p class="stamp">{html.escape(stamp)}</p>')
    note = _intervals_note(html.escape(results), lambda t: f"<code>{t}</code>", lambda t: f"<em>{t}</em>")
    out.append(f'<p class="note">{note} Click a column header to sort by it.</p>')
    if not tables:
        out.append("<p>No results are stored yet.</p>")
    for table in tables:
        slug = re.sub(r"[^\w.-]+", "-", table.preset)
        out.append(f'<section class="preset" id="preset-{html.escape(slug)}">')
        out.append(f"<h2>{html.escape(heading(table.preset))}</h2>")
        note = _sort_note(table) + _runs_note(runs, table.preset) + _fronts_note(runs, table.preset)
        out.append(f'<p class="note">{html.escape(note)}</p>')
        out += _html_table(table, columns)
        preset_runs = _runs_of(runs, table.preset)
        if preset_runs is not None and len(preset_runs):
            out += _html_runs(preset_runs)
        out.append("</section>")
    ladder = _stored_ladder(runs)
    if ladder is not None:
        out += _html_ladder(ladder)
    if claims is not None and len(claims):
        out += ['<section id="claims"><h2>The paper\'s claims</h2>',
                f'<p class="note">{html.escape(_CLAIMS_NOTE.replace("`", "").replace("*", ""))}</p>',
                '<div class="scroll"><table class="claims"><thead><tr><th>claim</th><th>preset</th><th>verdict</th>'
                "<th>evidence</th></tr></thead><tbody>"]
        out += [f'<tr{_attr("data-claim", row.claim)}{_attr("data-verdict", row.verdict)}>'
                f"<td>{html.escape(row.statement)} (fig. {html.escape(str(row.figure))})</td>"
                f"<td>{html.escape(row.preset)}</td><td><strong>{html.escape(row.verdict)}</strong></td>"
                f'<td class="evidence">{html.escape(row.evidence)}</td></tr>' for row in claims.itertuples(index=False)]
        out += ["</tbody></table></div>", "</section>"]
    if figures:
        out.append('<section id="figures"><h2>Figures</h2>')
        for figure in figures:
            src = "figures/" + figure.name
            out.append(f'<figure><img{_attr("src", src)}{_attr("alt", figure.caption)} width="{figure.width}" '
                       f'height="{figure.height}" loading="eager"><figcaption>{html.escape(figure.caption)}'
                       "</figcaption></figure>")
        out.append("</section>")
    out += [f"<script>{SCRIPT}</script>", "</body>", "</html>", ""]
    return "\n".join(out)


def load_runs(path: Path) -> pd.DataFrame | None:
    """``runs.csv`` as stored, or ``None`` when there is none."""
    if not path.exists():
        return None
    runs = _read_csv(path)
    for column in runs.columns:
        if column not in ("preset", "learner"):
            runs[column] = _typed(runs[column])
    return runs


def load_claims(path: Path) -> pd.DataFrame | None:
    """``claims.csv`` (``leaderboard.claims``), its columns checked, or ``None`` when there is none."""
    if not path.exists():
        return None
    claims = pd.read_csv(path, dtype=str).fillna("")
    missing = [c for c in CLAIM_COLUMNS if c not in claims.columns]
    if missing:
        raise ValueError(f"{path}: missing columns {missing}; expected {list(CLAIM_COLUMNS)}")
    return claims


def build(results_dir: str | os.PathLike = "leaderboard/results", markdown: str | os.PathLike = "LEADERBOARD.md",
          site: str | os.PathLike = "site", stamp: str | None = None) -> tuple[Path, Path]:
    """Write ``markdown`` and ``site/index.html`` (with ``site/figures/``) from ``results_dir``; returns their
    paths. PNGs in ``site/figures/`` that are no longer among the results are removed, so the page shows only
    what is stored."""
    results_dir, markdown, site = Path(results_dir), Path(markdown), Path(site)
    if not (results_dir / "summary.csv").is_file():
        raise FileNotFoundError(f"{results_dir / 'summary.csv'} does not exist: `python -m leaderboard score` "
                                "writes it")
    summary = load_summary(results_dir / "summary.csv")
    runs = load_runs(results_dir / "runs.csv")
    claims = load_claims(results_dir / "claims.csv")
    tables, columns = tables_of(summary), columns_of(summary)
    figures = load_figures(results_dir / "figures")

    markdown.parent.mkdir(parents=True, exist_ok=True)
    shown = _relative(results_dir, markdown.parent)
    md_figures = [(f.caption, _relative(results_dir / "figures" / f.name, markdown.parent)) for f in figures]
    page = site / "index.html"
    write_bytes_atomic(markdown, render_markdown(tables, columns, md_figures, shown,
                                                 _relative(page, markdown.parent), runs, stamp, claims).encode())

    site_figures = site / "figures"
    site_figures.mkdir(parents=True, exist_ok=True)
    names = {f.name for f in figures}
    for stale in sorted(site_figures.glob("*.png")):
        if stale.name not in names:
            stale.unlink()
    for figure in figures:
        target = site_figures / figure.name
        if not target.exists() or target.read_bytes() != figure.data:
            write_bytes_atomic(target, figure.data)
    write_bytes_atomic(page, render_html(tables, columns, figures, runs, results_dir.as_posix(), stamp,
                                         claims).encode())
    return markdown, page


RANGE_COLUMNS = (("best_refined_0.5M", "refined at 0.5 M (%)"), ("best_refined_1.5M", "refined at 1.5 M (%)"),
                 ("best_refined_end", "refined at the end (%)"), ("hypervolume", "hypervolume"),
                 ("cardinality", "front size"))
"""The README's table: these columns of ``runs.csv``, mean and range over seeds."""
README_BLOCK = re.compile(r"(<!-- leaderboard (?P<preset>[\w-]+): written by `python -m leaderboard build "
                          r"--readme README.md` -->\n)(?P<body>.*?)(<!-- /leaderboard (?P=preset) -->)", re.S)
"""A block of a README that ``--readme`` rewrites with :func:`range_table` of its preset."""


def range_table(runs: pd.DataFrame, preset: str) -> str:
    """Markdown: a row per learner of ``preset`` at the main budget (learners by their mean refined fraction at
    1.5 M frames, then the reference rows; the runs past it, ``LEARNER@LABEL``, are LEADERBOARD.md's), its number
    of seeds and, per :data:`RANGE_COLUMNS`, the mean (min–max) over seeds."""
    rows = runs[(runs["preset"] == preset) & ~past_budget(runs["learner"])]
    if rows.empty:
        raise ValueError(f"runs.csv has no run of preset {preset!r}; presets: {sorted(runs['preset'].unique())}")

    def order(item):
        learner, group = item
        reference = (group["source"] == "reference").all()
        return reference, -np.nan_to_num(group["best_refined_1.5M"].mean(), nan=-1), learner

    lines = ["| learner | seeds | " + " | ".join(title for _, title in RANGE_COLUMNS) + " |",
             "|---|--:|" + "--:|" * len(RANGE_COLUMNS)]
    for learner, group in sorted(rows.groupby("learner"), key=order):
        cells = []
        for column, title in RANGE_COLUMNS:
            values = group[column].dropna().to_numpy(dtype=float)
            scale, digits = (100, 1) if column.startswith("best_refined") else (1, 1 if column == "cardinality"
                                                                                else 3)
            cells.append("–" if len(values) == 0 else f"{scale * values.mean():.{digits}f} "
                         f"({scale * values.min():.{digits}f}–{scale * values.max():.{digits}f})")
        lines.append(f"| {_md_escape(learner)} | {len(group)} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


LADDER_LEARNERS = ("moiim", "moiim-tuned", "ippo", "ippo-curriculum", "mappo", "random-search", "greedy-reactive")
"""The ladder table's columns: the learners meant for every rung, the floor and the sensors without learning."""
LADDER_BLOCK = "ladder"
"""The README block (``<!-- leaderboard ladder: ... -->``) that ``--readme`` rewrites with :func:`ladder_table`."""
LADDER_NOTE = ("Each rung's best refined fraction at the end of each run (%), mean over seeds: the learners at "
               "1.5 M frames, `ippo-curriculum` at 3 M in all (its `c1` run's and its own); –: not stored.")


def ladder_cells(runs: pd.DataFrame) -> pd.DataFrame:
    """Per ladder preset (``mining_env.config.PRESETS`` in its order: ``c1`` to ``c4``, then ``c1-wholemap`` to
    ``c4-wholemap``) and :data:`LADDER_LEARNERS` column, ``(mean, n_seeds)`` of ``best_refined_end`` over the stored
    runs, or ``None``; learners with no stored run on any rung and rungs with no stored run of any of them are left
    out."""
    presets = list(PRESETS)
    rows = runs[runs["preset"].isin(presets) & runs["learner"].isin(LADDER_LEARNERS)]
    stats = rows.groupby(["preset", "learner"])["best_refined_end"].agg(["mean", "count"])
    cells = pd.DataFrame({learner: [(stats.loc[(preset, learner), "mean"], int(stats.loc[(preset, learner), "count"]))
                                    if (preset, learner) in stats.index else None for preset in presets]
                          for learner in LADDER_LEARNERS if learner in set(rows["learner"])}, index=presets, dtype=object)
    return cells.loc[[preset for preset in presets if preset in set(rows["preset"])]]


def _most_seeds(cells: pd.DataFrame) -> int:
    """The most seeds of any cell of :func:`ladder_cells`: a cell with fewer says its count."""
    return max(cell[1] for column in cells for cell in cells[column] if cell is not None)


def _ladder_text(cell: tuple[float, int] | None, seeds: int) -> str:
    if cell is None:
        return "–"
    mean, n = cell
    return f"{100 * mean:.1f}" + ("" if n == seeds else f" ({n} seed{'s' if n != 1 else ''})")


def ladder_table(runs: pd.DataFrame) -> str:
    """Markdown: a row per ladder rung of either family, a column per learner of :func:`ladder_cells`; a cell of
    fewer seeds than the table's most says its count."""
    cells = ladder_cells(runs)
    if cells.empty:
        raise ValueError(f"runs.csv has no run of {LADDER_LEARNERS} on a ladder preset")
    return _ladder_markdown(cells)


def _stored_ladder(runs: pd.DataFrame | None) -> pd.DataFrame | None:
    """:func:`ladder_cells` of the stored runs, or ``None`` where they hold no ladder cell (or there are none)."""
    if runs is None or "preset" not in runs.columns:
        return None
    cells = ladder_cells(runs)
    return None if cells.empty else cells


def _ladder_markdown(cells: pd.DataFrame) -> str:
    seeds = _most_seeds(cells)
    lines = ["| rung | " + " | ".join(f"`{learner}`" for learner in cells.columns) + " |",
             "|---|" + "--:|" * len(cells.columns)]
    lines += [f"| `{preset}` | " + " | ".join(_ladder_text(cell, seeds) for cell in row) + " |"
              for preset, row in cells.iterrows()]
    return "\n".join(lines) + "\n"


def update_readme(path: str | os.PathLike, runs: pd.DataFrame) -> list[str]:
    """Rewrite every :data:`README_BLOCK` of ``path`` with its preset's :func:`range_table` (the block named
    :data:`LADDER_BLOCK` with :func:`ladder_table`); returns the blocks' names. A file without such a block is an
    error that shows the block to add."""
    path = Path(path)
    text = path.read_text()
    presets = [match["preset"] for match in README_BLOCK.finditer(text)]
    if not presets:
        raise ValueError(f"{path} has no block to write; add one per preset, e.g.\n<!-- leaderboard c3: written by "
                         "`python -m leaderboard build --readme README.md` -->\n<!-- /leaderboard c3 -->")
    updated = README_BLOCK.sub(lambda m: m.group(1) + (ladder_table(runs) if m["preset"] == LADDER_BLOCK else
                                                       range_table(runs, m["preset"])) + m.group(4), text)
    if updated != text:
        write_bytes_atomic(path, updated.encode())
    return presets


def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The options of ``python -m leaderboard build``."""
    parser.add_argument("--results", default="leaderboard/results",
                        help="the scored results: summary.csv, runs.csv, figures/*.png (default: %(default)s)")
    parser.add_argument("--markdown", default="LEADERBOARD.md", help="the Markdown file (default: %(default)s)")
    parser.add_argument("--site", default="site", help="the static page's folder (default: %(default)s)")
    parser.add_argument("--stamp", default=None,
                        help="a line of text under the title, e.g. a commit; without it the files carry no time")
    parser.add_argument("--screenshot", action="store_true",
                        help="open the page in a headless Chromium, check its images and console, and save "
                             "SITE/screenshot.png (needs chromium, chromium-driver and selenium)")
    parser.add_argument("--readme", default=None, metavar="README",
                        help="also rewrite README's leaderboard blocks: per preset, the mean and range over seeds "
                             "of the refined fraction at 0.5 and 1.5 M frames and at the end, hypervolume and "
                             "front size")
    return parser


def run(args: argparse.Namespace) -> int:
    markdown, page = build(args.results, args.markdown, args.site, stamp=args.stamp)
    print(f"wrote {markdown} and {page}")
    if args.readme:
        presets = update_readme(args.readme, load_runs(Path(args.results) / "runs.csv"))
        print(f"wrote the {', '.join(presets)} table(s) of {args.readme}")
    if args.screenshot:
        from leaderboard.browser import screenshot_page

        shot = screenshot_page(page, page.parent / "screenshot.png")
        print(f"checked {page} in a headless Chromium; wrote {shot}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m leaderboard build", description=__doc__.split("\n\n")[0])
    return run(add_arguments(parser).parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
