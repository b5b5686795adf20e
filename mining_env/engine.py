"""The batched engine: cooperative mining's rules (``docs/rules.md``, spec 1.8) over ``B`` episodes in torch.

The pymunk env in :mod:`mining_env.cooperative_mining` is the reference that users step one episode at a time;
this engine runs the same rules on ``B`` independent episodes at once, on any torch device and dtype, and is
the path every learner uses. From the same layout and actions both give the same observations, stages,
utilities, class credits and ``Phi`` (float64: to 1e-9; float32: see ``tests/mining_env/test_parity_*.py``).

    engine = BatchedMiningEngine(config, layouts, device="cpu", dtype=torch.float32)
    obs = engine.reset()                                    # (B, S, 20)
    obs, reward, utility, truncated = engine.step(actions)  # actions (B, S, 3) -> (B,S,20), (B,2), (B,S), (B,)
    result = rollout(engine, policy)                        # whole episodes with policy(obs) -> actions

* ``layouts``: one :class:`~mining_env.config.Layout` per episode (or one, broadcast to ``batch_size``). All share
  ``K`` ores and ``S`` agents; ore types, values, radii, agent classes per slot, starts and radii may differ.
  The layout is the truth for the team and the ores: ``config``'s ``composition``/``n_iron``/``n_calcite`` and
  ``randomize_layout`` are not read here (the engine plays the layouts it is given; whoever wants fresh
  layouts draws them with :func:`~mining_env.config.sample_layout` and calls :meth:`set_layouts`). A layout
  whose team has a class short of ``coupling`` (it can never refine an ore) raises ``ValueError`` unless
  ``config.allow_unreachable``: a learner that samples compositions, and so plays such teams on purpose, says so.
* State tensors: ``positions (B,S,2)``, ``stages (B,K)`` int64, ``t (B,)`` int64, ``class_credits (B,3)``,
  ``team_fitness (B,2)`` (``Phi`` of the current state). Read them freely; an in-place write (``copy_``) sets
  the state. The layouts are readable too: ``ore_positions``, ``ore_types``, ``ore_values``, ``ore_radii``,
  ``agent_classes``, ``agent_starts``, ``obs_radii``.
* ``step`` raises ``ValueError`` on a wrong shape and, with ``check_actions=True`` (default), on NaN actions
  and ``RuntimeError`` on a step of an episode that already reached ``max_steps`` (two small reductions per step,
  a few microseconds on a CPU, but two host syncs on a GPU: pass ``False`` there once the policy and the loop are
  trusted; unchecked, an ended episode goes on advancing its ores past ``max_steps``). Actions are clipped to
  ``[-1, 1]``.
* :meth:`reset` restarts all episodes or those of a boolean ``mask``; :meth:`step` never resets: reset the
  episodes that ended before stepping again. The Gymnasium wrapper in :mod:`mining_env.vector_env` does the
  autoreset.
* :func:`rollout` runs whole episodes from reset and returns a :class:`Rollout` (``Phi``, ores refined, class
  credits, frames, optionally per-agent trajectories). A batch of teams where every agent has its own weights is
  one ``moiim.policy.PolicyStack`` of ``B * S`` rows in team-major order: ``rollout(engine, stack.act_teams)``.

How a step stays a fixed number of tensor operations (about 60, none a loop over episodes, agents or ores):
agents and ores are one list of ``O = S + K`` sensed objects per episode, so one contiguous ``(B, S, O)``
distance tensor serves the work radii, the observation radii and the sensors; each object's sensor bin
(``4 * group + quadrant``) goes through one ``scatter_add``; the quadrant comes from the signs of the offset,
which give exactly the reference's ``atan2`` rule (see :func:`_quadrant`); stage advances and credits are a
``(3, S) x (S, K)`` count per episode. Radius tests on ``(B, S, O)`` tensors are float arithmetic
(:func:`_within`), because bool compare-and-select kernels measured 4-30x slower than float ones on the CPU
this was tuned on. Everything that depends only on the layouts is precomputed by :meth:`set_layouts`.
``torch.compile`` of the step was measured and not adopted: it compiled (5-25 s per shape) but was no faster
than this eager step at B >= 64, where the policies' weight streaming dominates anyway
(``benchmarks/engine.py``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
import torch

from mining_env.config import ACT_DIM, N_CLASSES, N_OBJECTIVES, OBS_DIM, REFINED, Layout, MiningConfig

_DTYPES = (torch.float32, torch.float64)


_QUADRANT_OF_SIGNS = torch.tensor([2, 2, 1, 3, 0, 1, 3, 0, 0])
"""Quadrant by ``(sign dx, sign dy)``, at index ``3 (sign dx + 1) + (sign dy + 1)``."""


def _quadrant(dx: torch.Tensor, dy: torch.Tensor, table: torch.Tensor = _QUADRANT_OF_SIGNS) -> torch.Tensor:
    """``min(floor((atan2(dy, dx) mod 2 pi) / (pi / 2)), 3)`` from the signs of ``dx`` and ``dy``, as int64.

    Quadrant ``q`` is the half-open angle range ``[q pi/2, (q+1) pi/2)``, so an axis belongs to the quadrant
    it starts: ``+x -> 0``, ``+y -> 1``, ``-x -> 2``, ``-y -> 3``, and a coincident object (``atan2(0, 0) = 0``)
    is in 0. Differences of positions are never ``-0`` (``x - x = +0``), so the sign of zero never matters.
    The float ``atan2`` formula can only differ from this exact rule for an object within about 1e-16 radians
    of an axis without being on it, which continuous positions do not produce.
    """
    signs = torch.add(torch.sign(dy), torch.sign(dx), alpha=3).add_(4).long()
    return table.take(signs)


def _within(distance: torch.Tensor, radius: torch.Tensor) -> torch.Tensor:
    """``1.0`` where ``distance <= radius``, else ``0.0``, in their dtype.

    Float arithmetic instead of a bool compare-and-select, which are several times slower on CPU: the sign of
    ``radius - distance`` is exact (0 only when they are equal), so this is the inclusive test exactly.
    """
    return torch.sub(radius, distance).sign_().add_(1.0).clamp_(max=1.0)


def _as_layouts(layouts: Layout | Sequence[Layout], batch_size: int | None) -> list[Layout]:
    if isinstance(layouts, Layout):
        n = 1 if batch_size is None else batch_size
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"batch_size={batch_size!r} is invalid: expected an integer >= 1")
        return [layouts] * int(n)
    layouts = list(layouts)
    if not layouts or not all(isinstance(x, Layout) for x in layouts):
        raise ValueError(f"layouts={layouts!r} is invalid: expected a Layout or a non-empty sequence of Layouts")
    if batch_size is not None and batch_size != len(layouts):
        raise ValueError(f"batch_size={batch_size!r} is invalid: {len(layouts)} layouts were given; pass "
                         f"batch_size=None or {len(layouts)}, or a single Layout to broadcast")
    return layouts


class BatchedMiningEngine:
    """``B`` cooperative-mining episodes stepped together (see the module docstring for the interface)."""

    def __init__(self, config: MiningConfig, layouts: Layout | Sequence[Layout], batch_size: int | None = None,
                 device: str | torch.device = "cpu", dtype: torch.dtype = torch.float32,
                 check_actions: bool = True):
        if not isinstance(config, MiningConfig):
            raise ValueError(f"config={config!r} is invalid: expected a MiningConfig")
        if dtype not in _DTYPES:
            raise ValueError(f"dtype={dtype!r} is invalid: expected torch.float32 or torch.float64")
        layouts = _as_layouts(layouts, batch_size)
        first = layouts[0]
        self.n_agents, self.n_ores = first.n_agents, first.n_ores
        self.config, self.device, self.dtype = config, torch.device(device), dtype
        self.batch_size = len(layouts)
        self.check_actions = check_actions
        b, s, k = self.batch_size, self.n_agents, self.n_ores
        kw = dict(device=self.device, dtype=dtype)
        self._classes3 = torch.arange(N_CLASSES, device=self.device)
        self._quadrant_table = _QUADRANT_OF_SIGNS.to(self.device)
        self._lambda = torch.tensor(config.utility_weights, **kw)  # (3 classes, 2 types)
        # Sensed objects: agents then ores. Their positions share one buffer so that a step writes the agents'
        # part in place; ``positions`` is a view of it.
        self._objects = torch.zeros(b, s + k, 2, **kw)
        self.positions = self._objects[:, :s]
        self.stages = torch.zeros(b, k, dtype=torch.int64, device=self.device)
        self.t = torch.zeros(b, dtype=torch.int64, device=self.device)
        self.class_credits = torch.zeros(b, N_CLASSES, **kw)
        self.team_fitness = torch.zeros(b, N_OBJECTIVES, **kw)
        self.ore_positions = torch.zeros(b, k, 2, **kw)
        self.ore_types = torch.zeros(b, k, dtype=torch.int64, device=self.device)
        self.ore_values = torch.zeros(b, k, **kw)
        self.ore_radii = torch.zeros(b, k, **kw)
        self.agent_classes = torch.zeros(b, s, dtype=torch.int64, device=self.device)
        self.agent_starts = torch.zeros(b, s, 2, **kw)
        self.obs_radii = torch.zeros(b, s, **kw)
        self.set_layouts(layouts)
        self.reset()

    # -- layouts --------------------------------------------------------------------------------------------
    def set_layouts(self, layouts: Layout | Sequence[Layout], index: Sequence[int] | torch.Tensor | None = None
                    ) -> None:
        """Give episodes ``index`` (all if ``None``; a sequence of ints or a ``(B,)`` bool mask) new layouts.

        The new worlds take effect at once; call :meth:`reset` on those episodes to start them from their
        layouts' starts. A single ``Layout`` is broadcast to every selected episode.
        """
        rows = torch.arange(self.batch_size) if index is None else torch.as_tensor(index).reshape(-1).cpu()
        if rows.dtype == torch.bool:
            if rows.shape != (self.batch_size,):
                raise ValueError(f"index is a mask of shape {tuple(rows.shape)}; expected ({self.batch_size},)")
            rows = rows.nonzero().reshape(-1)
        if len(rows) and (rows.min() < 0 or rows.max() >= self.batch_size):
            raise ValueError(f"index={rows.tolist()} is invalid: expected episode indices in [0, {self.batch_size})")
        layouts = [layouts] * len(rows) if isinstance(layouts, Layout) else list(layouts)
        if len(layouts) != len(rows):
            raise ValueError(f"layouts has {len(layouts)} entries for {len(rows)} selected episodes")
        for i, layout in enumerate(layouts):
            if not isinstance(layout, Layout):
                raise ValueError(f"layouts[{i}]={layout!r} is invalid: expected a Layout")
            if (layout.n_agents, layout.n_ores) != (self.n_agents, self.n_ores):
                raise ValueError(f"layouts[{i}] has {layout.n_agents} agents and {layout.n_ores} ores; every "
                                 f"episode of this engine has S={self.n_agents} agents and K={self.n_ores} ores")
            layout.check_fits(self.config)
            layout.check_reachable(self.config)
        if not len(rows):
            return
        rows = rows.to(self.device)

        def put(target: torch.Tensor, name: str) -> None:
            target[rows] = torch.as_tensor(np.stack([getattr(x, name) for x in layouts]), dtype=target.dtype,
                                           device=self.device)

        for name in ("ore_positions", "ore_types", "ore_values", "ore_radii", "agent_classes", "agent_starts",
                     "obs_radii"):
            put(getattr(self, name), name)
        self._derive()

    def _derive(self) -> None:
        """Everything a step needs that depends on the layouts only."""
        s, k, f = self.n_agents, self.n_ores, self.dtype
        self._objects[:, s:] = self.ore_positions
        iron = self.ore_types == 0
        # Sensor bin base per object: 4 * class for agents, 12 + 4 * type for ores.
        self._object_bins = torch.cat([4 * self.agent_classes, 12 + 4 * self.ore_types], dim=1)[:, None, :]
        # Observation radius per (sensing agent, object); -1 on the agent itself so that it never senses itself.
        radius = self.obs_radii[:, :, None].expand(-1, -1, s + k).clone()
        diagonal = torch.arange(s, device=self.device)
        radius[:, diagonal, diagonal] = -1.0
        self._sense_radius = radius
        self._agent_ones = torch.ones(self.batch_size, s, device=self.device, dtype=f)
        self._class_onehot = (self.agent_classes[:, None, :] == self._classes3[None, :, None]).to(f)  # (B,3,S)
        # lambda[class_j, type_k] * v_k: the utility of agent j is the sum over the counted ores in range.
        self._utility_weight = self._lambda[self.agent_classes[:, :, None], self.ore_types[:, None, :]] \
            * self.ore_values[:, None, :]
        calcite = (~iron).to(f)
        # Refined mask (B,K) @ this (B,K,3) gives (phi_0, n calcite, phi_1's scale).
        scale = self.ore_values * calcite if self.config.phi1_value_weighted else calcite
        self._fitness_matrix = torch.stack([self.ore_values * iron.to(f), calcite, scale], dim=2)

    # -- episodes -------------------------------------------------------------------------------------------
    def reset(self, mask: torch.Tensor | None = None) -> torch.Tensor:
        """Restart all episodes, or those where the ``(B,)`` bool ``mask`` is true; return every episode's
        current observation ``(B, S, 20)``."""
        if mask is None:
            self.positions.copy_(self.agent_starts)
            self.stages.zero_()
            self.t.zero_()
            self.class_credits.zero_()
            self.team_fitness.zero_()
        else:
            mask = torch.as_tensor(mask, device=self.device)
            if mask.dtype != torch.bool or mask.shape != (self.batch_size,):
                raise ValueError(f"mask has dtype {mask.dtype} and shape {tuple(mask.shape)}; expected a bool "
                                 f"tensor of shape ({self.batch_size},)")
            self.positions.copy_(torch.where(mask[:, None, None], self.agent_starts, self.positions))
            keep = ~mask
            self.stages.mul_(keep[:, None])
            self.t.mul_(keep)
            self.class_credits.mul_(keep[:, None])
            self.team_fitness.mul_(keep[:, None])
        dx, dy, dist = self._geometry()
        return self._observe(dx, dy, dist, self.stages < REFINED)

    def step(self, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Apply ``actions (B, S, 3)``; return ``(obs (B,S,20), reward (B,2), utility (B,S), truncated (B,))``.

        Every episode must be short of ``max_steps``: reset the truncated ones first (checked with
        ``check_actions``)."""
        cfg, s = self.config, self.n_agents
        actions = torch.as_tensor(actions, device=self.device)
        if actions.shape != (self.batch_size, s, ACT_DIM):
            raise ValueError(f"actions has shape {tuple(actions.shape)}; expected ({self.batch_size}, {s}, "
                             f"{ACT_DIM}) = (episodes, agents, (dx, dy, work))")
        if self.check_actions:
            if bool(torch.isnan(actions).any()):
                raise ValueError("actions contain NaN; expected numbers (they are clipped to [-1, 1])")
            ended = self.t >= cfg.max_steps
            if bool(ended.any()):
                raise RuntimeError(f"step() on episode(s) {ended.nonzero().reshape(-1).tolist()} that already "
                                   f"reached max_steps={cfg.max_steps}; reset them first (reset(mask))")
        a = actions.to(self.dtype).clamp(-1.0, 1.0)
        # 1-2. all agents move (multiply, then add: the reference's rounding), clamped to the map.
        self.positions.add_(a[..., :2] * cfg.max_speed).clamp_(0.0, cfg.map_size)
        dx, dy, dist = self._geometry()
        # 3-5. ores whose stage class has enough working agents in range advance, crediting that class.
        in_ore = _within(dist[:, :, s:], self.ore_radii[:, None, :])  # (B,S,K), 1.0 / 0.0
        if cfg.presence_only:
            counted = in_ore
        else:
            counted = in_ore * (a[:, :, 2:3] > cfg.work_threshold)
        workers = torch.bmm(self._class_onehot, counted)  # (B,3,K) working agents per class
        advance = (workers >= cfg.coupling) & (self.stages[:, None, :] == self._classes3[None, :, None])
        self.class_credits.add_(torch.bmm(advance.to(self.dtype), self.ore_values[:, :, None])[:, :, 0])
        self.stages.add_(advance.any(dim=1))
        self.t.add_(1)
        alive = self.stages < REFINED
        # 8. utility (eq. 9) over the ores in range that still count.
        if cfg.stage_aware_utility:
            at_own_stage = self.stages[:, None, :] == self.agent_classes[:, :, None]
            weight = self._utility_weight * at_own_stage
        else:
            weight = self._utility_weight * alive[:, None, :]
        utility = (in_ore * weight).sum(dim=2)
        obs = self._observe(dx, dy, dist, alive)
        # 9. Phi and the reward.
        previous = self.team_fitness
        self.team_fitness = self._fitness(~alive)
        if cfg.reward_mode == "sparse":
            reward = self.team_fitness * (self.t == cfg.max_steps)[:, None]
        else:
            reward = self.team_fitness - previous
        return obs, reward, utility, self.t >= cfg.max_steps

    # -- pieces of a step -----------------------------------------------------------------------------------
    def _geometry(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Displacements (object - agent) and distances from every agent to every object, ``(B, S, O)`` each,
        contiguous (strided x/y views would slow every later op)."""
        objects, agents = self._objects[:, None, :, :], self.positions[:, :, None, :]
        dx = objects[..., 0] - agents[..., 0]
        dy = objects[..., 1] - agents[..., 1]
        return dx, dy, torch.sqrt(dx * dx + dy * dy)

    def _observe(self, dx: torch.Tensor, dy: torch.Tensor, dist: torch.Tensor, alive: torch.Tensor
                 ) -> torch.Tensor:
        """The 20 density sensors of every agent (rules step 7) from the current state."""
        cfg = self.config
        numerator = torch.cat([self._agent_ones, self.ore_values * alive], dim=1)[:, None, :]  # (B,1,O)
        seen = _within(dist, self._sense_radius)
        density = seen.mul_(numerator).div_(dist.clamp(min=cfg.distance_floor))
        bins = self._object_bins + _quadrant(dx, dy, self._quadrant_table)
        obs = torch.zeros(self.batch_size, self.n_agents, OBS_DIM, device=self.device, dtype=self.dtype)
        obs.scatter_add_(2, bins, density)
        if cfg.empty_quadrant_value != 0.0:
            counted = _within(dist, self._sense_radius) * torch.cat([self._agent_ones, alive], dim=1)[:, None, :]
            hits = torch.zeros_like(obs).scatter_add_(2, bins, counted)
            obs = torch.where(hits > 0, obs, cfg.empty_quadrant_value)
        return obs

    def _fitness(self, refined: torch.Tensor) -> torch.Tensor:
        """``Phi (B, 2)`` of a ``(B, K)`` refined mask (spec 1.6)."""
        sums = torch.bmm(refined.to(self.dtype)[:, None, :], self._fitness_matrix)[:, 0]  # (B,3)
        phi1 = sums[:, 2] * torch.exp(-sums[:, 1] / self.config.psi)
        return torch.stack([sums[:, 0], phi1], dim=1)


# -- whole episodes -------------------------------------------------------------------------------------------
Policy = Callable[[torch.Tensor], torch.Tensor]


@dataclass
class Rollout:
    """What :func:`rollout` returns. Trajectories are ``None`` unless ``record=True``."""

    team_fitness: torch.Tensor
    """``(B, 2)`` ``Phi`` at the end of each episode."""
    ores_refined: torch.Tensor
    """``(B,)`` int64 number of refined ores."""
    refined_fraction: torch.Tensor
    """``(B,)`` ``ores_refined / K``."""
    class_credits: torch.Tensor
    """``(B, 3)`` credit per class (rover, excavator, refiner)."""
    frames: int
    """Env steps taken, ``B * T``."""
    obs: torch.Tensor | None = None
    """``(B, T, S, 20)`` observation each agent acted on (``obs`` and ``next_obs`` are two views of one
    ``(B, T + 1, S, 20)`` buffer)."""
    actions: torch.Tensor | None = None
    """``(B, T, S, 3)`` the policy's actions (before the engine's clipping)."""
    next_obs: torch.Tensor | None = None
    """``(B, T, S, 20)`` observation after the step."""
    utility: torch.Tensor | None = None
    """``(B, T, S)`` class utility after the step."""


@torch.no_grad()
def rollout(engine: BatchedMiningEngine, policy: Policy, record: bool = False) -> Rollout:
    """Run every episode of ``engine`` from reset to ``max_steps`` with ``policy(obs (B,S,20)) -> (B,S,3)``."""
    steps = engine.config.max_steps
    b, s = engine.batch_size, engine.n_agents
    obs = engine.reset()
    if record:
        kw = dict(device=engine.device, dtype=engine.dtype)
        # One (B, T+1, S, 20) buffer holds obs and next_obs as two overlapping views.
        observations = torch.empty(b, steps + 1, s, OBS_DIM, **kw)
        actions_seen = torch.empty(b, steps, s, ACT_DIM, **kw)
        utilities = torch.empty(b, steps, s, **kw)
        observations[:, 0] = obs
    for t in range(steps):
        actions = policy(obs)
        obs, _, utility, _ = engine.step(actions)
        if record:
            actions_seen[:, t] = actions
            observations[:, t + 1] = obs
            utilities[:, t] = utility
    refined = (engine.stages == REFINED).sum(dim=1)
    result = Rollout(team_fitness=engine.team_fitness.clone(), ores_refined=refined,
                     refined_fraction=refined.to(engine.dtype) / engine.n_ores,
                     class_credits=engine.class_credits.clone(), frames=b * steps)
    if record:
        result.obs, result.next_obs = observations[:, :-1], observations[:, 1:]
        result.actions, result.utility = actions_seen, utilities
    return result
