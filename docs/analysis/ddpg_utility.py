"""Does the islands' DDPG learn its primitive? The class utility (eq. 9) its actors earn, against references.

    python docs/analysis/ddpg_utility.py RUN_DIR [RUN_DIR ...] [--updates 1000 3000]
    python docs/analysis/ddpg_utility.py RUN_DIR --fresh --updates 500 2000 [--action-l2 1] [--exploratory]

For each run (its checkpoint and layout), three teams of the run's preset composition play one episode on the
float32 engine, every agent of a class playing the same policy:

* ``ddpg``: each class plays its island's current DDPG actor;
* ``go-to-ore``: each agent heads for the densest quadrant of unrefined ore it senses and works
  (``baselines.reactive.GreedyReactivePolicy`` with no class to follow), the scripted primitive;
* ``random``: each class plays a fresh actor at the actor's own init.

``--updates N ...``: the DDPG team again after ``N`` more updates of each island's learner on its run's buffers,
held fixed (does the actor settle on the primitive, given more updates than the run gave it?). ``--fresh``: start
from fresh learners (seeded by the class) instead of the run's; ``--action-l2 W``: with that
``DDPGConfig.action_l2``; ``--exploratory``: on buffers of exploratory play on the run's layout instead of the
run's (400 episodes of the preset's team, half holding a random heading per agent with noise, half acting
uniformly at random; 2,000 trajectories per class, the buffers' capacity): can this DDPG learn the primitive from
data whose actions vary?

It prints the mean class utility per agent-step of each class in each team, the fraction refined, and for the
actors ``toward_<class>`` (``moiim.diagnostics.toward_ore`` on 20,000 states drawn from the class's buffer: 1 for
the go-to-ore policy, 0.25 for a constant heading where every quadrant is sensed). The check that the
findings apply: a DDPG actor earns at least the go-to-ore policy's utility.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from baselines.reactive import GreedyReactivePolicy
from mining_env.config import CLASS_NAMES, N_CLASSES, layout_for_seed
from mining_env.engine import BatchedMiningEngine, rollout
from moiim.buffers import TrajectoryBuffer
from moiim.ddpg import DDPGLearner
from moiim.diagnostics import toward_ore
from moiim.policy import PolicyStack, random_vectors
from moiim.run.storage import load_checkpoint
from moiim.run.directory import CHECKPOINT
from moiim.train import load_config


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


def exploratory_buffers(engine: BatchedMiningEngine, capacity: int, seed: int) -> list[TrajectoryBuffer]:
    """Per class, a buffer of exploratory play on ``engine``'s layout (the module docstring says how)."""
    generator, n = torch.Generator().manual_seed(seed), engine.batch_size
    buffers = [TrajectoryBuffer(capacity, engine.config.max_steps) for _ in range(N_CLASSES)]
    classes = engine.agent_classes[0]
    for _ in range(10):
        heading = torch.rand(n, engine.n_agents, 3, generator=generator) * 2 - 1
        holds = (torch.arange(n) < n // 2)[:, None, None]

        def explore(obs: torch.Tensor) -> torch.Tensor:
            noise = torch.rand(obs.shape[:-1] + (3,), generator=generator) * 2 - 1
            return torch.where(holds, (heading + 0.5 * noise).clamp(-1, 1), noise)

        played = rollout(engine, explore, record=True)
        for cls, buffer in enumerate(buffers):
            buffer.add_rollout(played.obs, played.actions, played.next_obs, played.utility, classes, cls)
    return buffers


def main(run_dirs: list[str], updates: list[int], fresh: bool = False, action_l2: float | None = None,
         exploratory: bool = False) -> pd.DataFrame:
    torch.set_num_threads(1)
    rows = []
    for run_dir in map(Path, run_dirs):
        config = load_config(run_dir)
        env = config.env_config()
        layout = layout_for_seed(env)
        engine = BatchedMiningEngine(env, layout, batch_size=1)
        classes = engine.agent_classes[0]
        state = load_checkpoint(run_dir / CHECKPOINT)["learner"]
        ddpg = config.ddpg if action_l2 is None else dataclasses.replace(config.ddpg, action_l2=action_l2)
        learners, buffers = [], []
        for cls, island_state in enumerate(state["islands"]):
            learner = DDPGLearner(ddpg, seed=cls)
            if not fresh:
                learner.load_state_dict(island_state["ddpg"])
            buffer = TrajectoryBuffer(config.buffer_capacity, env.max_steps)
            buffer.load_state_dict(island_state["buffer"])
            learners.append(learner)
            buffers.append(buffer)
        if exploratory:
            buffers = exploratory_buffers(BatchedMiningEngine(env, layout, batch_size=40), config.buffer_capacity,
                                          config.seed)
        probes = [buffer.transitions(buffer.draw(20_000, torch.Generator().manual_seed(1))).obs.float()
                  for buffer in buffers]

        def measure(team: str, policy, vectors: torch.Tensor | None = None) -> None:
            utility, refined = class_utility(engine, policy)
            heads = [toward_ore(v, states)[0] for v, states in zip(vectors, probes)] if vectors is not None \
                else [float("nan")] * N_CLASSES
            rows.append({"run": str(run_dir), "team": team, **dict(zip(CLASS_NAMES, utility.round(3))),
                         "refined": refined, **{f"toward_{name}": round(h, 2) for name, h in zip(CLASS_NAMES, heads)}})

        generator, done = torch.Generator().manual_seed(0), 0
        for total in sorted({0, *updates}):
            for learner, buffer in zip(learners, buffers):  # more updates on the run's own buffers, frozen
                if total > done:
                    learner.train(buffer, learner.draw_minibatches(buffer, total - done, generator))
            done = total
            actors = torch.stack([learner.actor_vector() for learner in learners])
            measure("ddpg" if total == 0 else f"ddpg +{total}", per_class_stack(actors, classes).act_teams, actors)
        measure("go-to-ore", GreedyReactivePolicy(torch.zeros_like(classes)))  # class 0 follows no one
        randoms = random_vectors(N_CLASSES, torch.Generator().manual_seed(0))
        measure("random", per_class_stack(randoms, classes).act_teams, randoms)
    table = pd.DataFrame(rows)
    print(table.to_string(index=False))
    return table


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dirs", nargs="+")
    parser.add_argument("--updates", type=int, nargs="*", default=[],
                        help="also after this many more DDPG updates on the run's buffers, frozen (e.g. 1000 3000)")
    parser.add_argument("--fresh", action="store_true", help="fresh learners instead of the run's")
    parser.add_argument("--action-l2", type=float, default=None, help="DDPGConfig.action_l2 (default: the run's)")
    parser.add_argument("--exploratory", action="store_true",
                        help="train on exploratory play on the run's layout instead of the run's buffers")
    args = parser.parse_args()
    main(args.run_dirs, args.updates, args.fresh, args.action_l2, args.exploratory)
