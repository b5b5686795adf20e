"""Does the islands' DDPG learn its primitive? The class utility (eq. 9) its actors earn, against references.

    python docs/analysis/ddpg_utility.py RUN_DIR [RUN_DIR ...]

For each run (its checkpoint and layout), three teams of the run's preset composition play one episode on the
float32 engine, every agent of a class playing the same policy:

* ``ddpg``: each class plays its island's current DDPG actor;
* ``go-to-ore``: each agent heads for the densest quadrant of unrefined ore it senses and works
  (``baselines.reactive.GreedyReactivePolicy`` with no class to follow), the scripted primitive;
* ``random``: each class plays a fresh actor at the actor's own init.

It prints the mean class utility per agent-step of each class in each team, and the fraction refined. Issue 10's
acceptance check: a DDPG actor earns at least the go-to-ore policy's utility.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from baselines.reactive import GreedyReactivePolicy
from mining_env.config import CLASS_NAMES, N_CLASSES, layout_for_seed
from mining_env.engine import BatchedMiningEngine, rollout
from moiim.ddpg import DDPGLearner
from moiim.policy import PolicyStack, random_vectors
from moiim.storage import load_checkpoint
from moiim.train import CHECKPOINT, load_config


def class_utility(engine: BatchedMiningEngine, policy) -> tuple[np.ndarray, float]:
    """Mean utility per agent-step of each class, and the refined fraction, of one episode of ``policy``."""
    result = rollout(engine, policy, record=True)
    classes = engine.agent_classes[0]
    per_agent = result.utility[0].mean(0)
    return np.array([float(per_agent[classes == c].mean()) for c in range(N_CLASSES)]), \
        float(result.refined_fraction[0])


def per_class_stack(vectors: torch.Tensor, classes: torch.Tensor) -> PolicyStack:
    """A stack where every slot plays its class's vector (``vectors (3, D)``)."""
    return PolicyStack.from_vectors(vectors[classes])


def main(run_dirs: list[str]) -> pd.DataFrame:
    torch.set_num_threads(1)
    rows = []
    for run_dir in map(Path, run_dirs):
        config = load_config(run_dir)
        env = config.env_config()
        layout = layout_for_seed(env)
        engine = BatchedMiningEngine(env, layout, batch_size=1)
        classes = engine.agent_classes[0]
        state = load_checkpoint(run_dir / CHECKPOINT)
        ddpg = []
        for island_state in state["islands"]:
            learner = DDPGLearner(config.ddpg)
            learner.load_state_dict(island_state["ddpg"])
            ddpg.append(learner.actor_vector())
        teams = {
            "ddpg": per_class_stack(torch.stack(ddpg), classes).act_teams,
            "go-to-ore": GreedyReactivePolicy(torch.zeros_like(classes)),  # class 0 follows no one
            "random": per_class_stack(random_vectors(N_CLASSES, torch.Generator().manual_seed(0)), classes).act_teams,
        }
        for team, policy in teams.items():
            utility, refined = class_utility(engine, policy)
            rows.append({"run": str(run_dir), "team": team, **dict(zip(CLASS_NAMES, utility.round(3))),
                         "refined": refined})
    table = pd.DataFrame(rows)
    print(table.to_string(index=False))
    return table


if __name__ == "__main__":
    main(sys.argv[1:])
