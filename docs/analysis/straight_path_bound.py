"""How many ores can a team of memoryless policies pass, if it travels as one convoy?

Where an agent senses nothing but its convoy (no ore within its observation radius), its observation is the
same from step to step, so a memoryless policy repeats the same action: the convoy goes in a straight line,
and once it reaches the wall, slides along it to a corner. This script follows that path at full speed from
the centroid of the layout's start positions, for every heading (0.5 degree apart), and counts the ores whose
radius the path enters (``reach = 0``) or passes within ``reach`` units of. The best heading per layout is an
estimate of what such a team can refine: it ignores detours toward ores (which cost steps) and teams that do
not stay together. With ``--convoys 2`` the team splits into two convoys of its own choice of headings (at coupling
1 every class has an agent for each), and an ore counts when either path passes it.

    python docs/analysis/straight_path_bound.py --preset c3 --seeds 0 1 2 3 4
    python docs/analysis/straight_path_bound.py --preset c1 --convoys 2
"""

from __future__ import annotations

import argparse

import numpy as np

from mining_env.config import layout_for_seed, make_config


def convoy_path(start: np.ndarray, heading: float, speed: float, steps: int, size: float) -> np.ndarray:
    """``(steps, 2)`` positions of a point repeating the saturated action of ``heading``, clamped to the map."""
    direction = np.array([np.cos(heading), np.sin(heading)])
    action = direction / np.abs(direction).max()  # the action in [-1, 1]^2 that moves fastest that way
    points, p = np.empty((steps, 2)), start.astype(float)
    for t in range(steps):
        p = np.clip(p + speed * action, 0.0, size)
        points[t] = p
    return points


def ores_passed(preset: str, seed: int, reach: float, convoys: int = 1, n_headings: int = 720) -> int:
    """The most ores whose radius (plus ``reach``) the paths of ``convoys`` straight convoys enter, over headings."""
    config = make_config(preset, layout_seed=seed)
    layout = layout_for_seed(config)
    start = np.asarray(layout.agent_starts).mean(axis=0)
    ores, radii = np.asarray(layout.ore_positions), np.asarray(layout.ore_radii)
    passed = np.empty((n_headings, len(ores)), dtype=bool)  # heading x ore
    for i, heading in enumerate(np.linspace(0.0, 2 * np.pi, n_headings, endpoint=False)):
        path = convoy_path(start, heading, config.max_speed, config.max_steps, config.map_size)
        passed[i] = np.linalg.norm(path[:, None] - ores[None], axis=-1).min(axis=0) <= radii + reach
    if convoys == 1:
        return int(passed.sum(axis=1).max())
    return int((passed[:, None] | passed[None]).sum(axis=-1).max())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="c3")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--reach", type=float, nargs="+", default=[0.0, 6.0, 12.0])
    parser.add_argument("--convoys", type=int, choices=(1, 2), default=1, help="straight convoys the team splits into")
    args = parser.parse_args()
    n_ores = make_config(args.preset).n_ores
    for reach in args.reach:
        counts = [ores_passed(args.preset, seed, reach, args.convoys) for seed in args.seeds]
        headings = "heading" if args.convoys == 1 else f"{args.convoys} headings"
        print(f"reach {reach:4.1f}: ores passed by the best {headings}, layouts {args.seeds}: {counts} of {n_ores} "
              f"(mean {100 * np.mean(counts) / n_ores:.0f} %)")


if __name__ == "__main__":
    main()
