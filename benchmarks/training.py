"""MOI-IM training throughput: frames per second with learning included, on one core, and where the time goes.

    python benchmarks/training.py [--preset paper-c3] [--generations 60]

The steps of ``MOIIM`` timed one by one for that many generations: the mainland (evaluation, buffers, NSGA-II; its
engine call also plays the islands' first ES step), the islands' NS-ES and DDPG steps, and the period ends
(autoencoder retrains, archives, migration). After each generation, one rollout of the engine with per-agent
policies alone (``mining_env.engine.rollout`` with a ``moiim.policy.PolicyStack`` of random actors, one per agent,
on the run's layout, ``B`` = the mainland's population, as ``benchmarks/engine.py`` (c)), so that both rates are
measured under the same load; their ratio says how much of the engine's speed training keeps. Then
``moiim.run.loop.train(MOIIM, ...)`` end to end (files and checkpoints included) for as many frames.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections import defaultdict

import torch

from mining_env.engine import BatchedMiningEngine, rollout
from moiim.config import PRESETS, preset_config
from moiim.policy import PolicyStack, random_vectors
from moiim.run.loop import train
from moiim.train import MOIIM


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", choices=sorted(PRESETS), default="paper-c3")
    parser.add_argument("--generations", type=int, default=60)
    args = parser.parse_args()
    torch.set_num_threads(1)

    config = preset_config(args.preset)
    run = MOIIM(config)
    spent: dict[str, float] = defaultdict(float)

    def timed(name, fn, *a):
        start = time.perf_counter()
        out = fn(*a)
        spent[name] += time.perf_counter() - start
        return out

    # The engine with policies at the mainland's batch size: random per-agent actors on the run's layout.
    batch = config.population_size
    engine = BatchedMiningEngine(run.env_config.replace(allow_unreachable=True), run.layout, batch_size=batch)
    vectors = random_vectors(batch * run.layout.n_agents, torch.Generator().manual_seed(0), scale=config.init_scale)
    stack = PolicyStack.from_vectors(vectors)
    rollout(engine, stack.act_teams)  # warm up
    engine_seconds = 0.0

    timed("start (generation 0)", run.start)
    wall = 0.0
    frames_start = run.frames
    for _ in range(args.generations):
        started = time.perf_counter()
        plans = timed("islands (NS-ES, DDPG)", run.plan_island_steps)
        generation = timed("mainland", run.mainland_generation, plans)
        timed("islands (NS-ES, DDPG)", run.island_steps, plans)
        if (run.generation - 1) % config.migration_period == 0:
            timed("period ends", run.end_period, generation)
        wall += time.perf_counter() - started
        started = time.perf_counter()
        rollout(engine, stack.act_teams)
        engine_seconds += time.perf_counter() - started
    frames = run.frames - frames_start
    training_rate = frames / wall
    engine_rate = args.generations * batch * engine.config.max_steps / engine_seconds

    with tempfile.TemporaryDirectory() as out:
        started = time.perf_counter()
        metrics = train(MOIIM, config.replace(total_frames=run.frames), out, progress=False)
        end_to_end = time.perf_counter() - started

    print(f"MOI-IM {args.preset}, {args.generations} generations, 1 torch thread, "
          f"M = {config.population_size} teams, Z = {config.es.population}")
    print(f"train() end to end: {metrics['frames'].iloc[-1]:,} frames in {end_to_end:.1f} s -> "
          f"{metrics['frames'].iloc[-1] / end_to_end:,.0f} frames/s with learning, files and checkpoints")
    print(f"steps alone: {frames:,} frames in {wall:.1f} s -> {training_rate:,.0f} frames/s "
          f"({wall / args.generations * 1e3:.0f} ms per generation)")
    print(f"engine with per-agent policies, B = {batch}: {engine_rate:,.0f} env steps/s, one rollout after each "
          f"generation; training / engine = {training_rate / engine_rate:.2f}")
    print(f"{'phase':<22}{'seconds':>9}{'share':>8}")
    for name, seconds in spent.items():
        if name.startswith("start"):
            continue
        print(f"{name:<22}{seconds:>9.2f}{seconds / wall:>8.1%}")


if __name__ == "__main__":
    main()
