"""MOI-IM on every rung of the ladder: the table and the curves, from run directories.

    python docs/analysis/moiim_ladder.py [--runs runs/ladder] [--out docs/moiim_ladder.csv]

Reads ``RUNS/PRESET/seedS/metrics.csv`` (as written by ``python -m moiim train --preset PRESET --seed S --out
RUNS/PRESET/seedS``), and ``docs/ladder.csv`` (``python -m baselines.ladder``) for each rung's planner and random
search. Writes one row per preset and seed (the best refined fraction within 0.5 and 1.5 M frames, the frames
run) to ``--out``, one figure per rung beside it (``moiim_ladder_<rung>.png``: mean and 95 % interval over
seeds of each preset's curve), and ``moiim_operators.csv`` beside it: per preset and class, the medians over seeds
of ``moiim.diagnostics.operator_summary`` (does each island operator do its job). Prints, per preset, the mean
and range over seeds, then the rungs' reference rows from ``--ladder``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd

from leaderboard.figures import plot_seeds
from leaderboard.score import best_refined_within
from moiim.diagnostics import operator_summary
from moiim.storage import write_csv_atomic

BUDGETS = (500_000, 1_500_000)


def table(runs: Path) -> pd.DataFrame:
    rows = []
    for metrics_path in sorted(runs.glob("*/seed*/metrics.csv")):
        metrics = pd.read_csv(metrics_path)
        preset, seed = metrics_path.parent.parent.name, int(metrics_path.parent.name.removeprefix("seed"))
        end = int(metrics["frames"].iloc[-1])
        row = {"preset": preset, "rung": preset.split("-")[-1], "seed": seed, "frames": end,
               "command": f"python -m moiim train --preset {preset} --seed {seed} --frames {end:.3g}"}
        for budget in BUDGETS:  # a run that stopped before a budget has no value there
            row[f"best_refined_{budget / 1e6:g}M"] = best_refined_within(metrics, budget)
        rows.append(row)
    return pd.DataFrame(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=Path, default=Path("runs/ladder"))
    parser.add_argument("--out", type=Path, default=Path("docs/moiim_ladder.csv"))
    parser.add_argument("--ladder", type=Path, default=Path("docs/ladder.csv"))
    args = parser.parse_args()
    runs = table(args.runs)
    write_csv_atomic(args.out, runs)
    for rung, group in runs.groupby("rung"):
        dirs = {preset: [args.runs / preset / f"seed{s}" for s in g["seed"]] for preset, g in group.groupby("preset")}
        plot_seeds(dirs, args.out.with_name(f"{args.out.stem}_{rung}.png"))
    operators = operator_summary([args.runs / p / f"seed{s}" for p, s in zip(runs["preset"], runs["seed"])])
    operators.insert(0, "preset", operators.pop("run").str.split("/").str[0])
    medians = operators.groupby(["preset", "class"], sort=False).median(numeric_only=True).round(3).reset_index()
    write_csv_atomic(args.out.with_name("moiim_operators.csv"), medians)
    columns = [c for c in runs if c.startswith("best_refined")]
    summary = runs.groupby("preset")[columns].agg(["mean", "min", "max", "count"]).round(3)
    pd.set_option("display.width", 200)
    print(summary.to_string())
    if args.ladder.exists():
        print(pd.read_csv(args.ladder).to_string(index=False))


if __name__ == "__main__":
    main()
