"""
# Cooperative Mining

| Import             | `from mining_env import parallel_env`                                  |
|--------------------|------------------------------------------------------------------------|
| Actions            | Continuous                                                             |
| Parallel API       | Yes                                                                    |
| Manual control     | No                                                                     |
| Agents             | `agents = ["rover_0", ..., "excavator_0", ..., "refiner_0", ...]`      |
| Agents (c3 / c4)   | 16 (6 + 5 + 5) / 18 (6 + 6 + 6)                                        |
| Action shape       | `(3,)`: `(dx, dy, work)`                                               |
| Action values      | `Box(-1, 1, (3,), float32)`                                            |
| Observation shape  | `(20,)`                                                                |
| Observation values | `Box(low, high, (20,), float32)`, finite bounds (see Observations)     |
| Reward shape       | `(2,)`: `(phi_0 iron, phi_1 calcite)`, the same vector for every agent |
| Reward values      | `reward_space(agent)`: `Box(low, high, (2,), float64)`, bounds below   |

A team of asymmetric agents mines a square world (paper: Dixit & Tumer, ECAI 2024, section 4). Every ore
deposit goes through three stages, each done by one class: `c` rovers working inside its radius together
*mark* it, then `c` excavators *extract* it, then `c` refiners *refine* it (`c` is the coupling). The team
has two objectives: the summed value of refined iron, and a calcite score that peaks at `psi` refined calcite
ores. Every agent senses only densities of nearby agents and ores, in four quadrants.

The world is held by pymunk: agents are kinematic bodies, ores are sensor circles of their work radius, and
one point query per agent returns the candidate agents and ores within its observation radius. The inclusive
distance tests on those candidates are then done in float64 numpy, exactly as in `docs/rules.md`, so that the
batched torch engine reproduces this env to 1e-9.

### Observations

Twenty float32 values per agent, each a sum over objects within the agent's observation radius `obs_r`
(distance `d` floored at `distance_floor`), split by the quadrant of the vector from the agent to the
object, `q = min(floor((atan2(dy, dx) mod 2 pi) / (pi / 2)), 3)` in world axes (`q = 0`: `dx > 0, dy >= 0`;
a coincident object is in quadrant 0):

| index   | sensor                                                                      |
|---------|-----------------------------------------------------------------------------|
| 0 - 3   | rover density, quadrants 0 - 3: `sum 1 / d` over other rovers               |
| 4 - 7   | excavator density, quadrants 0 - 3                                          |
| 8 - 11  | refiner density, quadrants 0 - 3                                            |
| 12 - 15 | iron density, quadrants 0 - 3: `sum v_k / d` over iron ores not yet refined |
| 16 - 19 | calcite density, quadrants 0 - 3                                            |

A sensor whose quadrant holds no counted object reads `empty_quadrant_value` (0 by default). Observations
are computed from the state after the move and the stage advances of the step. The observation space is
bounded: `low = min(0, empty_quadrant_value)`; `high` is the class's agent count (agent sensors) or the type's
total ore value (ore sensors) over `distance_floor` (for a random layout the most it can hold), times
`1 + (S + K + 4) eps` (`eps` of float32) for the rounding of float32 sums. `distance_floor >= 1e-3` keeps every
sensor finite in float32.

### Actions

`(dx, dy, work)` in `[-1, 1]`; values outside are clipped (NaN raises `ValueError`). The agent moves
`max_speed * (dx, dy)` and is clamped to `[0, map_size]^2`. It works this step iff `work >
work_threshold` (`presence_only=True`: every agent works). All agents move first; then, for each ore not yet
refined, if at least `coupling` working agents of the class of its stage (rover: unmarked, excavator: marked,
refiner: extracted) are within its radius (inclusive), it advances one stage, and that class is credited the
ore's value (`class_credits`). An ore advances at most once per step.

### Rewards

The team fitness `Phi = (phi_0, phi_1)`: `phi_0` is the sum of `v_k` over refined iron ores, `phi_1 = n
exp(-n / psi)` with `n` refined calcite ores (`phi1_value_weighted=True`: the sum of their values times
`exp(-n / psi)`). Every agent gets the same 2-vector (float64), MOMAland style: with `reward_mode="sparse"`
0 on every step and `Phi` on the last; with `"increments"` the change of `Phi`. Either way the rewards of
an episode sum to `Phi`. `reward_space(agent)` bounds them: `[0, B]` (sparse) or `[(0, -B_1), B]`
(increments), `B` the best `Phi` any layout of this env can reach.

`infos[agent]["utility"]` is the class utility of eq. 9 each step: `lambda_c . (sum of v_k over the iron,
calcite ores not yet refined whose radius holds the agent)` (`stage_aware_utility=True`: only ores at the
agent's own stage). On the last step every info also holds `team_fitness` (`Phi`, float64), `ores_refined`
(count), `ores_refined_fraction` and `class_credits` (float64 `(3,)`: rover, excavator, refiner).

### Episode end

Every agent is truncated after `max_steps` steps (50); nothing terminates an episode early. After that,
`agents` is empty until the next `reset`.

### Arguments

`CooperativeMiningEnv(config=None, layout=None, render_mode=None)`, or `parallel_env(preset="c3",
layout=None, render_mode=None, **config_overrides)`. `config` is a `mining_env.config.MiningConfig`
(default: the `c3` preset), every field validated; [A] marks a choice of this package where the paper is
silent (docs/spec.md):

| field                  | default                      | meaning                                                    |
|------------------------|------------------------------|------------------------------------------------------------|
| `coupling`             | 3                            | agents of the right class that must work an ore together   |
| `composition`          | (6, 5, 5)                    | agents per (rover, excavator, refiner) [A] (c4: (6, 6, 6)) |
| `n_iron`, `n_calcite`  | 8, 8                         | ore counts [A]                                             |
| `max_steps`            | 50                           | episode length `T`                                         |
| `map_size`             | 100                          | side of the square world                                   |
| `max_speed`            | 5                            | units per step per axis at full action `dx = 1` [A]        |
| `ore_value_range`      | (2, 8)                       | `v_k ~ U`, continuous [A]                                  |
| `iron_radius_range`    | (8, 12)                      | iron work radius `~ U` [A]                                 |
| `calcite_radius_range` | (4, 8)                       | calcite work radius `~ U` [A]                              |
| `shared_radius`        | False                        | both radii from `U(4, 12)`, the paper's single range       |
| `obs_radius_range`     | (10, 14)                     | observation radius per agent `~ U`                         |
| `start_region`         | (40, 60)                     | agents start uniformly in `[low, high]^2` [A]              |
| `distance_floor`       | 1                            | sensor distances floored at this value, >= 1e-3 [A]        |
| `empty_quadrant_value` | 0                            | reading of an empty quadrant [A]                           |
| `work_threshold`       | 0                            | the agent works iff `work >` this [A]                      |
| `presence_only`        | False                        | ignore `work`: every agent in range counts [A]             |
| `psi`                  | 8                            | `phi_1` peaks at `psi` refined calcite ores                |
| `phi1_value_weighted`  | False                        | `phi_1` weighs refined calcite by value [A]                |
| `utility_weights`      | (.7, .3), (.2, .8), (.5, .5) | `lambda` (iron, calcite) per class                         |
| `stage_aware_utility`  | False                        | utility counts only ores at the agent's own stage [A]      |
| `reward_mode`          | "sparse"                     | `"sparse"` (`Phi` at the end) or `"increments"`            |
| `layout_seed`          | 0                            | seed of the layout kept for every episode [A]              |
| `randomize_layout`     | False                        | a fresh layout at every reset, from the seeded RNG         |
| `allow_unreachable`    | False                        | accept a team with a class of fewer than `coupling` agents |

Every stage needs `coupling` agents of one class, so a team (the composition, or a layout's agent classes)
with a class of fewer agents can never refine an ore: it raises `ValueError` at construction, naming the
class, its count and the coupling, unless `allow_unreachable=True`.

Presets (`mining_env.config.PRESETS`), in two task families over one ladder of rungs:

| rung | coupling | agents (rover, excavator, refiner) | ores (iron + calcite) | ids: radius `U(10, 14)` / whole map  |
|------|----------|------------------------------------|-----------------------|---------------------------------------|
| c1   | 1        | (2, 2, 2)                          | 4 + 4                 | `...C1-v0` / `...C1WholeMap-v0`       |
| c2   | 2        | (4, 3, 3)                          | 6 + 6                 | `...C2-v0` / `...C2WholeMap-v0`       |
| c3   | 3        | (6, 5, 5)                          | 8 + 8                 | `...C3-v0` / `...C3WholeMap-v0`       |
| c4   | 4        | (6, 6, 6)                          | 8 + 8                 | `...C4-v0` / `...C4WholeMap-v0`       |

Every id is `mining_env/CooperativeMining<RUNG>[WholeMap]-v0`; the presets are named `c3` and `c3-wholemap`.
`c3` and `c4` are the paper's settings; `c1` and `c2` are easier rungs that change only the coupling, the team
and the ore counts. `mining_env/CooperativeMining-v0` is an alias of `c3`.

*Whole-map sensing.* In the `-wholemap` family every agent senses the whole map: its observation radius is 150,
more than the map's diagonal (141.4), and every other rule is its rung's. A layout seed draws the same ores and
starts in both families. Why a second family: the paper reads its quadrant sensors from MERL (Khadka et al.,
its reference [19]), whose rover domain senses the whole world (`obs_radius = dim_x * 10`), and a radius of 10
to 14 caps what a memoryless team can do: the scripted reactive team (`baselines.reactive`, layouts 0 to 4)
refines 22.5 % of `c1` and 7.5 % of `c3` at the 10-14 radius, 87.5 % and 46.2 % with whole-map sensing. There,
what a learner finds, not what its sensors allow, sets its score. The 10-14 ids keep their meaning and their
stored results; the two families are scored apart.

`layout`: an explicit `mining_env.config.Layout` (ore positions, types, values, radii; agent classes,
starts, observation radii). It is the truth: the env's config becomes `layout.config_for(config)`
(composition and ore counts from the layout). It cannot be combined with `randomize_layout=True`.
`render_mode`: `None`, `"rgb_array"` (uint8 `H x W x 3` frames, no display needed) or `"human"` (a
pygame window).

`env.config` is the effective config and `env.layout` the current episode's layout (with
`randomize_layout=True`, the `layout_seed` one until the first reset). `env.snapshot()` returns float64 /
int64 copies of the internal state (positions, stages, observations, utilities, class credits, team fitness,
t), the reference for parity tests.

### Version history

* v0: initial release; the whole-map sensing ids (`...WholeMap-v0`) are a family of their own beside it, not a
  new version of the 10-14 ids.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import numpy as np
import pymunk
from gymnasium import spaces
from gymnasium.utils import EzPickle, seeding
from pettingzoo import ParallelEnv

from mining_env.config import (
    ACT_DIM,
    N_CLASSES,
    N_OBJECTIVES,
    OBS_DIM,
    REFINED,
    Layout,
    MiningConfig,
    PRESETS,
    agent_names,
    fitness_bounds,
    layout_for_seed,
    make_config,
    sample_layout,
    team_fitness,
)

_AGENT_CATEGORY, _ORE_CATEGORY = 0b01, 0b10
_QUERY_MARGIN = 1e-6
"""pymunk's point query is strict (``distance < max``); the margin makes it a superset of the exact test."""


class MiningWorld:
    """The pymunk world of one layout: agents as kinematic bodies, ores as sensor circles of their work radius.

    It answers one question, fast: which agents and ores may lie within each agent's observation radius.
    The answer is a superset; callers apply the exact float64 tests.
    """

    def __init__(self, layout: Layout):
        self.space = pymunk.Space()
        self._index: dict[pymunk.Shape, tuple[int, int]] = {}  # shape -> (category, agent or ore index)
        for k, (pos, radius) in enumerate(zip(layout.ore_positions, layout.ore_radii)):
            ore = pymunk.Circle(self.space.static_body, float(radius), offset=(float(pos[0]), float(pos[1])))
            ore.sensor = True
            ore.filter = pymunk.ShapeFilter(categories=_ORE_CATEGORY)
            self.space.add(ore)
            self._index[ore] = (_ORE_CATEGORY, k)
        self.bodies = []
        for j in range(layout.n_agents):
            body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
            shape = pymunk.Circle(body, 0.0)
            shape.sensor = True
            shape.filter = pymunk.ShapeFilter(categories=_AGENT_CATEGORY)
            self.space.add(body, shape)
            self.bodies.append(body)
            self._index[shape] = (_AGENT_CATEGORY, j)
        self.obs_radii = layout.obs_radii

    def place_agents(self, positions: np.ndarray) -> None:
        for body, (x, y) in zip(self.bodies, positions):
            body.position = (float(x), float(y))
            self.space.reindex_shapes_for_body(body)

    def candidates(self, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(i, j)`` agent pairs (``j != i``) and ``(i, k)`` agent-ore pairs that may be within ``obs_radii[i]``
        of agent ``i``, or (ores) may hold agent ``i`` in their radius. Index arrays, int64."""
        pairs: dict[int, tuple[list[int], list[int]]] = {_AGENT_CATEGORY: ([], []), _ORE_CATEGORY: ([], [])}
        query_filter = pymunk.ShapeFilter()
        for i, ((x, y), radius) in enumerate(zip(positions, self.obs_radii)):
            # An ore circle's distance is to its rim, so obs_r + margin covers both "centre within obs_r" and
            # "agent inside the circle" (a negative distance).
            for hit in self.space.point_query((float(x), float(y)), float(radius) + _QUERY_MARGIN, query_filter):
                category, index = self._index[hit.shape]
                if category == _AGENT_CATEGORY and index == i:
                    continue
                sources, targets = pairs[category]
                sources.append(i)
                targets.append(index)
        (ai, aj), (oi, ok) = pairs[_AGENT_CATEGORY], pairs[_ORE_CATEGORY]
        return tuple(np.asarray(index, dtype=np.int64) for index in (ai, aj, oi, ok))


class Neighbourhood(NamedTuple):
    """Candidate pairs from pymunk with their exact float64 offsets and distances (``delta`` = object - agent)."""

    ai: np.ndarray
    aj: np.ndarray
    agent_delta: np.ndarray
    agent_d: np.ndarray
    oi: np.ndarray
    ok: np.ndarray
    ore_delta: np.ndarray
    ore_d: np.ndarray


def quadrant(delta: np.ndarray) -> np.ndarray:
    """Quadrant 0..3 of each vector ``(dx, dy)`` in ``delta (..., 2)`` (a zero vector is in quadrant 0)."""
    angle = np.mod(np.arctan2(delta[..., 1], delta[..., 0]), 2 * np.pi)
    return np.minimum(np.floor(angle / (np.pi / 2)), 3).astype(np.int64)


def _distance(delta: np.ndarray) -> np.ndarray:
    # sqrt of the sum of squares, written out so that the torch engine can compute it identically.
    return np.sqrt(delta[..., 0] * delta[..., 0] + delta[..., 1] * delta[..., 1])


class CooperativeMiningEnv(ParallelEnv, EzPickle):
    """The cooperative-mining ``ParallelEnv``; the module docstring is its documentation."""

    metadata = {"render_modes": ["human", "rgb_array"], "name": "cooperative_mining_v0",
                "is_parallelizable": True, "render_fps": 10}

    def __init__(self, config: MiningConfig | None = None, layout: Layout | None = None,
                 render_mode: str | None = None):
        EzPickle.__init__(self, config=config, layout=layout, render_mode=render_mode)
        if config is None:
            config = PRESETS["c3"]
        if not isinstance(config, MiningConfig):
            raise ValueError(f"config={config!r} is invalid: expected a MiningConfig or None")
        if layout is not None:
            if not isinstance(layout, Layout):
                raise ValueError(f"layout={layout!r} is invalid: expected a mining_env.config.Layout or None")
            if config.randomize_layout:
                raise ValueError("layout was given with MiningConfig.randomize_layout=True: an explicit layout "
                                 "is fixed; pass one or the other")
            config = layout.config_for(config)
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode={render_mode!r} is invalid: expected None or one of "
                             f"{self.metadata['render_modes']}")
        self.config = config
        self.render_mode = render_mode
        self.layout = layout if layout is not None else layout_for_seed(config)
        self._world = MiningWorld(self.layout)
        self.possible_agents = agent_names(self.layout.agent_classes)
        self.agents: list[str] = []
        self._slot = {name: i for i, name in enumerate(self.possible_agents)}

        obs_space = spaces.Box(*self._observation_bounds(), dtype=np.float32)
        act_space = spaces.Box(-1.0, 1.0, (ACT_DIM,), np.float32)
        bound = self._fitness_bound()
        reward_low = np.zeros(N_OBJECTIVES) if config.reward_mode == "sparse" else np.array([0.0, -bound[1]])
        reward_space = spaces.Box(reward_low, bound, (N_OBJECTIVES,), np.float64)
        # One object per kind, shared by all agents: spaces are identical (SuperSuit needs that) and stable.
        self.observation_spaces = dict.fromkeys(self.possible_agents, obs_space)
        self.action_spaces = dict.fromkeys(self.possible_agents, act_space)
        self.reward_spaces = dict.fromkeys(self.possible_agents, reward_space)

        self._np_random: np.random.Generator | None = None
        self._state: dict[str, Any] | None = None
        self._renderer = None

    def _ore_value_totals(self) -> np.ndarray:
        """Per ore type (iron, calcite), the most value a played layout holds: the fixed layout's totals, or
        the ceiling of a random layout (every ore at the top of ``ore_value_range``)."""
        c, lay = self.config, self.layout
        if c.randomize_layout:
            return np.array([c.n_iron, c.n_calcite]) * c.ore_value_range[1]
        return np.array([lay.ore_values[lay.ore_types == o].sum() for o in range(N_OBJECTIVES)])

    def _observation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Float32 ``(low, high)``. A sensor sums ``1 / d`` or ``v_k / d`` with ``d >= distance_floor``, so it is
        at most the class's agent count or the type's total value over ``distance_floor``, which objects stacked
        on the agent reach; a float32 sum of them (the engine's) can round up by about one float32 epsilon per
        term, hence the margin."""
        c = self.config
        high = np.concatenate([np.repeat(np.asarray(c.composition, float), 4), np.repeat(self._ore_value_totals(), 4)])
        high *= (1 + (c.n_agents + c.n_ores + 4) * np.finfo(np.float32).eps) / c.distance_floor
        high = np.maximum(high, c.empty_quadrant_value)
        low = np.full(OBS_DIM, min(0.0, c.empty_quadrant_value))
        # Rounding to float32 is monotone, so a float32 observation stays within the rounded bounds.
        return low.astype(np.float32), high.astype(np.float32)

    def _fitness_bound(self) -> np.ndarray:
        """The best ``Phi`` of any layout this env plays (the reward space's upper bound)."""
        c = self.config
        if not c.randomize_layout:
            return fitness_bounds(self.layout, c)
        n = np.arange(c.n_calcite + 1)
        scale = n * c.ore_value_range[1] if c.phi1_value_weighted else n
        return np.array([self._ore_value_totals()[0], float(np.max(scale * np.exp(-n / c.psi)))])

    # -- spaces ------------------------------------------------------------------------------------------------
    def _check_agent(self, agent: str) -> None:
        if agent not in self._slot:
            raise ValueError(f"agent {agent!r} is unknown; agents are {self.possible_agents}")

    def observation_space(self, agent: str) -> spaces.Box:
        self._check_agent(agent)
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        self._check_agent(agent)
        return self.action_spaces[agent]

    def reward_space(self, agent: str) -> spaces.Box:
        self._check_agent(agent)
        return self.reward_spaces[agent]

    # -- episode -----------------------------------------------------------------------------------------------
    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None or self._np_random is None:
            self._np_random, _ = seeding.np_random(seed)
        if self.config.randomize_layout:
            self.layout = sample_layout(self.config, self._np_random)
            self._world = MiningWorld(self.layout)
        positions = self.layout.agent_starts.astype(np.float64)  # a writable copy
        stages = np.zeros(self.layout.n_ores, dtype=np.int64)
        observations = self._observe(self._neighbourhood(positions), stages)
        self._state = {
            "positions": positions,
            "stages": stages,
            "observations": observations,
            "utilities": np.zeros(self.layout.n_agents),
            "class_credits": np.zeros(N_CLASSES),
            "team_fitness": np.zeros(N_OBJECTIVES),
            "t": 0,
        }
        self.agents = list(self.possible_agents)
        if self.render_mode == "human":
            self.render()
        obs32 = observations.astype(np.float32)
        return {a: obs32[i] for i, a in enumerate(self.agents)}, {a: {} for a in self.agents}

    def _parse_actions(self, actions: dict) -> np.ndarray:
        if self._state is None:
            raise RuntimeError("step() called before reset()")
        if not self.agents:
            raise RuntimeError("step() called after the episode ended (every agent was truncated); call reset()")
        if not isinstance(actions, dict):
            raise ValueError(f"actions must be a dict agent -> (3,) array, got {type(actions).__name__}")
        unknown = [a for a in actions if a not in self._slot]
        if unknown:
            raise ValueError(f"actions for unknown agent(s) {unknown}; agents are {self.agents}")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"no action for agent(s) {missing}: every live agent acts every step")
        out = np.empty((len(self.possible_agents), ACT_DIM))
        for agent, i in self._slot.items():
            try:
                a = np.asarray(actions[agent], dtype=np.float64)
            except (TypeError, ValueError):
                raise ValueError(f"action of {agent} is {actions[agent]!r}: expected a numeric array of shape "
                                 f"({ACT_DIM},)") from None
            if a.shape != (ACT_DIM,):
                raise ValueError(f"action of {agent} has shape {a.shape}: expected ({ACT_DIM},) = (dx, dy, work)")
            if np.isnan(a).any():
                raise ValueError(f"action of {agent} is {a.tolist()}: NaN is not an action")
            out[i] = a
        return np.clip(out, -1.0, 1.0)

    def step(self, actions: dict):
        a = self._parse_actions(actions)
        c, lay, st = self.config, self.layout, self._state
        positions = np.clip(st["positions"] + c.max_speed * a[:, :2], 0.0, c.map_size)
        working = np.ones(len(a), dtype=bool) if c.presence_only else a[:, 2] > c.work_threshold
        nb = self._neighbourhood(positions)
        inside = nb.ore_d <= self.layout.ore_radii[nb.ok]
        oi, ok = nb.oi[inside], nb.ok[inside]  # agent oi is in ore ok's radius
        stages = st["stages"].copy()
        counts = (lay.agent_classes[oi] == stages[ok]) & working[oi]
        n_working = np.bincount(ok[counts], minlength=lay.n_ores)
        advance = (stages < REFINED) & (n_working >= c.coupling)
        credits = st["class_credits"].copy()
        np.add.at(credits, stages[advance], lay.ore_values[advance])
        stages[advance] += 1

        observations = self._observe(nb, stages)
        utilities = self._utilities(oi, ok, stages)
        fitness = team_fitness(stages == REFINED, lay, c)
        t = st["t"] + 1
        if c.reward_mode == "sparse":
            reward = fitness.copy() if t == c.max_steps else np.zeros(N_OBJECTIVES)
        else:
            reward = fitness - st["team_fitness"]
        self._state = {"positions": positions, "stages": stages, "observations": observations,
                       "utilities": utilities, "class_credits": credits, "team_fitness": fitness, "t": t}

        done = t >= c.max_steps
        obs32 = observations.astype(np.float32)
        agents = self.agents
        obs = {a: obs32[self._slot[a]] for a in agents}
        rewards = {a: reward.copy() for a in agents}
        terminations = dict.fromkeys(agents, False)
        truncations = dict.fromkeys(agents, done)
        infos = {a: {"utility": float(utilities[self._slot[a]])} for a in agents}
        if done:
            refined = int((stages == REFINED).sum())
            for info in infos.values():
                info.update(team_fitness=fitness.copy(), ores_refined=refined,
                            ores_refined_fraction=refined / lay.n_ores, class_credits=credits.copy())
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return obs, rewards, terminations, truncations, infos

    # -- the exact rules on pymunk's candidates ----------------------------------------------------------------
    def _neighbourhood(self, positions: np.ndarray) -> "Neighbourhood":
        self._world.place_agents(positions)
        ai, aj, oi, ok = self._world.candidates(positions)
        agent_delta = positions[aj] - positions[ai]
        ore_delta = self.layout.ore_positions[ok] - positions[oi]
        return Neighbourhood(ai, aj, agent_delta, _distance(agent_delta), oi, ok, ore_delta, _distance(ore_delta))

    def _observe(self, nb: "Neighbourhood", stages: np.ndarray) -> np.ndarray:
        """The ``(S, 20)`` float64 observations (docs/rules.md, step 7)."""
        lay, c = self.layout, self.config
        sums = np.zeros((lay.n_agents, OBS_DIM))
        counted = np.zeros((lay.n_agents, OBS_DIM), dtype=np.int64)
        seen = nb.agent_d <= lay.obs_radii[nb.ai]
        rows = nb.ai[seen]
        cols = 4 * lay.agent_classes[nb.aj[seen]] + quadrant(nb.agent_delta[seen])
        np.add.at(sums, (rows, cols), 1.0 / np.maximum(nb.agent_d[seen], c.distance_floor))
        np.add.at(counted, (rows, cols), 1)

        seen = (nb.ore_d <= lay.obs_radii[nb.oi]) & (stages[nb.ok] < REFINED)
        rows, ores = nb.oi[seen], nb.ok[seen]
        cols = 12 + 4 * lay.ore_types[ores] + quadrant(nb.ore_delta[seen])
        np.add.at(sums, (rows, cols), lay.ore_values[ores] / np.maximum(nb.ore_d[seen], c.distance_floor))
        np.add.at(counted, (rows, cols), 1)
        return np.where(counted > 0, sums, c.empty_quadrant_value)

    def _utilities(self, oi: np.ndarray, ok: np.ndarray, stages: np.ndarray) -> np.ndarray:
        """Eq. 9 (docs/rules.md, step 8) from the (agent ``oi`` inside ore ``ok``) pairs and the new stages."""
        lay, c = self.layout, self.config
        keep = stages[ok] < REFINED
        if c.stage_aware_utility:
            keep &= stages[ok] == lay.agent_classes[oi]
        oi, ok = oi[keep], ok[keep]
        iron = lay.ore_types[ok] == 0
        iron_sum = np.bincount(oi[iron], lay.ore_values[ok[iron]], minlength=lay.n_agents)
        calcite_sum = np.bincount(oi[~iron], lay.ore_values[ok[~iron]], minlength=lay.n_agents)
        weights = np.asarray(c.utility_weights)[lay.agent_classes]  # (S, 2): lambda of each agent's class
        return weights[:, 0] * iron_sum + weights[:, 1] * calcite_sum

    # -- inspection and rendering --------------------------------------------------------------------------------
    def snapshot(self) -> dict[str, Any]:
        """Float64 / int64 copies of the state after the last reset or step (``t`` an int)."""
        if self._state is None:
            raise RuntimeError("snapshot() called before reset()")
        return {key: (value if key == "t" else value.copy()) for key, value in self._state.items()}

    def render(self):
        if self.render_mode is None:
            return None
        if self._state is None:
            raise RuntimeError("render() called before reset()")
        from mining_env.rendering import Renderer  # matplotlib is imported only when frames are drawn

        if self._renderer is None:
            self._renderer = Renderer(self.config, human=self.render_mode == "human",
                                      fps=self.metadata["render_fps"])
        return self._renderer.render(self.layout, self._state)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def parallel_env(preset: str = "c3", layout: Layout | None = None, render_mode: str | None = None,
                 **config_overrides: Any) -> CooperativeMiningEnv:
    """A :class:`CooperativeMiningEnv` of a preset (``"c1"`` to ``"c4"``, ``mining_env.config.PRESETS``) with
    some config fields overridden."""
    fields = [f.name for f in dataclasses.fields(MiningConfig)]
    unknown = sorted(set(config_overrides) - set(fields))
    if unknown:
        raise ValueError(f"unknown MiningConfig field(s) {unknown}; allowed: {fields}")
    return CooperativeMiningEnv(make_config(preset, **config_overrides), layout=layout, render_mode=render_mode)

