"""How often do episodes of random actions get each stage of an ore done? The odds that a flat stochastic policy (a
policy-gradient learner's at its start, or after its entropy bonus has flattened it) samples.

    python docs/analysis/action_noise_odds.py [--preset c2-wholemap] [--seeds 0] [--episodes 4096]
                                              [--laws uniform tanh-normal:0.87 normal:1 normal:4 sign]

Every agent draws each step's ``(dx, dy, work)`` from one law (the engine clips to ``[-1, 1]``). Independent of what
the agent senses: ``uniform`` on ``[-1, 1]``; ``normal:s``, a Normal of mean 0 and spread ``s`` (a state-free
Gaussian policy's); ``tanh-normal:s``, its ``tanh`` (BenchMARL's ``TanhNormal`` at ``loc`` 0; at ``s`` = 0.87 the
widest it gets); ``sign``, ``+-1`` at random (the limit of a wide clipped Normal). From what it senses, a freshly
initialised network per class (PyTorch's default initialisation, a new team for every 512 episodes): ``actor:s``,
``tanh(loc + s * noise)`` with ``loc`` from IPPO's actor as BenchMARL builds it (64-64-64 ReLU, its first three
outputs); ``actor-he:s``, the same under He's normal initialisation with zero biases; ``tanh64:s``, ``loc + s *
noise`` from a 64-64 tanh network (a state-free Gaussian policy's mean); ``s`` = 0 is the fresh team's deterministic
action. For each layout seed and law, ``--episodes`` episodes of the preset's layout print the share in which some
ore got marked, extracted, refined, and in which an iron ore, a calcite ore got refined (the objectives pay one type
each), and in how many batches of 512 episodes (for a network law: of fresh teams) some episode refined an ore.
"""

from __future__ import annotations

import argparse

import torch
from torch import nn

from mining_env.config import ACT_DIM, OBS_DIM, ORE_TYPES, PRESETS, REFINED, layout_for_seed, make_config
from mining_env.engine import BatchedMiningEngine, rollout
from moiim.policy import HIDDEN_SIZES

BATCH = 512

NETWORKS = {"actor": (HIDDEN_SIZES, nn.ReLU, torch.tanh, False),
            "actor-he": (HIDDEN_SIZES, nn.ReLU, torch.tanh, True),
            "tanh64": ((64, 64), nn.Tanh, lambda x: x, False)}
"""Per network law: hidden widths, activation, the squash of ``loc + s * noise``, and whether He's initialisation
replaces PyTorch's default."""


def parse_law(name: str) -> tuple[str, float]:
    """``(kind, spread)`` of a law named as in the module docstring."""
    kind, _, spread = name.partition(":")
    try:
        s = float(spread) if spread else 1.0
    except ValueError:
        s = float("nan")
    known = kind in ("uniform", "normal", "tanh-normal", "sign") or kind in NETWORKS
    if not known or (spread and kind in ("uniform", "sign")) or not (s >= 0 if kind in NETWORKS else s > 0):
        raise SystemExit(f"--laws {name!r} is unknown; expected uniform, sign, normal:S or tanh-normal:S with S > 0, "
                         f"or actor:S, actor-he:S or tanh64:S with S >= 0")
    return kind, s


def make_draw(kind: str, s: float, classes: torch.Tensor, team_seed: int):
    """``draw(obs, generator) -> actions``; a network law's team is initialised from ``team_seed``."""
    independent = {
        "uniform": lambda shape, g: torch.rand(shape, generator=g) * 2 - 1,
        "normal": lambda shape, g: s * torch.randn(shape, generator=g),
        "tanh-normal": lambda shape, g: torch.tanh(s * torch.randn(shape, generator=g)),
        "sign": lambda shape, g: torch.randint(0, 2, shape, generator=g).to(torch.float32) * 2 - 1,
    }
    if kind in independent:
        return lambda obs, g: independent[kind]((*obs.shape[:2], ACT_DIM), g)
    hidden, activation, squash, he = NETWORKS[kind]
    sizes = (OBS_DIM, *hidden)
    torch.manual_seed(team_seed)
    nets = [nn.Sequential(*[m for i, o in zip(sizes, sizes[1:]) for m in (nn.Linear(i, o), activation())],
                          nn.Linear(sizes[-1], 2 * ACT_DIM))  # loc and scale, as BenchMARL's actor outputs
            for _ in range(int(classes.max()) + 1)]
    if he:  # He's normal initialisation (spread sqrt(2 / fan_in)), zero biases
        for layer in (m for net in nets for m in net if isinstance(m, nn.Linear)):
            nn.init.kaiming_normal_(layer.weight, nonlinearity="relu")
            nn.init.zeros_(layer.bias)

    def draw(obs: torch.Tensor, g: torch.Generator) -> torch.Tensor:
        loc = torch.empty(*obs.shape[:2], ACT_DIM)
        with torch.no_grad():
            for c, net in enumerate(nets):
                loc[:, classes == c] = net(obs[:, classes == c])[..., :ACT_DIM]
        return squash(loc + s * torch.randn(loc.shape, generator=g))

    return draw


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", choices=sorted(PRESETS), default="c2-wholemap")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--episodes", type=int, default=4096, help=f"a multiple of {BATCH}")
    parser.add_argument("--laws", nargs="+", default=["uniform", "tanh-normal:0.87", "normal:1", "normal:4", "sign"])
    args = parser.parse_args()
    laws = {name: parse_law(name) for name in args.laws}  # every name checked before the first episode
    if args.episodes < BATCH or args.episodes % BATCH:
        raise SystemExit(f"--episodes {args.episodes} is invalid; expected a positive multiple of {BATCH}")
    batches = args.episodes // BATCH
    torch.set_num_threads(1)
    print("seed  law               P(marked >= 1)  P(extracted >= 1)  P(refined >= 1)  P(iron refined)  "
          "P(calcite refined)  batches refining")
    for seed in args.seeds:
        config = make_config(args.preset, layout_seed=seed)
        layout = layout_for_seed(config)
        classes = torch.tensor(layout.agent_classes)
        engine = BatchedMiningEngine(config, layout, batch_size=BATCH)
        for name, (kind, s) in laws.items():
            generator = torch.Generator().manual_seed(seed)
            reached, batches_refining = torch.zeros(5), 0
            for batch in range(batches):
                draw = make_draw(kind, s, classes, team_seed=seed * batches + batch)
                rollout(engine, lambda obs: draw(obs, generator))
                refined = engine.stages == REFINED
                got = [engine.stages >= stage for stage in range(1, REFINED)] + [refined]
                got += [refined & (engine.ore_types == ore_type) for ore_type in range(len(ORE_TYPES))]  # iron, calcite
                reached += torch.stack([done.any(dim=1).float().sum() for done in got])
                batches_refining += bool(refined.any())
            odds = reached / args.episodes
            print(f"{seed:4d}  {name:16s}  {odds[0]:14.4f}  {odds[1]:17.4f}  {odds[2]:15.4f}  {odds[3]:15.4f}  "
                  f"{odds[4]:18.4f}  {batches_refining:9d} of {batches}")


if __name__ == "__main__":
    main()
