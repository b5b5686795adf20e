"""MOI-IM training throughput: frames per second with learning included, on one core, and where the time goes.

    python benchmarks/training.py [--preset paper-c3] [--generations 60]

Runs the loop of ``moiim.train`` (the same methods, in the same order) and times each phase of alg. 2:
the mainland (evaluation, buffers, NSGA-II), the islands' NS-ES rollouts, DDPG, and the period ends
(autoencoder retrains, archives, migration).
"""

from __future__ import annotations

import argparse
import time
from collections import defaultdict

import torch

from moiim.config import PRESETS, make_train_config
from moiim.train import MOIIM


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", choices=sorted(PRESETS), default="paper-c3")
    parser.add_argument("--generations", type=int, default=60)
    args = parser.parse_args()
    torch.set_num_threads(1)

    config = make_train_config(args.preset)
    run = MOIIM(config)
    spent: dict[str, float] = defaultdict(float)

    def timed(name, fn, *a):
        start = time.perf_counter()
        out = fn(*a)
        spent[name] += time.perf_counter() - start
        return out

    timed("start (generation 0)", run.start)
    frames_start, wall_start = run.frames, time.perf_counter()
    for _ in range(args.generations):
        generation = timed("mainland", run.mainland_generation)
        for island in run.islands:
            for _ in range(config.es_steps_per_generation):
                run.frames += timed("islands: NS-ES", island.es_step, run.evaluator, run.generator)
            timed("islands: DDPG", island.ddpg_steps, run.generator)
        if run.generation % config.migration_period == 0:
            timed("period ends", run.end_period, generation)
    wall = time.perf_counter() - wall_start
    frames = run.frames - frames_start

    print(f"MOI-IM {args.preset}, {args.generations} generations, 1 torch thread, "
          f"M = {config.population_size} teams, Z = {config.es.population}")
    print(f"frames {frames:,}  wall {wall:.1f} s  ->  {frames / wall:,.0f} frames/s with learning "
          f"({wall / args.generations * 1e3:.0f} ms per generation)")
    print(f"{'phase':<22}{'seconds':>9}{'share':>8}")
    for name, seconds in spent.items():
        if name.startswith("start"):
            continue
        print(f"{name:<22}{seconds:>9.2f}{seconds / wall:>8.1%}")


if __name__ == "__main__":
    main()
