"""What stops IPPO or MAPPO on a rung: does any sampled episode refine an ore, and does the deterministic team follow?

    python docs/analysis/marl_exploration.py runs/sweep/c3/ippo [runs/sweep/c3-wholemap/mappo ...]

Reads the ``metrics.csv`` of every run directory (``seed<k>``) under each argument (``baselines.marl`` writes one
row per iteration: ``return_w<i>``, the mean team return of the episodes weight ``i``'s experiment collected with
its stochastic policies, and ``refined_w<i>``, the refined fraction of its deterministic team's evaluation
episode). Both objectives count refined ores, so a positive mean return means that at least one collected episode
refined an ore: an iteration without one gives PPO nothing to follow. Every agent's reward is the team's (with the
default ``utility_coef=0``), so per-class returns are the team's: a failure here is one of exploration or of
frames, not of credit between classes. A run with ``utility_coef > 0`` is refused: its returns hold the class
utility too (``docs/analysis/marl_stages.py`` reads such a run's stages instead).

Prints one row per run and weight: iterations, iterations whose episodes refined an ore, the first such
iteration, the mean return of the first and the last tenth of the iterations (does the stochastic team improve),
the first iteration whose deterministic team refines, and that team's best refined fraction. Then, per argument,
the counts summed over seeds and weights.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

from moiim.run.directory import read_config


def weight_rows(metrics: pd.DataFrame) -> list[dict]:
    """One row per weight of a run's ``metrics.csv``."""
    rows = []
    tenth = max(1, len(metrics) // 10)
    for i in range(sum(column.startswith("return_w") for column in metrics.columns)):
        returns, refined = metrics[f"return_w{i}"].to_numpy(), metrics[f"refined_w{i}"].to_numpy()
        sampled = np.flatnonzero(returns > 0)
        followed = np.flatnonzero(refined > 0)
        rows.append({
            "weight": i,
            "iterations": len(returns),
            "iterations_refining": len(sampled),
            "first_refining": int(sampled[0]) + 1 if len(sampled) else None,
            "return_first_tenth": float(returns[:tenth].mean()),
            "return_last_tenth": float(returns[-tenth:].mean()),
            "first_team_refining": int(followed[0]) + 1 if len(followed) else None,
            "team_best_refined": float(refined.max()),
        })
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("learner_dirs", type=Path, nargs="+", help="a <preset>/<learner> directory of a sweep")
    args = parser.parse_args()
    pd.set_option("display.width", 200)
    for learner_dir in args.learner_dirs:
        rows = []
        for run in sorted(learner_dir.glob("seed*")):
            if not (run / "metrics.csv").exists():
                continue
            if read_config(run)[1].get("utility_coef", 0) > 0:
                raise SystemExit(f"{run}: utility_coef > 0, so a positive return need not mean a refined ore; "
                                 f"python docs/analysis/marl_stages.py {run} shows how far its episodes get")
            for row in weight_rows(pd.read_csv(run / "metrics.csv")):
                rows.append({"seed": run.name.removeprefix("seed"), **row})
        if not rows:
            raise SystemExit(f"{learner_dir}: no seed*/metrics.csv under it")
        table = pd.DataFrame(rows).astype({"first_refining": "Int64", "first_team_refining": "Int64"})
        print(f"\n{learner_dir}\n{table.to_string(index=False, float_format=lambda v: f'{v:.4f}')}")
        print(f"{learner_dir}: {table.iterations_refining.sum()} of {table.iterations.sum()} iterations collected an "
              f"episode that refines an ore ({(table.iterations_refining > 0).sum()} of {len(table)} weights' "
              f"experiments ever did); the deterministic team refines in {table.first_team_refining.notna().sum()} "
              f"of {len(table)}; mean return, first tenth {table.return_first_tenth.mean():.4f}, last tenth "
              f"{table.return_last_tenth.mean():.4f}")


if __name__ == "__main__":
    main()
