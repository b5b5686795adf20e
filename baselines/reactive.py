"""What local sensing gives without learning: a scripted greedy-reactive policy on the 20 sensors (SPEC 4.4).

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
actor: ``rollout(engine, GreedyReactivePolicy(engine.agent_classes))``.
"""

from __future__ import annotations

import math
from typing import Sequence

import torch

from mining_env.config import N_CLASSES, QUADRANT_HEADINGS, Layout, MiningConfig, ore_density
from mining_env.engine import BatchedMiningEngine, Rollout, rollout

QUADRANT_DIRECTIONS = torch.tensor(QUADRANT_HEADINGS)


class GreedyReactivePolicy:
    """``obs (B, S, 20) -> actions (B, S, 3)`` for agents of the given classes ``(B, S)`` (or ``(S,)``)."""

    def __init__(self, agent_classes: torch.Tensor, explore_heading: Sequence[float] = (1.0, 0.0),
                 settle_density: float = 1.0, follow_density: float = 0.5):
        classes = torch.as_tensor(agent_classes, dtype=torch.int64)
        if ((classes < 0) | (classes >= N_CLASSES)).any():
            raise ValueError(f"agent_classes holds {classes.unique().tolist()}; allowed: 0..{N_CLASSES - 1}")
        heading = torch.as_tensor(explore_heading, dtype=torch.float64)
        if heading.shape != (2,) or not torch.isfinite(heading).all() or heading.abs().max() == 0:
            raise ValueError(f"explore_heading={explore_heading!r} is invalid: expected a non-zero (dx, dy)")
        for name, value in (("settle_density", settle_density), ("follow_density", follow_density)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value < math.inf:
                raise ValueError(f"{name}={value!r} is invalid: expected a finite number > 0")
        self.leader = classes - 1
        """The class each agent follows (rovers: -1, none)."""
        self.explore_heading = heading / heading.abs().max()
        self.settle_density, self.follow_density = float(settle_density), float(follow_density)

    def __call__(self, obs: torch.Tensor) -> torch.Tensor:
        batch, n_agents = obs.shape[:2]
        ore_seen, to_ore = _densest(ore_density(obs), self.settle_density)
        agents = obs[..., :12].reshape(batch, n_agents, N_CLASSES, 4)
        leader = self.leader.to(obs.device).expand(batch, n_agents)
        leader_density = torch.gather(agents, 2, leader.clamp(min=0)[..., None, None].expand(-1, -1, 1, 4))[:, :, 0]
        leader_seen, to_leader = _densest(leader_density * (leader >= 0)[..., None], self.follow_density)
        explore = self.explore_heading.to(obs.device, obs.dtype).expand(batch, n_agents, 2)
        move = torch.where(leader_seen[..., None], to_leader, torch.where(ore_seen[..., None], to_ore, explore))
        work = torch.ones(batch, n_agents, 1, device=obs.device, dtype=obs.dtype)
        return torch.cat([move, work], dim=-1)


def _densest(density: torch.Tensor, settle: float) -> tuple[torch.Tensor, torch.Tensor]:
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

