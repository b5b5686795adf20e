"""How often do episodes of independent random actions get each stage of an ore done? The odds that a flat stochastic
policy (a policy-gradient learner's at its start, or after its entropy bonus has flattened it) samples.

    python docs/analysis/action_noise_odds.py [--preset c2-wholemap] [--seeds 0] [--episodes 4096]
                                              [--laws uniform tanh-normal:0.87 normal:1 normal:4 sign]

Every agent draws each step's ``(dx, dy, work)`` independently from one law (the engine clips to ``[-1, 1]``):
``uniform`` on ``[-1, 1]``; ``normal:s``, a Normal of mean 0 and spread ``s`` (a state-free Gaussian policy's);
``tanh-normal:s``, its ``tanh`` (BenchMARL's ``TanhNormal`` at ``loc`` 0; at ``s`` = 0.87 the widest it gets);
``sign``, ``+-1`` at random (the limit of a wide clipped Normal). For each layout seed and law, ``--episodes``
episodes of the preset's layout print the share in which some ore got marked, extracted, refined, and in which
an iron ore, a calcite ore got refined (the objectives pay one type each).
"""

from __future__ import annotations

import argparse

import torch

from mining_env.config import ACT_DIM, ORE_TYPES, PRESETS, REFINED, layout_for_seed, make_config
from mining_env.engine import BatchedMiningEngine, rollout

BATCH = 512


def law(name: str):
    """``draw(shape, generator) -> actions`` of a law named as in the module docstring."""
    kind, _, spread = name.partition(":")
    try:
        s = float(spread) if spread else 1.0
    except ValueError:
        s = float("nan")
    draws = {
        "uniform": lambda shape, g: torch.rand(shape, generator=g) * 2 - 1,
        "normal": lambda shape, g: s * torch.randn(shape, generator=g),
        "tanh-normal": lambda shape, g: torch.tanh(s * torch.randn(shape, generator=g)),
        "sign": lambda shape, g: torch.randint(0, 2, shape, generator=g).to(torch.float32) * 2 - 1,
    }
    if kind not in draws or (spread and kind in ("uniform", "sign")) or not s > 0:
        raise SystemExit(f"--laws {name!r} is unknown; expected uniform, sign, normal:S or tanh-normal:S, "
                         f"S > 0")
    return draws[kind]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", choices=sorted(PRESETS), default="c2-wholemap")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--episodes", type=int, default=4096, help=f"a multiple of {BATCH}")
    parser.add_argument("--laws", nargs="+", default=["uniform", "tanh-normal:0.87", "normal:1", "normal:4", "sign"])
    args = parser.parse_args()
    laws = {name: law(name) for name in args.laws}  # every name checked before the first episode
    if args.episodes < BATCH or args.episodes % BATCH:
        raise SystemExit(f"--episodes {args.episodes} is invalid; expected a positive multiple of {BATCH}")
    batches = args.episodes // BATCH
    torch.set_num_threads(1)
    print("seed  law               P(marked >= 1)  P(extracted >= 1)  P(refined >= 1)  P(iron refined)  "
          "P(calcite refined)")
    for seed in args.seeds:
        config = make_config(args.preset, layout_seed=seed)
        engine = BatchedMiningEngine(config, layout_for_seed(config), batch_size=BATCH)
        for name, draw in laws.items():
            generator = torch.Generator().manual_seed(seed)
            reached = torch.zeros(5)
            for _ in range(batches):
                rollout(engine, lambda obs: draw((*obs.shape[:2], ACT_DIM), generator))
                refined = engine.stages == REFINED
                got = [engine.stages >= stage for stage in range(1, REFINED)] + [refined]
                got += [refined & (engine.ore_types == ore_type) for ore_type in range(len(ORE_TYPES))]  # iron, calcite
                reached += torch.stack([done.any(dim=1).float().sum() for done in got])
            odds = reached / args.episodes
            print(f"{seed:4d}  {name:16s}  {odds[0]:14.4f}  {odds[1]:17.4f}  {odds[2]:15.4f}  {odds[3]:15.4f}  "
                  f"{odds[4]:18.4f}")


if __name__ == "__main__":
    main()
