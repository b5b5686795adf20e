"""How many ores does a team refine that knows the map and tours it as one convoy?

A reference for the learners' refined fractions: every agent heads at full speed for the centre of the tour's
current ore and works; the tour moves on once that ore is refined. Tours are nearest-neighbour orders, one from
every first ore, and the best one is kept per layout. Each agent's actions depend on time only (the layout is
the same in every episode), so an actor that sees the step count could play them.

    python docs/analysis/convoy_tour.py --preset c3 --seeds 0 1 2 3 4
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from mining_env.config import ACT_DIM, REFINED, Layout, MiningConfig, layout_for_seed, make_config
from mining_env.engine import BatchedMiningEngine


def nearest_neighbour_tours(ore_positions: np.ndarray) -> np.ndarray:
    """``(K, K)``: row ``f`` visits ore ``f`` first, then always the nearest ore not yet visited."""
    k = len(ore_positions)
    distance = np.linalg.norm(ore_positions[:, None] - ore_positions[None], axis=-1)
    tours = np.empty((k, k), dtype=np.int64)
    for first in range(k):
        tour, left = [first], set(range(k)) - {first}
        while left:
            nearest = min(left, key=lambda j: distance[tour[-1], j])
            tour.append(nearest)
            left.remove(nearest)
        tours[first] = tour
    return tours


def play_tours(config: MiningConfig, layout: Layout, tours: np.ndarray) -> tuple[np.ndarray, torch.Tensor]:
    """Play every tour as one episode; return the ores each refines ``(B,)`` and every agent's actions
    ``(T, B, S, 3)`` (``docs/analysis/clock_actors.py`` plays them back)."""
    batch = len(tours)
    engine = BatchedMiningEngine(config, [layout] * batch, dtype=torch.float64)
    engine.reset()
    tours_t, rows = torch.as_tensor(tours), torch.arange(batch)
    actions = torch.empty(config.max_steps, batch, layout.n_agents, ACT_DIM, dtype=torch.float64)
    for t in range(config.max_steps):
        refined_in_order = torch.gather(engine.stages == REFINED, 1, tours_t)
        current = (~refined_in_order).to(torch.int64).argmax(dim=1)  # the tour's first ore not refined
        target = engine.ore_positions[rows, tours_t[rows, current]]  # (B, 2)
        move = ((target[:, None, :] - engine.positions) / config.max_speed).clamp(-1.0, 1.0)
        actions[t] = torch.cat([move, torch.ones_like(move[..., :1])], dim=2)  # and work every step
        engine.step(actions[t])
    return (engine.stages == REFINED).sum(dim=1).numpy(), actions


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="c3")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--presence-only", action="store_true", help="the env's presence_only=True")
    args = parser.parse_args()
    counts = []
    for seed in args.seeds:
        config = make_config(args.preset, layout_seed=seed, presence_only=args.presence_only)
        layout = layout_for_seed(config)
        refined, _ = play_tours(config, layout, nearest_neighbour_tours(np.asarray(layout.ore_positions)))
        counts.append(int(refined.max()))
    n_ores = make_config(args.preset).n_ores
    print(f"best nearest-neighbour convoy tour, layouts {args.seeds}: {counts} of {n_ores} ores refined "
          f"(mean {100 * np.mean(counts) / n_ores:.0f} %)")


if __name__ == "__main__":
    main()
