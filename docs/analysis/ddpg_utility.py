"""Does the islands' DDPG learn its primitive? The class utility (eq. 9) its actors earn, against references.

    python docs/analysis/ddpg_utility.py RUN_DIR [RUN_DIR ...] [--updates 1000 3000]

For each run (its checkpoint and layout), three teams of the run's preset composition play one episode on the
float32 engine, every agent of a class playing the same policy:

* ``ddpg``: each class plays its island's current DDPG actor;
* ``go-to-ore``: each agent heads for the densest quadrant of unrefined ore it senses and works
  (``baselines.reactive.GreedyReactivePolicy`` with no class to follow), the scripted primitive;
* ``random``: each class plays a fresh actor at the actor's own init.

``--updates N ...``: the DDPG team again after ``N`` more updates of each island's learner on its run's buffers,
held fixed (does the actor settle on the primitive, given more updates than the run gave it?).

It prints the mean class utility per agent-step of each class in each team, and the fraction refined. Issue 10's
acceptance check: a DDPG actor earns at least the go-to-ore policy's utility.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from baselines.reactive import GreedyReactivePolicy
from mining_env.config import CLASS_NAMES, N_CLASSES, layout_for_seed
from mining_env.engine import BatchedMiningEngine, rollout
from moiim.buffers import TrajectoryBuffer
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


def main(run_dirs: list[str], updates: list[int]) -> pd.DataFrame:
    torch.set_num_threads(1)
    rows = []
    for run_dir in map(Path, run_dirs):
        config = load_config(run_dir)
        env = config.env_config()
        layout = layout_for_seed(env)
        engine = BatchedMiningEngine(env, layout, batch_size=1)
        classes = engine.agent_classes[0]
        state = load_checkpoint(run_dir / CHECKPOINT)
        learners, buffers = [], []
        for island_state in state["islands"]:
            learner = DDPGLearner(config.ddpg)
            learner.load_state_dict(island_state["ddpg"])
            buffer = TrajectoryBuffer(config.buffer_capacity, env.max_steps)
            buffer.load_state_dict(island_state["buffer"])
            learners.append(learner)
            buffers.append(buffer)

        def measure(team: str, policy) -> None:
            utility, refined = class_utility(engine, policy)
            rows.append({"run": str(run_dir), "team": team, **dict(zip(CLASS_NAMES, utility.round(3))),
                         "refined": refined})

        generator, done = torch.Generator().manual_seed(0), 0
        for total in sorted({0, *updates}):
            for learner, buffer in zip(learners, buffers):  # more updates on the run's own buffers, frozen
                if total > done:
                    learner.train(buffer, learner.draw_minibatches(buffer, total - done, generator))
            done = total
            actors = torch.stack([learner.actor_vector() for learner in learners])
            measure("ddpg" if total == 0 else f"ddpg +{total}", per_class_stack(actors, classes).act_teams)
        measure("go-to-ore", GreedyReactivePolicy(torch.zeros_like(classes)))  # class 0 follows no one
        measure("random", per_class_stack(random_vectors(N_CLASSES, torch.Generator().manual_seed(0)),
                                          classes).act_teams)
    table = pd.DataFrame(rows)
    print(table.to_string(index=False))
    return table


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dirs", nargs="+")
    parser.add_argument("--updates", type=int, nargs="*", default=[],
                        help="also after this many more DDPG updates on the run's buffers, frozen (e.g. 1000 3000)")
    args = parser.parse_args()
    main(args.run_dirs, args.updates)
