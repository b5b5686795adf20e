"""Can the actor MLP play a touring team, if it also sees the step ``t / T``?

The layout is fixed, so every agent's actions in the convoy tour of ``convoy_tour.py`` are a function of the
step alone. This script builds, for every slot, an actor of the usual shape (``21 -> 64 -> 64 -> 64 -> 3``, the
21st input being ``t / T``) whose weights are set, not learnt:

* the first layer's units are the hinges ``ReLU(t/T - j/T)``, ``j = 0 .. T-2``; the sensors get weight 0;
* the next two layers pass them through (they are non-negative, so ReLU keeps them);
* the output layer sums them into the piecewise-linear interpolant of ``atanh(action)`` over the ``T`` steps.

So the actor plays its slot's tour action at every step, whatever it senses. The package's observation has no
``t / T``; ``clock.patch`` adds it to the batched engine only (the reference env and the tests are left as they
are, so it is an experiment, not an option). In a checkout:

    git apply docs/analysis/clock.patch
    PYTHONPATH=. python docs/analysis/clock_actors.py --preset c3 --seeds 0 1 2 3 4
    PYTHONPATH=. python -m moiim train --preset shared-c3 --env presence_only=true --seed 0 --out runs/clock-0
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from convoy_tour import nearest_neighbour_tours, play_tours
from mining_env.config import OBS_DIM, layout_for_seed, make_config
from mining_env.engine import BatchedMiningEngine, rollout
from moiim.policy import Actor, PolicyStack, actor_to_vector

CLOCK = 20  # the index of t / T in the patched observation


def clock_actor(actions: torch.Tensor) -> torch.Tensor:
    """The flat vector of an actor that plays ``actions (T, 3)`` at steps ``0 .. T-1`` from ``t / T`` alone."""
    steps = actions.shape[0]
    pre_tanh = torch.atanh(actions.double().clamp(-1 + 1e-9, 1 - 1e-9))  # (T, ACT_DIM)
    slopes = torch.diff(pre_tanh, dim=0) * steps  # slope on [j/T, (j+1)/T]
    kinks = torch.diff(slopes, dim=0, prepend=torch.zeros_like(slopes[:1]))  # slope change at hinge j
    actor = Actor().double()
    first, second, third, out = [m for m in actor.net if isinstance(m, torch.nn.Linear)]
    hinges = steps - 1
    with torch.no_grad():
        for layer in (first, second, third, out):
            layer.weight.zero_()
            layer.bias.zero_()
        first.weight[:hinges, CLOCK] = 1.0
        first.bias[:hinges] = -torch.arange(hinges, dtype=torch.float64) / steps
        for layer in (second, third):
            layer.weight[:hinges, :hinges] = torch.eye(hinges, dtype=torch.float64)
        out.weight[:, :hinges] = kinks.T
        out.bias[:] = pre_tanh[0]
    return actor_to_vector(actor)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="c3")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    args = parser.parse_args()
    if OBS_DIM != CLOCK + 1:
        raise SystemExit(f"the observation has {OBS_DIM} values and no t / T: `git apply docs/analysis/clock.patch`, "
                         "then run with that checkout first on the path (PYTHONPATH=.)")
    for seed in args.seeds:
        config = make_config(args.preset, layout_seed=seed)
        layout = layout_for_seed(config)
        refined, actions = play_tours(config, layout, nearest_neighbour_tours(np.asarray(layout.ore_positions)))
        tour = int(refined.argmax())
        vectors = torch.stack([clock_actor(actions[:, tour, slot]) for slot in range(layout.n_agents)])
        played = {}
        for dtype in (torch.float64, torch.float32):
            stack = PolicyStack.from_vectors(vectors.to(dtype))
            played[str(dtype)] = int(rollout(BatchedMiningEngine(config, [layout], dtype=dtype),
                                             stack.act_teams).ores_refined[0])
        print(f"layout {seed}: the tour refines {refined[tour]} of {layout.n_ores}; its clock actors refine "
              + ", ".join(f"{n} ({dtype})" for dtype, n in played.items()))


if __name__ == "__main__":
    main()
