"""An ablation table of MOI-IM: each variant's best refined fraction per seed, against the presets it changes.

    python -m moiim train --preset paper-c1 --set progress_bonus=0.01 --seed S --frames 5e5 \\
        --out runs/ablation/paper-c1+progress_bonus=0.01/seedS
    python docs/analysis/ablation.py [--runs runs/ablation] [--out docs/findings/ablation.csv] [--bases docs/findings/moiim_ladder.csv]

Reads ``RUNS/VARIANT/seedS/{config.json,metrics.csv}``. A variant's changes are read from its runs' ``config.json``
against every ``moiim.config.PRESETS`` entry of the same rung but ``tuned-*`` (which is one of the variants): the
preset it differs from in the fewest fields is
its base, and those fields are its changes. The bases' own runs are taken from ``--bases`` (the ladder's table of
``docs/analysis/moiim_ladder.py``, same seeds and budgets) where they are not among the runs. Writes one row per
variant and seed (the best refined fraction within each budget the run reached) to ``--out`` and prints, per
variant, the mean and range over seeds. The table accumulates: a variant of the ``--out`` already there that has no
run under ``--runs`` (its runs were made on another machine) keeps its stored rows.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd

from leaderboard.score import best_refined_within
from moiim.config import NESTED_CONFIGS, PRESETS
from moiim.run.storage import write_csv_atomic
from moiim.train import load_config

BUDGETS = (500_000, 1_500_000, 3_000_000)


def changes(config) -> tuple[str, str]:
    """The nearest preset of ``config``'s rung and the fields that differ from it, as ``name=value`` pairs."""
    mine = config.learner_fields()  # how a run is run is never a variant's change
    best = None
    for name, preset in PRESETS.items():
        if name.startswith("tuned-"):  # a combination of the variants measured here, not a base of theirs
            continue
        theirs = preset.learner_fields()
        if theirs["env_preset"] != mine["env_preset"]:
            continue
        differ = [f"{k}={mine[k]}" for k in mine if k not in NESTED_CONFIGS and mine[k] != theirs[k]]
        differ += [f"{k}.{field}={value}" for k in NESTED_CONFIGS for field, value in mine[k].items()
                   if value != theirs[k][field]]  # a nested config's changed fields, not its whole dict
        if best is None or len(differ) < len(best[1]):
            best = (name, differ)
    return best[0], " ".join(best[1])


def table(runs: Path) -> pd.DataFrame:
    rows = []
    for metrics_path in sorted(runs.glob("*/seed*/metrics.csv")):
        run = metrics_path.parent
        metrics = pd.read_csv(metrics_path)
        base, changed = changes(load_config(run))
        end = int(metrics["frames"].iloc[-1])
        row = {"variant": run.parent.name, "base": base, "changes": changed or "(none)",
               "seed": int(run.name.removeprefix("seed")), "frames": end}
        for budget in BUDGETS:  # a run that stopped before a budget has no value there
            row[f"best_refined_{budget / 1e6:g}M"] = best_refined_within(metrics, budget)
        rows.append(row)
    return pd.DataFrame(rows)


def with_bases(runs: pd.DataFrame, bases: pd.DataFrame) -> pd.DataFrame:
    """``runs`` and, for each base preset that has no run of its own there, its rows of ``bases``."""
    missing = sorted(set(runs["base"]) - set(runs["variant"]))
    rows = bases[bases["preset"].isin(missing)].rename(columns={"preset": "variant"})
    rows = rows.assign(base=rows["variant"], changes="(the preset; docs/findings/moiim_ladder.csv)")
    return pd.concat([rows[[c for c in runs if c in rows]], runs], ignore_index=True)


def with_stored(runs: pd.DataFrame, stored: pd.DataFrame) -> pd.DataFrame:
    """``runs`` and the rows of ``stored`` whose variant has none there, sorted by variant and seed."""
    kept = stored[~stored["variant"].isin(runs["variant"])]
    return pd.concat([kept, runs], ignore_index=True).sort_values(["variant", "seed"], ignore_index=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=Path, default=Path("runs/ablation"))
    parser.add_argument("--out", type=Path, default=Path("docs/findings/ablation.csv"))
    parser.add_argument("--bases", type=Path, default=Path("docs/findings/moiim_ladder.csv"))
    args = parser.parse_args()
    runs = table(args.runs)
    if args.bases.exists():
        runs = with_bases(runs, pd.read_csv(args.bases))
    if args.out.exists():
        runs = with_stored(runs, pd.read_csv(args.out))
    runs = runs.dropna(axis=1, how="all")  # a budget no run reached
    write_csv_atomic(args.out, runs)
    columns = [c for c in runs if c.startswith("best_refined")]
    summary = runs.groupby(["variant", "base", "changes"])[columns].agg(["mean", "min", "max", "count"]).round(3)
    pd.set_option("display.width", 200)
    print(summary.to_string())


if __name__ == "__main__":
    main()
