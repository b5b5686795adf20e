"""How do random actors move, for each initial weight scale (``TrainConfig.init_scale``)?

MOI-IM's mainland starts from random actors and changes them by small Gaussian perturbations, so what random
actors do is where its search starts. This script plays teams of random actors on a layout (one policy per
class per team, as ``shared_class_policy=True``) and reports how large and how saturated their moves are, how
much a move changes from one step to the next, and where the agents are at the end of the episode.

    python docs/analysis/random_actor_motion.py --preset c3 --scales 1 3 10
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from mining_env.config import N_CLASSES, layout_for_seed, make_config
from mining_env.engine import BatchedMiningEngine, rollout
from moiim.policy import PolicyStack, random_vectors


def motion(preset: str, seed: int, scale: float, n_teams: int) -> dict[str, float]:
    config = make_config(preset, layout_seed=seed)
    layout = layout_for_seed(config)
    classes = np.asarray(layout.agent_classes)
    generator = torch.Generator().manual_seed(seed)
    per_class = [random_vectors(n_teams, generator, scale=scale) for _ in range(N_CLASSES)]
    vectors = torch.stack([per_class[c] for c in classes], dim=1).flatten(0, 1)  # team-major (B * S, D)
    engine = BatchedMiningEngine(config, [layout] * n_teams)
    result = rollout(engine, PolicyStack.from_vectors(vectors).act_teams, record=True)
    moves = result.actions[..., :2].clamp(-1.0, 1.0).numpy()  # (B, T, S, 2), as the engine applies them
    on_wall = (engine.positions <= 0.5) | (engine.positions >= config.map_size - 0.5)  # (B, S, 2)
    return {"mean |move|": float(np.abs(moves).mean()),
            "saturated (|move| > 0.95)": float((np.abs(moves) > 0.95).mean()),
            "mean change per step": float(np.abs(np.diff(moves, axis=1)).mean()),
            "agents on a wall at the end": float(on_wall.any(dim=2).double().mean()),
            "agents in a corner at the end": float(on_wall.all(dim=2).double().mean()),
            "teams refining an ore": float((result.ores_refined > 0).double().mean())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="c3")
    parser.add_argument("--seed", type=int, default=0, help="layout seed")
    parser.add_argument("--scales", type=float, nargs="+", default=[1.0, 3.0, 10.0])
    parser.add_argument("--teams", type=int, default=300)
    args = parser.parse_args()
    torch.set_num_threads(1)
    for scale in args.scales:
        stats = motion(args.preset, args.seed, scale, args.teams)
        print(f"init_scale {scale:g}: " + ", ".join(f"{name} {value:.2f}" for name, value in stats.items()))


if __name__ == "__main__":
    main()
