"""What local sensing gives without learning: a scripted greedy-reactive policy on the 20 sensors (spec 4.4).

Every agent reads only its own observation (and knows its class, which is fixed per slot). In order of priority:

* **follow the class that precedes yours** when it is in sight (excavators the rovers, refiners the excavators),
  heading for the quadrant where it is densest and slowing once its density passes ``follow_density``, so that
  the convoy stays together behind the rovers;
* **head for the nearest ore in sight** otherwise (rovers always, when they see one): the quadrant of densest
  unrefined ore, iron and calcite together, slowing once the density passes ``settle_density`` so that the agent
  settles on the ore instead of overshooting it. The sensors do not tell an ore's stage, so agents wait on an ore
  until it is refined, when it stops pulling;
* **explore** along ``explore_heading`` when neither is in sight. A memoryless agent that senses nothing repeats
  itself, so this is a straight line to a wall;
* **always work.**

The policy is a function of the observation batch, vectorised in torch, so it runs through the engine like an
actor: ``rollout(engine, GreedyReactivePolicy(engine.agent_classes))``. Its two free parameters may differ per
episode and agent, so that one engine call plays many settings of them: :func:`best_heading_search` plays every
combination of explore headings (one per convoy) and settle densities on one layout and keeps the best, what a
team of this policy refines there when its headings are chosen for the layout (a reference between the sensors
without learning and the planner: what a memoryless policy of the 20 sensors can reach).
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import torch

from mining_env.config import N_CLASSES, QUADRANT_HEADINGS, Layout, MiningConfig, ore_density
from mining_env.engine import BatchedMiningEngine, Rollout, rollout
from moiim.validation import is_int

QUADRANT_DIRECTIONS = torch.tensor(QUADRANT_HEADINGS)


class GreedyReactivePolicy:
    """``obs (B, S, 20) -> actions (B, S, 3)`` for agents of the given classes ``(B, S)`` (or ``(S,)``).

    ``explore_heading``: a non-zero ``(dx, dy)``, or a tensor of them broadcastable to ``(B, S, 2)`` (one per
    episode and agent); ``settle_density``: a number, or a tensor broadcastable to ``(B, S)``.
    """

    def __init__(self, agent_classes: torch.Tensor, explore_heading: Sequence[float] | torch.Tensor = (1.0, 0.0),
                 settle_density: float | torch.Tensor = 1.0, follow_density: float = 0.5):
        classes = torch.as_tensor(agent_classes, dtype=torch.int64)
        if ((classes < 0) | (classes >= N_CLASSES)).any():
            raise ValueError(f"agent_classes holds {classes.unique().tolist()}; allowed: 0..{N_CLASSES - 1}")
        heading = _numbers("explore_heading", explore_heading)
        if heading.ndim == 0 or heading.shape[-1] != 2 or not torch.isfinite(heading).all() \
                or (heading.abs().amax(-1) == 0).any():
            raise ValueError(f"explore_heading={explore_heading!r} is invalid: expected a non-zero (dx, dy), or a "
                             "tensor of them of shape (..., 2)")
        self.leader = classes - 1
        """The class each agent follows (rovers: -1, none)."""
        self.explore_heading = heading / heading.abs().amax(-1, keepdim=True)
        self.settle_density = _positive("settle_density", settle_density)
        self.follow_density = float(_positive("follow_density", follow_density))

    def __call__(self, obs: torch.Tensor) -> torch.Tensor:
        batch, n_agents = obs.shape[:2]
        ore_seen, to_ore = _densest(ore_density(obs), self.settle_density.to(obs.device, obs.dtype))
        agents = obs[..., :12].reshape(batch, n_agents, N_CLASSES, 4)
        leader = self.leader.to(obs.device).expand(batch, n_agents)
        leader_density = torch.gather(agents, 2, leader.clamp(min=0)[..., None, None].expand(-1, -1, 1, 4))[:, :, 0]
        leader_seen, to_leader = _densest(leader_density * (leader >= 0)[..., None], self.follow_density)
        explore = self.explore_heading.to(obs.device, obs.dtype).expand(batch, n_agents, 2)
        move = torch.where(leader_seen[..., None], to_leader, torch.where(ore_seen[..., None], to_ore, explore))
        work = torch.ones(batch, n_agents, 1, device=obs.device, dtype=obs.dtype)
        return torch.cat([move, work], dim=-1)


def _numbers(name: str, value) -> torch.Tensor:
    """``value`` as a float64 tensor, or a ``ValueError`` that names the option."""
    if isinstance(value, bool) or (isinstance(value, torch.Tensor) and value.dtype == torch.bool):
        raise ValueError(f"{name}={value!r} is invalid: expected numbers, not booleans")
    try:
        return torch.as_tensor(value, dtype=torch.float64)
    except (TypeError, ValueError, RuntimeError):
        raise ValueError(f"{name}={value!r} is invalid: expected a number or a tensor of numbers") from None


def _positive(name: str, value) -> torch.Tensor:
    numbers = _numbers(name, value)
    if numbers.numel() == 0 or not (torch.isfinite(numbers) & (numbers > 0)).all():
        raise ValueError(f"{name}={value!r} is invalid: expected finite numbers > 0")
    return numbers


def _densest(density: torch.Tensor, settle: float | torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """From ``(B, S, 4)`` quadrant densities: whether anything is sensed, and the move toward the densest
    quadrant, at full speed until the density passes ``settle`` and at ``settle / density`` of it beyond."""
    peak, quadrant = density.max(dim=-1)
    speed = (settle / peak.clamp(min=1e-12)).clamp(max=1.0)
    return peak > 0, QUADRANT_DIRECTIONS.to(density.device, density.dtype)[quadrant] * speed[..., None]


def reactive_rollout(config: MiningConfig, layout: Layout, **policy_options) -> Rollout:
    """One episode of the policy on ``layout`` (deterministic; float64 engine)."""
    engine = BatchedMiningEngine(layout.config_for(config), layout, dtype=torch.float64)
    return rollout(engine, GreedyReactivePolicy(engine.agent_classes, **policy_options))


def reactive_score(config: MiningConfig, layout: Layout, **policy_options) -> float:
    """The refined fraction of one episode of the policy on ``layout``."""
    return float(reactive_rollout(config, layout, **policy_options).refined_fraction[0])


class HeadingSearch(NamedTuple):
    """The best of :func:`best_heading_search`'s settings, and what it refines."""

    refined_fraction: float
    headings: tuple[float, ...]
    """Each convoy's explore heading, radians from the x axis."""
    settle_density: float


def convoy_of_agents(agent_classes: torch.Tensor, convoys: int) -> torch.Tensor:
    """``(S,)``, each agent's convoy: the ``j``-th agent of each class (in slot order) is in convoy ``j mod
    convoys``."""
    rank = torch.stack([(agent_classes[:j] == agent_classes[j]).sum() for j in range(len(agent_classes))])
    return rank % convoys


def convoy_policy(agent_classes: torch.Tensor, headings, settle_density: float | torch.Tensor = 1.0
                  ) -> GreedyReactivePolicy:
    """The reactive team whose convoys (:func:`convoy_of_agents`, by the slots' classes ``(S,)``, or those of the
    first episode of ``(B, S)``: one layout's team) explore along ``headings``, radians from the x axis:
    ``(convoys,)``, or ``(B, convoys)`` for one setting per episode (``settle_density`` then ``(B, 1)``)."""
    headings, classes = torch.as_tensor(headings, dtype=torch.float64), torch.as_tensor(agent_classes)
    slots = classes if classes.ndim == 1 else classes[0]
    angle = headings[..., convoy_of_agents(slots, headings.shape[-1])]  # each agent's convoy's heading
    return GreedyReactivePolicy(agent_classes, torch.stack([angle.cos(), angle.sin()], -1), settle_density)


def convoys_affordable(config: MiningConfig) -> int:
    """How many convoys of ``coupling`` agents of every class the preset's team makes (c1: 2, the others: 1)."""
    return min(config.composition) // config.coupling


def best_heading_search(config: MiningConfig, layout: Layout, convoys: int = 1, n_headings: int = 48,
                        settle_densities: Sequence[float] = (0.5, 1.0, 2.0)) -> HeadingSearch:
    """The reactive team with its explore headings chosen for the layout: every combination of ``n_headings``
    equally spaced headings per convoy and of ``settle_densities``, one episode each on the float64 engine, and
    the best (the first in the order of the grid on a tie). The ``j``-th agent of each class (in slot order) is
    in convoy ``j mod convoys`` and explores along its convoy's heading; an agent that sees its leader's class
    follows it, whichever convoy it is in (:func:`convoy_of_agents`). ``n_headings ** convoys *
    len(settle_densities)`` episodes."""
    for name, value in (("convoys", convoys), ("n_headings", n_headings)):
        if not is_int(value) or value < 1:
            raise ValueError(f"{name}={value!r} is invalid: expected an integer >= 1")
    settles = _positive("settle_densities", settle_densities).reshape(-1)
    angles = torch.arange(n_headings, dtype=torch.float64) * (2 * math.pi / n_headings)
    grid = torch.cartesian_prod(*[angles] * convoys, settles).reshape(-1, convoys + 1)  # (B, convoys + 1)
    engine = BatchedMiningEngine(layout.config_for(config), layout, batch_size=len(grid), dtype=torch.float64)
    refined = rollout(engine, convoy_policy(engine.agent_classes, grid[:, :-1], grid[:, -1:])).refined_fraction
    best = int(refined.argmax())  # the first maximum
    return HeadingSearch(float(refined[best]), tuple(grid[best, :-1].tolist()), float(grid[best, -1]))
