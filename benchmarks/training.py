"""MOI-IM training throughput: frames per second with learning included, on one core, and where the time goes.

    python benchmarks/training.py [--preset paper-c3] [--generations 60]

First ``moiim.train.train`` end to end (files and checkpoints included) for that many generations' frames, then
the same steps of ``MOIIM`` timed one by one: the mainland (evaluation, buffers, NSGA-II), the islands' NS-ES
and DDPG steps, and the period ends (autoencoder retrains, archives, migration).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections import defaultdict

import torch

from moiim.config import PRESETS, make_train_config
from moiim.train import MOIIM, train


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
        timed("islands (NS-ES, DDPG)", run.island_steps)
        if (run.generation - 1) % config.migration_period == 0:
            timed("period ends", run.end_period, generation)
    wall = time.perf_counter() - wall_start
    frames = run.frames - frames_start

    with tempfile.TemporaryDirectory() as out:
        started = time.perf_counter()
        metrics = train(config.replace(total_frames=run.frames), out, progress=False)
        end_to_end = time.perf_counter() - started

    print(f"MOI-IM {args.preset}, {args.generations} generations, 1 torch thread, "
          f"M = {config.population_size} teams, Z = {config.es.population}")
    print(f"train() end to end: {metrics['frames'].iloc[-1]:,} frames in {end_to_end:.1f} s -> "
          f"{metrics['frames'].iloc[-1] / end_to_end:,.0f} frames/s with learning, files and checkpoints")
    print(f"steps alone: {frames:,} frames in {wall:.1f} s -> {frames / wall:,.0f} frames/s "
          f"({wall / args.generations * 1e3:.0f} ms per generation)")
    print(f"{'phase':<22}{'seconds':>9}{'share':>8}")
    for name, seconds in spent.items():
        if name.startswith("start"):
            continue
        print(f"{name:<22}{seconds:>9.2f}{seconds / wall:>8.1%}")


if __name__ == "__main__":
    main()
