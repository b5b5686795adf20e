"""How far along the chain of stages the episodes of a finished IPPO or MAPPO run get, and how spread its policies
are: where exploration stops when no episode refines an ore.

    python docs/analysis/marl_stages.py runs/probe/ippo-c2wm [runs/shape/ippo-c2wm-u0.01 ...]

An ore is refined after three stages, each needing ``coupling`` working agents of one class inside its radius at
once (rovers mark, excavators extract, refiners refine), and only refining moves the objectives, so a run whose
episodes never refine has no reward to follow (with the default ``utility_coef=0``). For each run directory this
loads its last checkpoint (``baselines.marl``: the networks, the generators), collects one iteration of
``n_envs`` episodes per weight with the stochastic policies, as the next iteration of the run would, and prints
per weight: the ores at each stage when the episodes end (summed over them), the share of episodes in which some
ore got at least that far, and per class the policy's mean ``|loc|`` and mean ``scale`` (BenchMARL's
``TanhNormal``: ``loc`` 0 and ``scale`` about 0.87 is its widest, near the uniform law on ``[-1, 1]``), its largest
``|loc|`` and its actions' lowest stored log-probability (past ``|loc|`` of about 9 float32's ``tanh`` rounds to 1, the
log-probability of an action stored at the bound is taken far from where it was drawn, and the next update can
overflow PPO's ratio: the learner then redoes it with the ratio capped, ``baselines.marl.MAX_LOG_RATIO``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd
import torch

from baselines.marl import learner_of_run
from mining_env.config import STAGE_NAMES
from mining_env.torchrl_env import state_stages
from moiim.run.directory import CHECKPOINT
from moiim.run.storage import load_checkpoint


def weight_rows(run: Path) -> list[dict]:
    """One row per weight of the run in ``run``: one iteration's episodes from its last checkpoint."""
    try:  # the checkpoint holds every network: a curriculum run's start (init_from) need not be on disk
        learner = learner_of_run(run, init_from="")
    except ValueError as error:
        raise SystemExit(str(error))
    learner.load_state_dict(load_checkpoint(run / CHECKPOINT)["learner"])
    rows = []
    for i, experiment in enumerate(learner.experiments):
        batch = next(iter(experiment.collector))
        done = batch.get(("next", "done")).squeeze(-1)
        stages = state_stages(batch.get(("next", "state"))[done], learner.layout.n_agents, learner.layout.n_ores)
        row = {"weight": i, "episodes": len(stages)}
        row.update({f"ores_{name}": int((stages == stage).sum()) for stage, name in enumerate(STAGE_NAMES)})
        row.update({f"episodes_{name}": float((stages >= stage).any(dim=1).float().mean())
                    for stage, name in enumerate(STAGE_NAMES) if stage})
        for group in experiment.group_map:
            row[f"{group}_loc"] = float(batch.get((group, "loc")).abs().mean())
            row[f"{group}_scale"] = float(batch.get((group, "scale")).mean())
            row[f"{group}_loc_max"] = float(batch.get((group, "loc")).abs().max())
            row[f"{group}_log_prob_min"] = float(batch.get((group, "log_prob")).min())
        rows.append(row)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", type=Path, nargs="+", help="a run directory of ippo or mappo")
    args = parser.parse_args()
    torch.set_num_threads(1)
    pd.set_option("display.width", 250)
    for run in args.runs:
        table = pd.DataFrame(weight_rows(run))
        print(f"\n{run}\n{table.to_string(index=False, float_format=lambda v: f'{v:.3f}')}")


if __name__ == "__main__":
    main()
