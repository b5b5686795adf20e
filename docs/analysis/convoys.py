"""Does a run's best team travel as convoys, and how many of them can finish an ore?

Replays the best team (most ores refined) of a run's final Pareto front (``pareto_teams.pt``) on its layout,
and groups its agents into convoys: two agents belong to one convoy when one follows the other's path, their mean
distance at the best lag of up to ``--lag`` steps (one ahead of the other, as the classes of a pipelined convoy
are) at most ``--link`` units (single linkage; 10 is the smallest observation radius). A convoy is *full* when it
holds at least ``coupling`` agents of every class, the team an ore's three stages need; only a full convoy can
refine an ore on its own. Prints, per run, the team's composition, the ores it refines, its convoys (agents by
class initial, ``R``, ``E``, ``F`` for rover, excavator, refiner) and how many are full.

    python docs/analysis/convoys.py runs/ablation/paper-c1+immigrants=5+progress_bonus=0.01+ddpg.action_l2=1.0/seed*
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np
import torch
from scipy.sparse.csgraph import connected_components

from mining_env.config import N_CLASSES, REFINED, layout_for_seed
from mining_env.engine import BatchedMiningEngine
from moiim.policy import PolicyStack
from moiim.run.storage import load_checkpoint
from moiim.train import load_config

INITIALS = "REF"


def best_team_paths(run: Path) -> tuple[np.ndarray, np.ndarray, int, int]:
    """The best front team's slot classes ``(S,)``, agent positions ``(T + 1, S, 2)``, ores refined and ores."""
    env = load_config(run).env_config().replace(allow_unreachable=True)
    layout = layout_for_seed(env)
    teams = load_checkpoint(run / "pareto_teams.pt")
    classes, vectors = teams["classes"].numpy(), teams["vectors"]
    engine = BatchedMiningEngine(env, [dataclasses.replace(layout, agent_classes=row) for row in classes])
    policy = PolicyStack.from_vectors(vectors.reshape(-1, vectors.shape[-1]).float()).act_teams
    obs, positions = engine.reset(), [engine.positions.clone()]
    for _ in range(env.max_steps):
        obs, *_ = engine.step(policy(obs))
        positions.append(engine.positions.clone())
    refined = (engine.stages == REFINED).sum(dim=1)
    best = int(refined.argmax())
    return classes[best], torch.stack(positions, 1)[best].numpy(), int(refined[best]), layout.n_ores


def convoys(paths: np.ndarray, link: float, lag: int) -> list[np.ndarray]:
    """Agent indices of each convoy: connected components of 'the mean distance between one agent's path and
    the other's, shifted by the best lag of at most ``lag`` steps, is at most ``link``'."""
    steps = len(paths)
    distance = np.full((paths.shape[1],) * 2, np.inf)
    for shift in range(lag + 1):  # agent i at step t + shift against agent j at step t, and the reverse
        gap = np.linalg.norm(paths[shift:, :, None] - paths[:steps - shift, None], axis=-1).mean(axis=0)
        distance = np.minimum(distance, np.minimum(gap, gap.T))
    _, label = connected_components(distance <= link, directed=False)
    return [np.flatnonzero(label == g) for g in range(label.max() + 1)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", type=Path, nargs="+")
    parser.add_argument("--link", type=float, default=10.0)
    parser.add_argument("--lag", type=int, default=10)
    args = parser.parse_args()
    for run in args.runs:
        coupling = load_config(run).env_config().coupling
        classes, paths, refined, n_ores = best_team_paths(run)
        groups = convoys(paths, args.link, args.lag)
        full = sum(all((classes[g] == c).sum() >= coupling for c in range(N_CLASSES)) for g in groups)
        shown = " ".join("".join(sorted(INITIALS[c] for c in classes[g])) for g in groups)
        counts = "/".join(str(int((classes == c).sum())) for c in range(N_CLASSES))
        print(f"{run}: composition {counts}, refines {refined} of {n_ores}; convoys {shown}; {full} full")


if __name__ == "__main__":
    main()
