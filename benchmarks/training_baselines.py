"""Training throughput of every learner on one core: frames per second with learning, files and checkpoints.

(Not ``benchmarks/baselines.py``: a script of that name would shadow the ``baselines`` package.)

    python benchmarks/training_baselines.py [--preset c3] [--frames 30000]

Each learner of the registry (``baselines.learners``; by default the baselines, random search and ``moiim``, MOI-IM's
``paper-<preset>``) runs ``moiim.run.loop.train`` end to end on its config of the preset for about ``--frames``
frames (whole generations) in a temporary directory; the table gives frames per second, the share of the wall time spent playing teams' episodes
on the batched engine (``moiim.evaluation.TeamEvaluator.evaluate``: the mainlands, MRL's island teams; not the
islands' own rollouts) and the share spent in SB3's PPO updates (``PPO.train``: MO-AIM's and MRL's islands);
then the engine with per-agent policies alone, measured right after each run (:class:`EngineRate`), and the
ratio of the two rates: how much of the engine's speed the learner keeps.
"""

from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np
import torch

from baselines.learners import LEARNERS
from mining_env.config import layout_for_seed, make_config as make_env_config
from moiim.evaluation import TeamEvaluator
from moiim.policy import random_vectors


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", default="c3", help="an environment preset (default: c3)")
    parser.add_argument("--frames", type=int, default=30_000)
    parser.add_argument("--learners", nargs="*", default=["nsga2", "spea2", "moaim", "mrl", "random-search", "moiim"],
                        choices=list(LEARNERS))
    args = parser.parse_args()
    torch.set_num_threads(1)

    playing = {"seconds": 0.0}
    evaluate = TeamEvaluator.evaluate

    def timed(self, *a, **k):
        started = time.perf_counter()
        out = evaluate(self, *a, **k)
        playing["seconds"] += time.perf_counter() - started
        return out

    TeamEvaluator.evaluate = timed
    from stable_baselines3 import PPO

    updating = {"seconds": 0.0}
    ppo_train = PPO.train

    def timed_train(self):
        started = time.perf_counter()
        ppo_train(self)
        updating["seconds"] += time.perf_counter() - started

    PPO.train = timed_train
    rows = []
    engine_rate = EngineRate(args.preset)
    for name in args.learners:
        playing["seconds"] = updating["seconds"] = 0.0
        with tempfile.TemporaryDirectory() as out:
            started = time.perf_counter()
            spec = LEARNERS[name]
            metrics = spec.train(spec.preset(args.preset, total_frames=args.frames), out, progress=False)
            label = f"{name} ({args.preset})"
            wall = time.perf_counter() - started
        frames = int(metrics["frames"].iloc[-1])
        rows.append((label, frames, len(metrics), wall, playing["seconds"], updating["seconds"], engine_rate()))

    print(f"training on {args.preset}, 1 torch thread, about {args.frames:,} frames each, files and checkpoints "
          f"included")
    print(f"engine: TeamEvaluator.evaluate of {ENGINE_BATCH} random per-agent teams, {ENGINE_ROLLOUTS} episodes "
          "right after each learner's run; ratio = training frames/s over it")
    print(f"{'learner':<24}{'frames':>9}{'gens':>6}{'seconds':>9}{'frames/s':>10}{'playing':>9}{'PPO':>6}"
          f"{'engine/s':>10}{'ratio':>7}")
    for label, frames, generations, wall, seconds, ppo, engine in rows:
        print(f"{label:<24}{frames:>9,}{generations:>6}{wall:>9.1f}{frames / wall:>10,.0f}{seconds / wall:>9.0%}"
              f"{ppo / wall:>6.0%}{engine:>10,.0f}{frames / wall / engine:>7.2f}")


ENGINE_BATCH = 20
"""Teams per engine call of the reference rate: the mainlands' population size."""
ENGINE_ROLLOUTS = 10


class EngineRate:
    """The engine with per-agent policies on the preset's layout, as the learners call it
    (``moiim.evaluation.TeamEvaluator.evaluate``, random actors): env steps per second, measured when called, so
    that each learner's ratio is taken under the load of its own run."""

    def __init__(self, preset: str):
        config = make_env_config(preset)
        layout = layout_for_seed(config)
        self.evaluator = TeamEvaluator(config, layout)
        self.classes = np.tile(np.asarray(layout.agent_classes), (ENGINE_BATCH, 1))
        self.vectors = random_vectors(self.classes.size, torch.Generator().manual_seed(0))
        self.evaluator.evaluate(self.classes, self.vectors)  # warm up

    def __call__(self) -> float:
        started, frames = time.perf_counter(), 0
        for _ in range(ENGINE_ROLLOUTS):
            frames += self.evaluator.evaluate(self.classes, self.vectors).frames
        return frames / (time.perf_counter() - started)


if __name__ == "__main__":
    main()
