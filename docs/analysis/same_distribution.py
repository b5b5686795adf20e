"""Do two sets of seeded MOI-IM runs agree in distribution? The check for a change that alters floating-point order.

    python docs/analysis/same_distribution.py --before RUN_DIR ... --after RUN_DIR ... [--frames 5e5] [--out CSV]

A change that only re-orders floating-point sums (a batched product, grouped rows) leaves a seeded run the same run
for a while and then, through the episodes' sensitivity to the actions, a different sample of the same process.
Such a change is accepted when the runs it gives and the runs before it agree in distribution. For every metric of
``metrics.csv`` below, over the generations within ``--frames`` of each run (the best refined fraction: its running
best there; every other metric: its mean over those generations, which a single generation's value is too noisy
for), this prints and writes the values per seed before and after, their means and standard deviations over seeds,
and the two-sided Mann-Whitney U test's p-value (``scipy.stats.mannwhitneyu``; with 5 runs a side, p < 0.05 needs
the two sets nearly apart).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.stats import mannwhitneyu

from leaderboard.score import best_refined_within
from moiim.run.storage import write_csv_atomic
from moiim.train import load_config

METRICS = ("best_refined_fraction", "mean_refined_fraction", "hypervolume", "elite_slots_island",
           "elite_slots_island_lineage", "ae_loss", "critic_loss")
"""The metrics compared; ``ae_loss`` and ``critic_loss`` are the means over the islands' columns."""


def values_at(run: Path, frames: float) -> dict[str, float]:
    metrics = pd.read_csv(run / "metrics.csv")
    if metrics["frames"].iloc[-1] < frames:
        raise SystemExit(f"{run} stopped at {metrics['frames'].iloc[-1]:,} frames, before --frames {frames:,.0f}")
    within = metrics[metrics["frames"] <= frames]
    out = {}
    for name in METRICS:
        if name == "best_refined_fraction":
            out[name] = best_refined_within(metrics, frames)
        elif name in metrics:
            out[name] = float(within[name].mean())
        else:  # per island: the mean over the classes' columns
            out[name] = float(np.nanmean(within[[c for c in metrics.columns if c.startswith(name + "_")]]))
    return out


def compare(before: list[Path], after: list[Path], frames: float) -> pd.DataFrame:
    sides = {}
    for side, runs in (("before", before), ("after", after)):
        seeds = [load_config(run).seed for run in runs]
        sides[side] = pd.DataFrame([values_at(run, frames) for run in runs], index=seeds).sort_index()
    rows = []
    for name in METRICS:
        a, b = sides["before"][name].to_numpy(), sides["after"][name].to_numpy()
        rows.append({"metric": name, "frames": int(frames), "mean_before": a.mean(), "sd_before": a.std(ddof=1),
                     "mean_after": b.mean(), "sd_after": b.std(ddof=1),
                     "p_mannwhitney": mannwhitneyu(a, b, alternative="two-sided").pvalue,
                     "before": " ".join(f"{v:.4g}" for v in a), "after": " ".join(f"{v:.4g}" for v in b),
                     "seeds_before": " ".join(map(str, sides["before"].index)),
                     "seeds_after": " ".join(map(str, sides["after"].index))})
    return pd.DataFrame(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--before", type=Path, nargs="+", required=True)
    parser.add_argument("--after", type=Path, nargs="+", required=True)
    parser.add_argument("--frames", type=float, default=500_000)
    parser.add_argument("--out", type=Path, help="CSV to write (the table printed)")
    args = parser.parse_args()
    table = compare(args.before, args.after, args.frames)
    with pd.option_context("display.width", 200, "display.max_columns", 20):
        shown = table.drop(columns=["seeds_before", "seeds_after"])
        print(shown.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    if args.out:
        write_csv_atomic(args.out, table)
    if np.any(table["p_mannwhitney"] < 0.05):
        print("at least one metric differs at p < 0.05")


if __name__ == "__main__":
    main()
