"""Roll out a random team on a preset and save the episode: ``python -m mining_env.demo --out runs/demo``.

Prints the team fitness and the ores refined, and writes ``last_frame.png`` and ``episode.gif`` into ``--out``
(each written to a temporary file first, then moved into place).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import imageio.v3 as iio
import numpy as np

from mining_env import PRESETS, parallel_env


def run_demo(out: Path, preset: str = "c3", seed: int = 0, fps: int = 10, **config_overrides) -> dict:
    """Roll out one random episode, write its last frame and its GIF into ``out``; returns the last info."""
    env = parallel_env(preset, render_mode="rgb_array", **config_overrides)
    env.reset(seed=seed)
    for space in env.action_spaces.values():
        space.seed(seed)  # one shared space: seeding it once fixes every agent's random actions
    frames = [env.render()]
    while env.agents:
        _, _, _, _, infos = env.step({a: env.action_space(a).sample() for a in env.agents})
        frames.append(env.render())
    env.close()
    info = infos[env.possible_agents[0]]

    out.mkdir(parents=True, exist_ok=True)
    _write_atomic(out / "last_frame.png", lambda path: iio.imwrite(path, frames[-1], extension=".png"))
    _write_atomic(out / "episode.gif", lambda path: iio.imwrite(path, np.stack(frames), extension=".gif",
                                                                duration=1000 // fps, loop=0))
    return info


def _write_atomic(path: Path, write) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    write(tmp)
    os.replace(tmp, path)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/demo"), help="folder for the PNG and the GIF")
    parser.add_argument("--preset", choices=sorted(PRESETS), default="c3")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random actions")
    parser.add_argument("--max-steps", type=int, default=PRESETS["c3"].max_steps, help="episode length")
    args = parser.parse_args(argv)
    info = run_demo(args.out, args.preset, args.seed, max_steps=args.max_steps)
    phi = info["team_fitness"]
    print(f"random team on {args.preset}: team fitness (phi_0, phi_1) = ({phi[0]:.3f}, {phi[1]:.3f}); "
          f"ores refined {info['ores_refined']} ({100 * info['ores_refined_fraction']:.0f} %)")
    print(f"wrote {args.out / 'last_frame.png'} and {args.out / 'episode.gif'}")


if __name__ == "__main__":
    main()
