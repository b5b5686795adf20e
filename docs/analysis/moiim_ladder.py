"""MOI-IM on every rung of the ladder: the table and the curves, from run directories.

    python docs/analysis/moiim_ladder.py [--runs runs/ladder runs/ablation] [--out docs/findings/moiim_ladder.csv]

A run is a preset's run when its ``config.json`` is that preset's config (``moiim.config.PRESETS``, whatever
the seed and the run control), wherever it lies under ``--runs``: ``python -m moiim train --preset tuned-c3``
and ``--preset shared-c3 --set immigrants=5 --set progress_bonus=0.01 --set ddpg.action_l2=1`` make the same
run. Other runs (the ablation's variants, other learners') are skipped. Reads ``docs/ladder.csv`` (``python -m baselines.ladder``)
for each rung's random search.

Writes one row per preset and seed (the best refined fraction within 0.5 and 1.5 M frames, the frames run) to
``--out``; the rows of presets none of whose runs are here are kept from the ``--out`` already there, so that a
table measured over several sessions or machines is not erased by the runs one of them holds. One figure per rung
beside it (``moiim_ladder_<rung>.png``: mean and 95 % interval over seeds of each preset whose runs are here; the
planner, the reactive team with chosen headings and the best random search at 1.5 M frames as lines), and
``moiim_operators.csv``: per preset and class, the medians over seeds of ``moiim.diagnostics.operator_summary``
(does each island operator do its job), kept the same way. Prints, per preset, the mean and range over seeds.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd

from leaderboard.figures import plot_seeds
from leaderboard.score import best_refined_within
from moiim.config import PRESETS
from moiim.diagnostics import operator_summary
from moiim.run.directory import read_config
from moiim.run.storage import write_csv_atomic
from moiim.train import MOIIM, TrainConfig

BUDGETS = (500_000, 1_500_000)


def preset_runs(roots: list[Path]) -> dict[Path, tuple[str, int]]:
    """Every run directory under ``roots`` whose config is a preset's, and that preset's name and the seed."""
    presets = {name: config.learner_fields() for name, config in PRESETS.items() if name != "demo"}
    found = {}
    for root in roots:
        for config_path in sorted(root.glob("*/seed*/config.json")):
            run = config_path.parent
            algorithm, values = read_config(run)
            if algorithm != MOIIM.ALGORITHM or not (run / "metrics.csv").exists():
                continue
            config = TrainConfig.from_dict(values)
            mine = config.learner_fields()
            name = next((name for name, fields in presets.items() if fields == mine), None)
            if name is not None:
                found[run] = (name, config.seed)
    return found


def table(runs: dict[Path, tuple[str, int]]) -> pd.DataFrame:
    rows = []
    for run, (preset, seed) in runs.items():
        metrics = pd.read_csv(run / "metrics.csv")
        end = int(metrics["frames"].iloc[-1])
        row = {"preset": preset, "rung": PRESETS[preset].env_preset, "seed": seed, "frames": end,
               "command": f"python -m moiim train --preset {preset} --seed {seed} --frames {end:.3g}"}
        for budget in BUDGETS:  # a run that stopped before a budget has no value there
            row[f"best_refined_{budget / 1e6:g}M"] = best_refined_within(metrics, budget)
        rows.append(row)
    return pd.DataFrame(rows).sort_values(["rung", "preset", "seed"], ignore_index=True)


def keep_others(new: pd.DataFrame, path: Path) -> pd.DataFrame:
    """``new`` and the rows of ``path`` (if it exists) whose preset has no row in ``new``."""
    if not path.exists():
        return new
    old = pd.read_csv(path)
    return pd.concat([old[~old["preset"].isin(new["preset"])], new], ignore_index=True)


def reference_lines(ladder: pd.DataFrame, rung: str) -> pd.DataFrame:
    """The rung's planner, reactive team with chosen headings and best random-search variant at 1.5 M frames on
    layouts 0 to 4, one row per layout, as ``plot_seeds`` draws references."""
    rows = ladder[ladder["rung"] == rung]
    search = rows[rows["method"].str.startswith("random-search") & (rows["frames"] == BUDGETS[-1])]
    chosen = [rows[rows["method"].isin(["planner", "reactive, best headings"])]]
    chosen += [search.loc[[search["mean"].idxmax()]]] if len(search) else []
    return pd.DataFrame([{"learner": row["method"] + (" at 1.5 M" if row["frames"] else ""),
                          "best_refined_end": float(value)}
                         for part in chosen for _, row in part.iterrows() for value in row["per_seed"].split()],
                        columns=["learner", "best_refined_end"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=Path, nargs="+", default=[Path("runs/ladder"), Path("runs/ablation")])
    parser.add_argument("--out", type=Path, default=Path("docs/findings/moiim_ladder.csv"))
    parser.add_argument("--ladder", type=Path, default=Path("docs/ladder.csv"))
    args = parser.parse_args()
    found = preset_runs(args.runs)
    if not found:
        raise SystemExit(f"no run of a preset under {[str(r) for r in args.runs]}")
    runs = table(found)
    ladder = pd.read_csv(args.ladder) if args.ladder.exists() else pd.DataFrame(columns=["rung", "method", "frames",
                                                                                             "per_seed", "mean"])
    for rung, group in runs.groupby("rung"):
        dirs = {preset: [run for run, (name, _) in found.items() if name == preset] for preset in group["preset"]}
        plot_seeds(dirs, args.out.with_name(f"{args.out.stem}_{rung}.png"), f"MOI-IM on {rung}",
                   reference_lines(ladder, rung))

    operators = operator_summary(list(found))
    preset_of = {f"{run.parent.name}/{run.name}": preset for run, (preset, _) in found.items()}  # its "run" key
    operators.insert(0, "preset", operators.pop("run").map(preset_of))
    medians = operators.groupby(["preset", "class"], sort=False).median(numeric_only=True).round(3).reset_index()
    operators_path = args.out.with_name("moiim_operators.csv")
    write_csv_atomic(operators_path, keep_others(medians, operators_path))
    runs = keep_others(runs, args.out)
    write_csv_atomic(args.out, runs)

    columns = [c for c in runs if c.startswith("best_refined")]
    summary = runs.groupby("preset")[columns].agg(["mean", "min", "max", "count"]).round(3)
    pd.set_option("display.width", 200)
    print(summary.to_string())


if __name__ == "__main__":
    main()
