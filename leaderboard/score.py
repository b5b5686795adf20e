"""Scores: run directories into the leaderboard's tables (spec 5 and 6).

``runs.csv`` has one row per run (:data:`RUN_COLUMNS`):

* ``best_refined_<B>``: the best team's refined fraction reached within ``B`` frames (0.5, 1.0, 1.5 M: the
  running best of ``metrics.csv`` over its rows with ``frames <= B``; empty if the run stopped before ``B``, or
  started after it: a run started from another run's networks, whose frames count the earlier run's, played
  another rung before its first row, :func:`run_start`), and ``best_refined_end`` over the whole run;
* ``hypervolume`` (reference point ``moiim.run.fronts.HV_REFERENCE``), ``expected_utility`` and
  ``cardinality`` of the final front (``pareto_front.csv``, normalised ``Phi``);
* ``action_variance_<class>``: expected action variance of the class's distinct policies in the final front's
  teams (``pareto_teams.pt``, loaded weights-only) on the preset's stored benchmark states of the run's layout
  (``leaderboard.states``); empty where the front holds fewer than two policies of the class (or a submitted run
  has no ``pareto_teams.pt``); ``action_variance``
  is their mean. [A: spec 5 compares "the policies of that class in the learner's final population"; the
  front's teams are the part of the population every learner stores, in one format.]

``summary.csv`` has, per preset, learner and metric (:data:`SUMMARY_METRICS`), the number of seeds with a value,
their mean and its 95 % percentile-bootstrap interval (``leaderboard.metrics.bootstrap_ci``). Reference rows
(``kind = reference``): the planner (the ceiling, ``baselines.planner``) and the greedy reactive policy
(``baselines.reactive``), one episode each on every layout the runs played, scored as a front of one team.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Iterable

import numpy as np
import pandas as pd
import torch

from leaderboard.claims import Results, claims_table
from leaderboard.metrics import bootstrap_ci, cardinality, expected_action_variance, expected_utility, running_best
from leaderboard.states import STATES_DIR, load_states
from leaderboard.sweep import DONE, played_frames
from mining_env import ENV_IDS
from mining_env.config import CLASS_NAMES, fitness_bounds, layout_for_seed, make_config, normalise_fitness
from moiim.policy import PolicyStack
from moiim.run.directory import MU_COLUMNS
from moiim.run.fronts import hypervolume
from moiim.run.storage import load_checkpoint, write_csv_atomic

BUDGETS = {"0.5M": 500_000, "1.0M": 1_000_000, "1.5M": 1_500_000}
"""The frame budgets at which the best refined fraction is read (spec 6)."""
REFINED_COLUMNS = tuple(f"best_refined_{label}" for label in (*BUDGETS, "end"))
ACTION_VARIANCE_COLUMNS = (*(f"action_variance_{name}" for name in CLASS_NAMES), "action_variance")
RUN_COLUMNS = ("preset", "learner", "seed", "frames", "wall_seconds", *REFINED_COLUMNS, "hypervolume",
               "expected_utility", "cardinality", *ACTION_VARIANCE_COLUMNS, "env_version", "source", "check", "run")
SUMMARY_METRICS = (*REFINED_COLUMNS, "frames", "hypervolume", "expected_utility", "cardinality",
                   *ACTION_VARIANCE_COLUMNS)
SUMMARY_COLUMNS = ("preset", "learner", "kind", "n_seeds", "metric", "mean", "low", "high")
REFERENCES = ("planner", "greedy-reactive")
RESULTS_DIR = Path(__file__).parent / "results"
LABEL_MARK = "@"
"""Runs past the main budget are scored under ``LEARNER@LABEL`` (``score --label 7M``), rows of their own."""


def labelled(learner: str, label: str | None) -> str:
    """The row name of ``learner``'s runs scored under ``label`` (none: the main budget's row, ``learner``)."""
    return f"{learner}{LABEL_MARK}{label}" if label else learner


def past_budget(learners: pd.Series) -> pd.Series:
    """Which of these row names are runs past the main budget (:func:`labelled` with a label)."""
    return learners.str.contains(LABEL_MARK, regex=False)


def env_version(preset: str) -> str:
    return ENV_IDS[preset].rsplit("-", 1)[1]


def run_start(metrics: pd.DataFrame, config: dict) -> float:
    """The frames at which a run began to play its own preset: 0, or the first row of a run started from the
    networks of a run on another rung (``init_from``, the ladder as a curriculum), whose frames count that run's."""
    return float(metrics["frames"].iloc[0]) if config.get("init_from") else 0.0


def best_refined_within(metrics: pd.DataFrame, budget: float, start: float = 0.0) -> float:
    """The running best refined fraction at ``budget`` frames (``leaderboard.metrics.running_best``: the rows with
    ``frames <= budget``); NaN if the run stopped before it or started (``start``, :func:`run_start`) after it."""
    if metrics["frames"].iloc[-1] < budget or budget < start:
        return math.nan
    return float(running_best(metrics, np.array([budget]))[0])


def front_scores(points: np.ndarray) -> dict[str, float]:
    """Hypervolume, expected utility and cardinality of normalised ``Phi`` points."""
    return {"hypervolume": hypervolume(points), "expected_utility": expected_utility(points),
            "cardinality": cardinality(points)}


def action_variances(teams: dict, states: np.ndarray) -> dict[str, float]:
    """:data:`ACTION_VARIANCE_COLUMNS` of the front's teams (``pareto_teams.pt``: ``classes (n, S)``,
    ``vectors (n, S, D)``): each distinct weight vector of a class is one policy, however many slots it plays (MOI-IM's
    registry ``ids`` are not read: equal weights are one policy whoever stored them)."""
    classes = teams["classes"].numpy().reshape(-1)
    vectors = teams["vectors"].reshape(len(classes), -1).to(torch.float32)
    obs = torch.from_numpy(np.asarray(states, dtype=np.float32))
    row = {}
    for c, name in enumerate(CLASS_NAMES):
        policies = torch.unique(vectors[classes == c], dim=0)
        if len(policies) < 2:
            row[f"action_variance_{name}"] = math.nan
            continue
        actions = PolicyStack.from_vectors(policies)(obs.expand(len(policies), *obs.shape).contiguous())
        row[f"action_variance_{name}"] = expected_action_variance(actions.numpy())
    values = [v for v in row.values() if math.isfinite(v)]
    row["action_variance"] = float(np.mean(values)) if values else math.nan
    return row


def _config(run_dir: Path) -> dict:
    return json.loads((run_dir / "config.json").read_text())


def score_run(run_dir: str | Path, learner: str, source: str = "sweep", states_root: str | Path = STATES_DIR,
              check: str = "") -> dict:
    """One row of ``runs.csv`` (:data:`RUN_COLUMNS`) for the finished run in ``run_dir``; ``check`` says what the
    leaderboard verified of a submitted run (``leaderboard.validate``)."""
    run_dir = Path(run_dir)
    config = _config(run_dir)
    preset, seed = config["env_preset"], int(config["seed"])
    metrics = pd.read_csv(run_dir / "metrics.csv")
    front = pd.read_csv(run_dir / "pareto_front.csv")
    row = {"preset": preset, "learner": learner, "seed": seed, "frames": int(metrics["frames"].iloc[-1]),
           "wall_seconds": float(metrics["wall_seconds"].iloc[-1])}
    for label, budget in BUDGETS.items():
        row[f"best_refined_{label}"] = best_refined_within(metrics, budget, run_start(metrics, config))
    row["best_refined_end"] = float(metrics["best_refined_fraction"].max())
    row.update(front_scores(front[["phi0_norm", "phi1_norm"]].to_numpy()))
    teams_path = run_dir / "pareto_teams.pt"  # optional in a submission (leaderboard.validate)
    if teams_path.exists():
        row.update(action_variances(load_checkpoint(teams_path), load_states(preset, seed, states_root)))
    else:
        row.update(dict.fromkeys(ACTION_VARIANCE_COLUMNS, math.nan))
    row.update(env_version=env_version(preset), source=source, check=check, run=str(run_dir))
    return row


def reference_row(reference: str, preset: str, seed: int) -> dict:
    """One episode of the planner or the greedy reactive policy on the layout of ``(preset, seed)``."""
    from baselines.planner import plan, replay
    from baselines.reactive import reactive_rollout

    config = make_config(preset, layout_seed=seed)
    layout = layout_for_seed(config)
    if reference == "planner":
        result = replay(config, layout, plan(config, layout).actions)
    elif reference == "greedy-reactive":
        result = reactive_rollout(config, layout)
    else:
        raise ValueError(f"reference={reference!r} is unknown; expected one of {REFERENCES}")
    phi = normalise_fitness(result.team_fitness.numpy(), fitness_bounds(layout, config))
    refined = float(result.refined_fraction[0])
    row = dict.fromkeys(RUN_COLUMNS, math.nan)
    row.update(preset=preset, learner=reference, seed=seed, frames=0, best_refined_end=refined,
               **front_scores(phi), env_version=env_version(preset), source="reference", check="", run="")
    return row


def is_finished(run_dir: str | Path) -> bool:
    """Whether the run's final outputs belong to its metrics: ``pareto_front.csv`` is written at the end of a
    run, after the last ``metrics.csv``, so a run being extended (or killed while it was) has an older front; and a
    run the sweep finished says how many frames it played (``sweep.json``)."""
    run_dir = Path(run_dir)
    front, metrics, done = run_dir / "pareto_front.csv", run_dir / "metrics.csv", run_dir / DONE
    if not (front.exists() and metrics.exists()) or front.stat().st_mtime_ns < metrics.stat().st_mtime_ns:
        return False
    return not done.exists() or json.loads(done.read_text())["frames"] == played_frames(run_dir)


def sweep_runs(root: str | Path) -> list[tuple[Path, str]]:
    """``(run directory, learner)`` of every finished run (:func:`is_finished`) under a sweep's
    ``ROOT/<preset>/<learner>/seed<k>``."""
    return [(front.parent, front.parent.parent.name)
            for front in sorted(Path(root).glob("*/*/seed*/pareto_front.csv")) if is_finished(front.parent)]


CURVE_STEP = 25_000
"""Frames between the points of ``curves.csv`` (60 points for a 1.5 M-frame run)."""
KEY = ["preset", "learner", "seed"]


def curve_rows(metrics: pd.DataFrame, key: dict, start: float = 0.0) -> pd.DataFrame:
    """``curves.csv`` rows of one run: the running best refined fraction (``leaderboard.metrics.running_best``)
    and, where the learner has one, ``mu``, every :data:`CURVE_STEP` frames (every ``frames / rows`` where that is
    more, so that a run has at most one point a row) from ``start`` (:func:`run_start`) and at the run's end."""
    end = int(metrics["frames"].iloc[-1])
    step = max(CURVE_STEP, -(-end // len(metrics)))  # never more points than the run has rows
    grid = np.arange(0, end + 1, step)
    grid = np.unique(np.concatenate([grid[grid >= start], [int(start), end]]))  # its first and last rows included
    rows = pd.DataFrame({**key, "frames": grid, "best_refined": running_best(metrics, grid)})
    if set(MU_COLUMNS) <= set(metrics.columns):  # before the first row: its mu, the one the run started from
        idx = np.clip(np.searchsorted(metrics["frames"].to_numpy(), grid, side="right") - 1, 0, None)
        for column in MU_COLUMNS:
            rows[column] = metrics[column].to_numpy()[idx]
    return rows


def read_curve(run_dir: str | Path, key: dict) -> pd.DataFrame:
    """:func:`curve_rows` of the run in ``run_dir``, from where it started (:func:`run_start`)."""
    metrics = pd.read_csv(Path(run_dir) / "metrics.csv")
    return curve_rows(metrics, key, run_start(metrics, _config(Path(run_dir))))


def lineage_rows(lineage: pd.DataFrame, island: int, key: dict, bounds: np.ndarray, weights: np.ndarray
                 ) -> pd.DataFrame:
    """Fig. 6's tree: the ES products of one island (class ``island``) and the archive members they grew from,
    with ``descendants`` (ES products below each node) and ``fitness`` (the island's linear utility of the mean
    normalised ``Phi`` of the teams a policy played in; empty if none)."""
    es = lineage[(lineage["origin"] == "es") & (lineage["class"] == island)]
    parent_of = {int(i): int(p.split(";")[0]) for i, p in zip(es["id"], es["parents"].fillna("").astype(str)) if p}
    nodes = sorted(set(parent_of) | set(parent_of.values()))
    descendants = dict.fromkeys(nodes, 0)
    for child in sorted(parent_of, reverse=True):  # children after parents in id order: one backward pass
        descendants[parent_of[child]] += 1 + descendants[child]
    table = lineage.set_index("id").loc[nodes]
    phi = normalise_fitness(table[["mean_phi_0", "mean_phi_1"]].to_numpy(), bounds)
    return pd.DataFrame({**key, "island": island, "id": nodes, "parent": [parent_of.get(n, -1) for n in nodes],
                         "origin": table["origin"].to_numpy(), "generation": table["generation"].to_numpy(),
                         "descendants": [descendants[n] for n in nodes], "fitness": phi @ weights})


@dataclasses.dataclass
class Scores:
    """The stored results: one table per file of ``leaderboard/results/``."""

    runs: pd.DataFrame
    curves: pd.DataFrame
    fronts: pd.DataFrame
    lineage: pd.DataFrame

    FILES = ("runs", "curves", "fronts", "lineage")


def score_runs(runs: Iterable[tuple[Path, str]], source: str = "sweep", references: bool = True,
               states_root: str | Path = STATES_DIR, lineage_island: int = 1, checks: dict | None = None) -> Scores:
    """The tables of ``(run directory, learner)`` pairs, with reference rows for every layout they played;
    ``lineage`` holds island ``lineage_island``'s ES tree of every run that has ES products (MOI-IM); ``checks``
    what was verified of each run directory (submitted runs)."""
    rows, curves, fronts, lineages = [], [], [], []
    for run_dir, learner in runs:
        row = score_run(run_dir, learner, source, states_root, (checks or {}).get(run_dir, ""))
        rows.append(row)
        key = {name: row[name] for name in KEY}
        curves.append(read_curve(run_dir, key))
        front = pd.read_csv(Path(run_dir) / "pareto_front.csv")[["phi0_norm", "phi1_norm"]]
        fronts.append(pd.DataFrame({**key, **front}))
        lineage_path = Path(run_dir) / "lineage.csv"
        if lineage_path.exists():
            lineage = pd.read_csv(lineage_path, dtype={"parents": str})
            if (lineage["origin"] == "es").any():
                config = make_config(row["preset"], layout_seed=row["seed"])
                layout = layout_for_seed(config)
                lineages.append(lineage_rows(lineage, lineage_island, key, fitness_bounds(layout, config),
                                             np.asarray(config.utility_weights[lineage_island])))
    layouts = sorted({(row["preset"], row["seed"]) for row in rows})
    if references:
        rows += [reference_row(reference, preset, seed) for reference in REFERENCES for preset, seed in layouts]

    def table(parts: list[pd.DataFrame]) -> pd.DataFrame:
        return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=KEY)

    return Scores(pd.DataFrame(rows, columns=list(RUN_COLUMNS)), table(curves), table(fronts), table(lineages))


def summarise(runs: pd.DataFrame, seed: int = 0) -> pd.DataFrame:
    """``summary.csv`` from ``runs.csv``: per preset, learner and metric, the seeds with a value, their mean and
    95 % bootstrap interval."""
    rows = []
    for (preset, learner), group in runs.groupby(["preset", "learner"], sort=True):
        kind = "reference" if learner in REFERENCES else \
            "submitted" if (group["source"] == "submitted").all() else "learner"
        for metric in SUMMARY_METRICS:
            values = group[metric].to_numpy(dtype=np.float64)
            values = values[np.isfinite(values)]
            mean, low, high = bootstrap_ci(values, seed=seed) if len(values) else (math.nan,) * 3
            rows.append({"preset": preset, "learner": learner, "kind": kind, "n_seeds": len(values),
                         "metric": metric, "mean": float(mean), "low": float(low), "high": float(high)})
    return pd.DataFrame(rows, columns=list(SUMMARY_COLUMNS))


def merge(stored: pd.DataFrame, new: pd.DataFrame, runs: pd.DataFrame) -> pd.DataFrame:
    """``stored`` with ``new``'s rows added: every stored row of a run in ``runs`` (its preset, learner and seed)
    is replaced by ``new``'s rows of it, none if it has none; sorted by the key (stable: a run's rows keep their
    order)."""
    if stored.empty:
        both = new
    else:
        replaced = stored.set_index(KEY).index.isin(runs.set_index(KEY).index)
        both = pd.concat([stored[~replaced], new], ignore_index=True)
    return both.sort_values(KEY, kind="stable").reset_index(drop=True)


def write_results(scores: Scores, results_dir: str | Path = RESULTS_DIR) -> Scores:
    """Merge ``scores`` into the CSVs of ``results_dir`` and rewrite ``summary.csv`` and ``claims.csv``
    (``leaderboard.claims``); returns what is stored."""
    results_dir = Path(results_dir)
    repeated = scores.runs[scores.runs.duplicated(KEY, keep=False)]
    if len(repeated):
        raise ValueError(f"two runs scored with the same preset, learner and seed: "
                         f"{repeated[KEY + ['run']].to_dict('records')}; give them different learner names")
    merged = {}
    for name in Scores.FILES:
        path = results_dir / f"{name}.csv"
        stored = pd.read_csv(path, dtype={"learner": str}) if path.exists() else pd.DataFrame(columns=KEY)
        merged[name] = merge(stored, getattr(scores, name), scores.runs)
        write_csv_atomic(path, merged[name])
    stored = Scores(**merged)
    write_csv_atomic(results_dir / "summary.csv", summarise(stored.runs))
    write_csv_atomic(results_dir / "claims.csv", claims_table(Results(stored.runs, stored.curves, stored.fronts,
                                                                     stored.lineage)))
    return stored
