"""leaderboard.build: LEADERBOARD.md and site/index.html from a hand-made results directory, the page checked in a
real headless Chromium (its rows against the CSV, sorting, every image loaded, no console error, a screenshot
next to the page), and rebuilding gives the same bytes."""

import csv
import math
import re

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from leaderboard import browser  # noqa: E402
from leaderboard.build import build, main  # noqa: E402
from leaderboard.figures import figure_caption  # noqa: E402

METRICS = ("frames", "best_refined_0.5M", "best_refined_1.0M", "best_refined_1.5M", "best_refined_end",
           "hypervolume", "expected_utility", "cardinality", "action_variance")
# preset -> learner -> (kind, n_seeds, {metric: n_seeds of that cell, or None: no row, or "nan": mean NaN})
CELLS = {
    "c3": {
        "moiim": ("learner", 10, {}),
        "nsga2": ("learner", 10, {}),
        "random-search": ("learner", 10, {}),
        "mo-aim": ("learner", 8, {"best_refined_1.5M": 6}),
        # started from another run's networks past every budget: sorted after the rest, not at the end's value
        "ippo-curriculum": ("learner", 4, {f"best_refined_{b}": None for b in ("0.5M", "1.0M", "1.5M")}),
        "planner": ("reference", 5, {m: None for m in METRICS if m != "best_refined_end"}),
        "greedy-reactive": ("reference", 5, {m: None for m in METRICS if m != "best_refined_end"}),
    },
    "c4": {  # mrl reached 0.5 M frames only: c4 is sorted at 0.5 M
        "moiim": ("learner", 3, {}),
        "mrl": ("learner", 2, {"best_refined_1.0M": None, "best_refined_1.5M": "nan"}),
    },
}
FIGURES = ("fig3_c3_refined.png", "zz_extra.png")


def _write_results(root):
    rng = np.random.default_rng(7)
    root.mkdir()
    rows, runs = [], []
    for preset, learners in CELLS.items():
        for learner, (kind, seeds, special) in learners.items():
            for metric in METRICS:
                n = special.get(metric, seeds)
                if n is None:
                    continue
                scale = {"frames": 1.5e6, "cardinality": 12.0}.get(metric, 1.0)
                mean = "nan" if n == "nan" else repr(float(rng.uniform(0.05, 0.9) * scale))
                if n == "nan" or seeds < 3:
                    low = high = ""  # no interval stored
                else:
                    low, high = repr(float(mean) * 0.9), repr(float(mean) * 1.1)
                rows.append([preset, learner, kind, seeds if n == "nan" else n, metric, mean, low, high])
            for seed in range(seeds):
                runs.append([preset, learner, seed, 1_500_000, 123.5 + seed, repr(float(rng.uniform())),
                             "0", "moiim-0.1", f"runs/{preset}/{learner}/{seed}"])
    with open(root / "summary.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["preset", "learner", "kind", "n_seeds", "metric", "mean", "low", "high"])
        writer.writerows(rows)
    with open(root / "runs.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["preset", "learner", "seed", "frames", "wall_seconds", "best_refined_end", "env_version",
                         "source", "run"])
        writer.writerows(runs)
    (root / "figures").mkdir()
    for i, name in enumerate(FIGURES):
        fig, ax = plt.subplots(figsize=(3, 2))
        ax.plot([0, 1, 2], [0, i + 1, 0])
        fig.savefig(root / "figures" / name, dpi=60)
        plt.close(fig)
    return root


def _summary(results):
    """preset -> learner -> {"kind", "n_seeds", metric: (mean, n_seeds)}, read back from the CSV."""
    out = {}
    with open(results / "summary.csv", newline="") as f:
        for r in csv.DictReader(f):
            row = out.setdefault(r["preset"], {}).setdefault(r["learner"], {"kind": r["kind"], "n_seeds": 0})
            row[r["metric"]] = (float(r["mean"]), int(r["n_seeds"]), r["low"], r["high"])
            row["n_seeds"] = max(row["n_seeds"], int(r["n_seeds"]))
    return out


def _expected_order(rows, metric):
    def key(name):
        mean = rows[name].get(metric, (math.nan,))[0]
        return (rows[name]["kind"] != "learner", math.isnan(mean), -(0 if math.isnan(mean) else mean), name)

    return sorted(rows, key=key)


def _same(a, b):
    return (math.isnan(a) and math.isnan(b)) or a == b


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("leaderboard")
    results = _write_results(tmp / "results")
    markdown, page = build(results, tmp / "LEADERBOARD.md", tmp / "site")
    return results, markdown, page


def test_markdown_tables_match_the_csv(built):
    results, markdown, _ = built
    text = markdown.read_text()
    summary = _summary(results)
    sections = re.split(r"^## ", text, flags=re.M)[1:]
    # a section's title is its preset and task family: "c3 (observation radius 10-14)"
    tables = {s.split("\n", 1)[0].split(" (")[0]: [line for line in s.splitlines() if line.startswith("|")]
              for s in sections}
    assert set(summary) <= set(tables)
    assert "Sorted by the best refined fraction at 1.5 M frames, the largest budget every learner reached (rows with " \
           "no value at any budget, runs that started past them, after the others)" in text  # c3
    assert "Sorted by the best refined fraction at 0.5 M frames" in text  # c4: mrl has no 1.0 or 1.5 M
    for preset, rows in summary.items():
        header, _, *body = [[c.strip() for c in line.strip("|").split(" | ")] for line in tables[preset]]
        assert header[:2] == ["learner", "seeds"]
        assert len(header) == 2 + len(METRICS)
        learners = [re.sub(r"^\*(.*)\*$", r"\1", re.sub(r" \(.*\)$", "", b[0])).replace("\\", "") for b in body]
        metric = "best_refined_1.5M" if preset == "c3" else "best_refined_0.5M"
        assert learners == _expected_order(rows, metric)
        for line, learner in zip(body, learners):
            row = rows[learner]
            assert int(line[1]) == row["n_seeds"]
            assert line[0].startswith("*") == (row["kind"] == "reference")
            cells = dict(zip(header[2:], line[2:]))
            for title, metric, scale, digits in (("refined at 0.5 M (%)", "best_refined_0.5M", 100, 1),
                                                 ("refined at 1.5 M (%)", "best_refined_1.5M", 100, 1),
                                                 ("refined at the end (%)", "best_refined_end", 100, 1),
                                                 ("hypervolume", "hypervolume", 1, 3)):
                if metric not in row or math.isnan(row[metric][0]):
                    assert cells[title] == "–"
                    continue
                mean, n, low, high = row[metric]
                expected = f"{scale * mean:.{digits}f}"
                if low:
                    expected += f" [{scale * float(low):.{digits}f}, {scale * float(high):.{digits}f}]"
                if n != row["n_seeds"]:
                    expected += f" ({n} seeds)"
                assert cells[title] == expected, (preset, learner, title)
    assert "(6 seeds)" in text  # mo-aim's 1.5 M cell
    for name in FIGURES:  # embedded with paths relative to the Markdown file, that exist
        (path,) = re.findall(rf"!\[[^\]]*\]\(([^)]*{re.escape(name)})\)", text)
        assert not path.startswith("/") and (markdown.parent / path).is_file()
    assert figure_caption("fig3_c3_refined.png") in text and figure_caption("fig3_c3_refined.png").startswith("Fig. 3")
    assert "*zz\\_extra.png*" in text  # an unknown figure is captioned by its file name


def test_rebuilding_gives_identical_bytes_and_drops_stale_figures(tmp_path):
    results = _write_results(tmp_path / "results")
    paths = build(results, tmp_path / "LEADERBOARD.md", tmp_path / "site")

    def snapshot():
        files = [*paths, *sorted((tmp_path / "site" / "figures").iterdir())]
        return {p.name: p.read_bytes() for p in files}

    first = snapshot()
    (tmp_path / "site" / "figures" / "old.png").write_bytes(first["fig3_c3_refined.png"])
    assert build(results, tmp_path / "LEADERBOARD.md", tmp_path / "site") == paths
    assert snapshot() == first
    assert first["fig3_c3_refined.png"] == (results / "figures" / "fig3_c3_refined.png").read_bytes()


def test_bad_summaries_are_refused(tmp_path):
    results = _write_results(tmp_path / "results")
    text = (results / "summary.csv").read_text()
    (results / "summary.csv").write_text(text.replace(",reference,", ",oracle,", 1))
    with pytest.raises(ValueError, match="kind 'oracle' is invalid"):
        build(results, tmp_path / "L.md", tmp_path / "site")
    (results / "summary.csv").write_text(text.replace("n_seeds,", "seeds,", 1))
    with pytest.raises(ValueError, match=r"missing columns \['n_seeds'\]"):
        build(results, tmp_path / "L.md", tmp_path / "site")


@pytest.fixture(scope="module")
def driver():
    if browser.chromium_paths() is None:
        pytest.skip(browser.missing_reason())
    with browser.chromium() as d:
        yield d


def _rows(driver, preset):
    return driver.execute_script("""
        const table = document.querySelector(`table.leaderboard[data-preset="${arguments[0]}"]`);
        return Array.from(table.tBodies).flatMap(b => Array.from(b.rows)).map(r => ({
          learner: r.dataset.learner, kind: r.dataset.kind, text: r.cells[0].textContent,
          seeds: r.cells[1].textContent,
          cells: Object.fromEntries(Array.from(r.querySelectorAll("td[data-metric]")).map(
            c => [c.dataset.metric, [c.dataset.value, c.dataset.nSeeds || null]]))}));""", preset)


def test_the_page_in_headless_chromium(built, driver):
    results, _, page = built
    html = page.read_text()
    assert not re.search(r"(https?:)?//[\w.-]", re.sub(r"<script>.*?</script>", "", html, flags=re.S))
    assert not re.search(r"""(src|href)=["'](?!figures/)""", html)  # nothing but the copied figures is loaded
    browser.open_page(driver, page)
    summary = _summary(results)

    for preset, rows in summary.items():  # the rows, the seeds and the raw means are those of the CSV
        shown = _rows(driver, preset)
        metric = "best_refined_1.5M" if preset == "c3" else "best_refined_0.5M"
        assert [r["learner"] for r in shown] == _expected_order(rows, metric)
        for r in shown:
            row = rows[r["learner"]]
            assert r["kind"] == row["kind"] and r["text"].startswith(r["learner"])
            assert int(r["seeds"]) == row["n_seeds"]
            assert set(r["cells"]) == set(METRICS)
            for m, (value, n_seeds) in r["cells"].items():
                if m not in row:
                    assert value == "NaN" and n_seeds is None
                else:
                    assert _same(float(value), row[m][0]) and int(n_seeds) == row[m][1], (preset, r, m)

    # A click on a header sorts by it: hypervolume, descending first, then ascending; references stay last.
    c3 = summary["c3"]
    learners = [n for n in c3 if c3[n]["kind"] == "learner"]
    references = [n for n in _expected_order(c3, "best_refined_1.5M") if n not in learners]
    header = driver.find_element("css selector", 'table[data-preset="c3"] th[data-metric="hypervolume"]')
    for direction in ("descending", "ascending"):
        header.click()
        assert header.get_attribute("aria-sort") == direction
        by_hv = sorted(learners, key=lambda n: c3[n]["hypervolume"][0], reverse=direction == "descending")
        assert [r["learner"] for r in _rows(driver, "c3")] == by_hv + references
    # NaN last in either direction: c4's mrl has no mean at 1.5 M.
    header = driver.find_element("css selector", 'table[data-preset="c4"] th[data-metric="best_refined_1.5M"]')
    for _ in range(2):
        header.click()
        assert [r["learner"] for r in _rows(driver, "c4")][-1] == "mrl"
    header = driver.find_element("css selector", 'table[data-preset="c3"] th:first-child')
    header.click()
    assert [r["learner"] for r in _rows(driver, "c3")] == sorted(learners) + sorted(references)

    images = browser.images(driver)
    assert sorted(i["src"] for i in images) == [f"figures/{n}" for n in FIGURES]
    assert all(i["complete"] and i["naturalWidth"] > 0 for i in images), images
    severe = [e for e in driver.get_log("browser") if e["level"] == "SEVERE"]
    assert severe == []
    shot = browser.save_screenshot(driver, page.parent / "screenshot.png")
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    # The checker that `build --screenshot` runs reports a missing figure (the image and the console error).
    (page.parent / "figures" / FIGURES[0]).rename(page.parent / "figures" / "moved.png")
    try:
        browser.open_page(driver, page)
        problems = browser.page_problems(driver)
    finally:
        (page.parent / "figures" / "moved.png").rename(page.parent / "figures" / FIGURES[0])
    assert any(p == f"image figures/{FIGURES[0]} did not load" for p in problems), problems
    assert any(p.startswith("console:") for p in problems), problems


def test_build_cli_with_screenshot(tmp_path, capsys):
    if browser.chromium_paths() is None:
        pytest.skip(browser.missing_reason())
    results = _write_results(tmp_path / "results")
    site = tmp_path / "site"
    assert main(["--results", str(results), "--markdown", str(tmp_path / "LEADERBOARD.md"), "--site", str(site),
                 "--stamp", "commit abc123", "--screenshot"]) == 0
    assert (site / "screenshot.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "commit abc123" in (site / "index.html").read_text()
    assert "screenshot.png" in capsys.readouterr().out


def test_readme_blocks_get_each_presets_range_table_and_nothing_else_changes(tmp_path):
    import pandas as pd

    from leaderboard.build import range_table, update_readme

    runs = pd.DataFrame({
        "preset": ["c3"] * 6 + ["c4"],
        "learner": ["a", "a", "b", "planner", "planner", "b@7M", "a"],
        "source": ["sweep", "sweep", "sweep", "reference", "reference", "sweep", "sweep"],
        "best_refined_0.5M": [0.0, 0.125, 0.25, np.nan, np.nan, 0.5, 0.5],
        "best_refined_1.5M": [0.125, 0.25, 0.25, np.nan, np.nan, 0.5, 0.5],
        "best_refined_end": [0.125, 0.25, 0.25, 1.0, 0.9375, 0.75, 0.5],
        "hypervolume": [0.02, 0.04, 0.1, 1.2, 1.1, 0.5, 0.3],
        "cardinality": [1, 3, 2, 1, 1, 1, 1]})
    table = range_table(runs, "c3").splitlines()
    # b (25 % at 1.5 M) before a (18.75 %); the reference row last whatever its score; a budget with no value: –;
    # the longer run b@7M is LEADERBOARD.md's, not the README's
    assert table[2:] == [
        "| b | 1 | 25.0 (25.0–25.0) | 25.0 (25.0–25.0) | 25.0 (25.0–25.0) | 0.100 (0.100–0.100) "
        "| 2.0 (2.0–2.0) |",
        "| a | 2 | 6.2 (0.0–12.5) | 18.8 (12.5–25.0) | 18.8 (12.5–25.0) | 0.030 (0.020–0.040) "
        "| 2.0 (1.0–3.0) |",
        "| planner | 2 | – | – | 96.9 (93.8–100.0) | 1.150 (1.100–1.200) | 1.0 (1.0–1.0) |"]
    readme = tmp_path / "README.md"
    block = "<!-- leaderboard {0}: written by `python -m leaderboard build --readme README.md` -->\n{1}" \
            "<!-- /leaderboard {0} -->\n"
    readme.write_text("# Title\n\n" + block.format("c3", "an old table\n") + "\ntext\n" + block.format("c4", ""))
    assert update_readme(readme, runs) == ["c3", "c4"]
    assert readme.read_text() == ("# Title\n\n" + block.format("c3", range_table(runs, "c3")) + "\ntext\n"
                                  + block.format("c4", range_table(runs, "c4")))
    before = readme.read_bytes()
    update_readme(readme, runs)
    assert readme.read_bytes() == before  # idempotent
    readme.write_text("# no block\n")
    with pytest.raises(ValueError, match="has no block to write; add one per preset"):
        update_readme(readme, runs)
    with pytest.raises(ValueError, match="no run of preset 'c2'"):
        range_table(runs, "c2")


def test_the_ladder_table_has_a_row_per_rung_in_ladder_order_and_a_column_per_ladder_learner(tmp_path):
    import pandas as pd

    from leaderboard.build import ladder_table, update_readme

    runs = pd.DataFrame({
        "preset": ["c3-wholemap", "c3-wholemap", "c3", "c3", "c1", "c1", "c1", "c2", "demo"],
        "learner": ["ippo", "ippo", "ippo", "moiim", "moiim", "moiim", "nsga2", "nsga2", "moiim"],
        "best_refined_end": [0.25, 0.5, 0.0, 0.125, 0.5, 0.25, 1.0, 1.0, 1.0]})
    # c1 before c3 before the whole-map family; nsga2 is no ladder column, so c2 (nsga2 alone) has no row, nor does
    # demo (no ladder preset); a cell of one seed where the table has two says so; a learner not run on a rung: –
    assert ladder_table(runs).splitlines() == [
        "| rung | `moiim` | `ippo` |", "|---|--:|--:|",
        "| `c1` | 37.5 | – |",
        "| `c3` | 12.5 (1 seed) | 0.0 (1 seed) |",
        "| `c3-wholemap` | – | 37.5 |"]
    readme = tmp_path / "README.md"
    readme.write_text("<!-- leaderboard ladder: written by `python -m leaderboard build --readme README.md` -->\n"
                      "old\n<!-- /leaderboard ladder -->\n")
    assert update_readme(readme, runs) == ["ladder"]
    assert "| `c1` | 37.5 | – |" in readme.read_text() and "old" not in readme.read_text()
    with pytest.raises(ValueError, match="no run of .* on a ladder preset"):
        ladder_table(runs[runs["learner"] == "nsga2"])
