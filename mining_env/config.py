"""Configuration, presets and layouts of the cooperative-mining environment.

Everything that decides *what* an episode is lives here, shared by the pymunk reference env and the batched
torch engine, so that both read the same validated numbers:

* :class:`MiningConfig` -- the rules and the random draws (spec 1), one documented field each.
  Fields marked [A] are this package's choices where the paper is silent; their defaults and reasons are in docs/spec.md.
* :data:`PRESETS` -- ``"c3"`` (paper fig. 3) and ``"c4"`` (paper fig. 4), the ladder's easier rungs ``"c1"``
  and ``"c2"``, and the same four rungs with whole-map sensing, ``"c1-wholemap"`` to ``"c4-wholemap"``.
* :class:`Layout` -- an explicit world: ore positions, types, values and radii; agent classes, starts and
  observation radii. Tests and users build exact scenarios with it; :func:`sample_layout` draws one.
* the team objectives and their normalisers (spec 1.6), in numpy, for anything that is not batched.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

CLASS_NAMES: tuple[str, ...] = ("rover", "excavator", "refiner")
"""Agent classes, by index. Class ``i`` advances ores at stage ``i`` (mark, extract, refine)."""
ORE_TYPES: tuple[str, ...] = ("iron", "calcite")
"""Ore types, by index."""
STAGE_NAMES: tuple[str, ...] = ("unmarked", "marked", "extracted", "refined")
REFINED = 3
OBS_DIM = 20
"""12 agent densities (class-major, quadrant-minor) then 8 ore densities (type-major, quadrant-minor)."""
ACT_DIM = 3
"""``(dx, dy, work)``."""
QUADRANT_HEADINGS: tuple[tuple[float, float], ...] = ((1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0))
"""The move ``(dx, dy)`` of full speed toward the middle of each sensor quadrant (0: +x +y, 1: -x +y, 2: -x -y,
3: +x -y)."""
N_CLASSES = len(CLASS_NAMES)
N_OBJECTIVES = 2


def ore_density(obs):
    """``obs (..., 20) -> (..., 4)``: the ore sensors of each quadrant, iron and calcite summed (numpy or torch)."""
    return obs[..., 12:16] + obs[..., 16:20]


_REWARD_MODES = ("sparse", "increments")
MIN_DISTANCE_FLOOR = 1e-3
"""The smallest ``distance_floor``: a sensor then reads at most 1000 per agent and 1000 ``v_k`` per ore, so the
observations of any sane team and ore values stay far inside float32 (a floor near 0 overflows it)."""


def _fail(name: str, value: Any, allowed: str) -> None:
    raise ValueError(f"MiningConfig.{name}={value!r} is invalid: {allowed}")


def _why_unreachable(composition: tuple[int, ...], coupling: int) -> str | None:
    """Why a team of ``composition`` can never refine an ore under ``coupling``, or ``None`` if it can.

    Every stage needs ``coupling`` working agents of one class, so a single class short of it stops every ore
    before refinement and ``Phi`` stays 0 for ever."""
    short = [f"class {CLASS_NAMES[c]} has {n} agent(s)" for c, n in enumerate(composition) if n < coupling]
    if not short:
        return None
    return (f"{', '.join(short)}, fewer than coupling={coupling}: every stage of an ore needs coupling agents of "
            f"one class, so no ore can ever be refined and every reward is 0; add agents, lower the coupling, or "
            f"pass allow_unreachable=True to play such a team anyway")


def _check_range(name: str, value: Any, low: float = 0.0, strict_low: bool = False) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        _fail(name, value, "expected a pair (low, high) of numbers")
    bound_ok = lo > low if strict_low else lo >= low
    if not (math.isfinite(lo) and math.isfinite(hi) and bound_ok and lo <= hi):
        rel = ">" if strict_low else ">="
        _fail(name, value, f"expected finite low <= high with low {rel} {low}")
    return lo, hi


@dataclass(frozen=True)
class MiningConfig:
    """The rules and random draws of one cooperative-mining environment (spec 1).

    Every field is validated at construction; a bad value raises ``ValueError`` naming the field, the value and
    what is allowed. Instances are frozen and hashable; use :meth:`replace` to derive a variant.
    """

    coupling: int = 3
    """``c``: agents of the right class that must work an ore together to advance its stage (paper: 3 or 4)."""
    composition: tuple[int, int, int] = (6, 5, 5)
    """Team composition, agents per class ``(rover, excavator, refiner)``; ``S = sum``. [A] for ``c3``."""
    n_iron: int = 8
    """Number of iron deposits. [A]"""
    n_calcite: int = 8
    """Number of calcite deposits. [A]"""
    max_steps: int = 50
    """Episode length ``T``; the episode is truncated (never terminated) after this many steps."""
    map_size: float = 100.0
    """Side of the square world ``[0, map_size]^2``."""
    max_speed: float = 5.0
    """Units moved per step per axis at ``|dx| = 1`` (spec 1.3 explains why it cannot be 1). [A]"""
    ore_value_range: tuple[float, float] = (2.0, 8.0)
    """Ore values ``v_k ~ U(low, high)``, continuous. [A]"""
    iron_radius_range: tuple[float, float] = (8.0, 12.0)
    """Iron work radius ``r_k ~ U(low, high)`` (iron deposits are the larger ones). [A]"""
    calcite_radius_range: tuple[float, float] = (4.0, 8.0)
    """Calcite work radius ``r_k ~ U(low, high)``. [A]"""
    shared_radius: bool = False
    """Draw both ore types' radii from ``U(4, 12)``, the paper's single range, instead of the two above."""
    obs_radius_range: tuple[float, float] = (10.0, 14.0)
    """Observation radius per agent slot, ``~U(low, high)``."""
    start_region: tuple[float, float] = (40.0, 60.0)
    """Agents start uniformly in the square ``[low, high]^2``. [A]"""
    distance_floor: float = 1.0
    """Distances in the density sensors are floored at this value, so a coincident object reads finite. [A]
    At least :data:`MIN_DISTANCE_FLOOR`, so that the float32 observations stay finite."""
    empty_quadrant_value: float = 0.0
    """What a sensor reads when its quadrant holds no object (the equations are sums, so 0). [A]"""
    work_threshold: float = 0.0
    """An agent works this step iff its ``work`` action is greater than this. [A]"""
    presence_only: bool = False
    """Ignore ``work``: every agent of the right class within an ore's radius counts (rover-domain rule). [A]"""
    psi: float = 8.0
    """``psi`` in ``phi_1 = n exp(-n / psi)``: the calcite objective peaks at ``n = psi`` refined ores."""
    phi1_value_weighted: bool = False
    """``phi_1 = (sum of refined calcite values) exp(-n / psi)`` instead of ``n exp(-n / psi)``. [A]"""
    utility_weights: tuple[tuple[float, float], ...] = ((0.7, 0.3), (0.2, 0.8), (0.5, 0.5))
    """``lambda`` per class ``(iron, calcite)`` of the class utility (eq. 9): rover, excavator, refiner."""
    stage_aware_utility: bool = False
    """The utility counts only ores at the agent's own stage (a rover, unmarked ones; ...). [A]"""
    reward_mode: str = "sparse"
    """``"sparse"``: reward ``Phi`` on the last step, 0 before (the paper). ``"increments"``: the change of
    ``Phi`` each step. Either way an episode's rewards sum to ``Phi``."""
    layout_seed: int = 0
    """Seed of the layout drawn once and kept for every episode (spec 1.1). [A]"""
    randomize_layout: bool = False
    """Draw a fresh layout at every reset from the env's seeded RNG instead of the fixed ``layout_seed`` one."""
    allow_unreachable: bool = False
    """Accept a team with a class of fewer than ``coupling`` agents (in ``composition``, a layout, or an episode
    of the batched engine). Such a team can never refine an ore, so by default it is an error."""

    def __post_init__(self) -> None:
        for name in ("coupling", "n_iron", "n_calcite", "max_steps", "layout_seed"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                _fail(name, value, "expected an integer")
        if self.coupling < 1:
            _fail("coupling", self.coupling, "expected an integer >= 1")
        if self.n_iron < 0 or self.n_calcite < 0 or self.n_iron + self.n_calcite < 1:
            name = "n_iron" if self.n_iron < 0 else "n_calcite"
            _fail(name, getattr(self, name), "ore counts must be >= 0 with at least one ore in all")
        if self.max_steps < 1:
            _fail("max_steps", self.max_steps, "expected an integer >= 1")
        if self.layout_seed < 0:
            _fail("layout_seed", self.layout_seed, "expected an integer >= 0")
        try:
            comp = tuple(int(c) for c in self.composition)
        except (TypeError, ValueError):
            _fail("composition", self.composition, "expected 3 non-negative integers (rover, excavator, refiner)")
        if len(comp) != N_CLASSES or min(comp) < 0 or sum(comp) < 1 or comp != tuple(self.composition):
            _fail("composition", self.composition, "expected 3 non-negative integers (rover, excavator, refiner) "
                  "with at least one agent")
        object.__setattr__(self, "composition", comp)

        for name in ("map_size", "max_speed", "psi", "distance_floor"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) \
                    or not math.isfinite(value) or value <= 0:
                _fail(name, value, "expected a finite number > 0")
        if self.distance_floor < MIN_DISTANCE_FLOOR:
            _fail("distance_floor", self.distance_floor, f"expected a number >= {MIN_DISTANCE_FLOOR}: a smaller floor "
                  "lets stacked agents and ores overflow the float32 observations")
        for name in ("empty_quadrant_value", "work_threshold"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) \
                    or not math.isfinite(value):
                _fail(name, value, "expected a finite number")
        if not -1.0 <= self.work_threshold < 1.0:
            _fail("work_threshold", self.work_threshold, "expected a number in [-1, 1): actions lie in [-1, 1]")

        object.__setattr__(self, "ore_value_range", _check_range("ore_value_range", self.ore_value_range))
        for name in ("iron_radius_range", "calcite_radius_range", "obs_radius_range"):
            object.__setattr__(self, name, _check_range(name, getattr(self, name), strict_low=True))
        start = _check_range("start_region", self.start_region)
        if start[1] > self.map_size:
            _fail("start_region", self.start_region, f"expected 0 <= low <= high <= map_size={self.map_size}")
        object.__setattr__(self, "start_region", start)

        try:
            weights = tuple((float(a), float(b)) for a, b in self.utility_weights)
        except (TypeError, ValueError):
            weights = ()
        if len(weights) != N_CLASSES or not all(math.isfinite(w) for pair in weights for w in pair):
            _fail("utility_weights", self.utility_weights,
                  "expected 3 finite (iron, calcite) pairs: rover, excavator, refiner")
        object.__setattr__(self, "utility_weights", weights)

        for name in ("shared_radius", "presence_only", "phi1_value_weighted", "stage_aware_utility",
                     "randomize_layout", "allow_unreachable"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                _fail(name, getattr(self, name), "expected True or False")
        if self.reward_mode not in _REWARD_MODES:
            _fail("reward_mode", self.reward_mode, f"expected one of {_REWARD_MODES}")
        reason = _why_unreachable(comp, self.coupling)
        if reason and not self.allow_unreachable:
            _fail("composition", comp, reason)

    # -- derived --------------------------------------------------------------------------------------------
    @property
    def n_agents(self) -> int:
        """Team size ``S``."""
        return sum(self.composition)

    @property
    def n_ores(self) -> int:
        return self.n_iron + self.n_calcite

    @property
    def radius_ranges(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """Work-radius range per ore type (iron, calcite), after ``shared_radius``."""
        if self.shared_radius:
            return (4.0, 12.0), (4.0, 12.0)
        return self.iron_radius_range, self.calcite_radius_range

    def replace(self, **changes: Any) -> "MiningConfig":
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> "MiningConfig":
        unknown = set(values) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise ValueError(f"MiningConfig has no field(s) {sorted(unknown)}; "
                             f"allowed: {[f.name for f in dataclasses.fields(cls)]}")
        return cls(**values)


RUNGS: tuple[str, ...] = ("c1", "c2", "c3", "c4")
"""The ladder (spec 1.7a): ``c3`` and ``c4`` are the paper's settings, ``c1`` and ``c2`` easier rungs below them."""
WHOLE_MAP_SUFFIX = "-wholemap"
"""The whole-map sensing family's presets are the rungs' names with this suffix: ``c3-wholemap``."""
WHOLE_MAP_OBS_RADIUS = 150.0
"""The whole-map family's observation radius: more than the diagonal of the default map (``100 sqrt 2``, about
141.4), so that every agent senses every unrefined ore and every other agent. [A]"""

_RUNG_CONFIGS: dict[str, MiningConfig] = {
    "c1": MiningConfig(coupling=1, composition=(2, 2, 2), n_iron=4, n_calcite=4),
    "c2": MiningConfig(coupling=2, composition=(4, 3, 3), n_iron=6, n_calcite=6),
    "c3": MiningConfig(coupling=3, composition=(6, 5, 5)),
    "c4": MiningConfig(coupling=4, composition=(6, 6, 6)),
}
PRESETS: dict[str, MiningConfig] = {
    **_RUNG_CONFIGS,
    **{rung + WHOLE_MAP_SUFFIX: config.replace(obs_radius_range=(WHOLE_MAP_OBS_RADIUS, WHOLE_MAP_OBS_RADIUS))
       for rung, config in _RUNG_CONFIGS.items()},
}
"""Two task families over the same ladder of rungs.

The 10-14 radius family: the paper's two settings (spec 1.2), ``c3`` (fig. 3, 16 agents) and ``c4`` (fig. 4, 18
agents), and below them the ladder's easier rungs (spec 1.7a; ``python -m baselines.ladder``): ``c1`` (coupling 1,
6 agents, 4 + 4 ores) and ``c2`` (coupling 2, 10 agents, 6 + 6 ores), teams and ores scaled down with the coupling,
every other rule the paper presets' own. Every agent senses within a radius drawn from ``U(10, 14)``.

The whole-map sensing family (spec 1.7b): ``c1-wholemap`` to ``c4-wholemap``, each its rung with an observation
radius of :data:`WHOLE_MAP_OBS_RADIUS`, so that every agent senses the whole map; every other rule is the rung's.
A layout seed draws the same ores and starts in both families (the radii are the last draw of a layout)."""


def rung_of(preset: str) -> str:
    """The ladder rung of a preset of either family: ``rung_of("c3-wholemap") == "c3"``."""
    if preset not in PRESETS:
        raise ValueError(f"preset={preset!r} is unknown; allowed: {sorted(PRESETS)}")
    return preset.removesuffix(WHOLE_MAP_SUFFIX)


def make_config(preset: str = "c3", **overrides: Any) -> MiningConfig:
    """The config of a preset with some fields overridden: ``make_config("c4", presence_only=True)``."""
    if preset not in PRESETS:
        raise ValueError(f"preset={preset!r} is unknown; allowed: {sorted(PRESETS)}")
    return PRESETS[preset].replace(**overrides) if overrides else PRESETS[preset]


# -- layouts --------------------------------------------------------------------------------------------------
def _layout_fail(name: str, value: Any, allowed: str) -> None:
    raise ValueError(f"Layout.{name} is invalid ({value!r}): {allowed}")


@dataclass(frozen=True, eq=False)
class Layout:
    """An explicit world: where the ores are and what they are worth, who the agents are and where they start.

    Arrays are copied to float64 / int64 and made read-only. ``K`` ores, ``S`` agents (slots, in the order the
    agents are listed by the envs).
    """

    ore_positions: np.ndarray
    """``(K, 2)`` ore centres, inside ``[0, map_size]^2``."""
    ore_types: np.ndarray
    """``(K,)`` 0 iron, 1 calcite."""
    ore_values: np.ndarray
    """``(K,)`` ore values ``v_k >= 0``."""
    ore_radii: np.ndarray
    """``(K,)`` work radii ``r_k > 0``: an agent works an ore from within this distance of its centre."""
    agent_classes: np.ndarray
    """``(S,)`` 0 rover, 1 excavator, 2 refiner."""
    agent_starts: np.ndarray
    """``(S, 2)`` start positions, inside the map."""
    obs_radii: np.ndarray
    """``(S,)`` observation radii ``> 0``."""

    def __post_init__(self) -> None:
        def arr(name: str, dtype: type, ndim: int) -> np.ndarray:
            raw = getattr(self, name)
            try:
                a = np.array(raw, dtype=dtype)
            except (TypeError, ValueError):
                _layout_fail(name, raw, f"expected a numeric array of {ndim} dimension(s)")
            if a.ndim != ndim or (ndim == 2 and a.shape[1] != 2):
                _layout_fail(name, raw, f"expected shape {'(n, 2)' if ndim == 2 else '(n,)'}, got {a.shape}")
            if dtype is np.float64 and not np.all(np.isfinite(a)):
                _layout_fail(name, raw, "expected finite values")
            if dtype is np.int64 and not np.array_equal(a, np.asarray(raw, dtype=np.float64)):
                _layout_fail(name, raw, "expected integers")
            a.setflags(write=False)
            object.__setattr__(self, name, a)
            return a

        pos = arr("ore_positions", np.float64, 2)
        k = len(pos)
        if k < 1:
            _layout_fail("ore_positions", pos, "expected at least one ore")
        for name, dtype in (("ore_types", np.int64), ("ore_values", np.float64), ("ore_radii", np.float64)):
            a = arr(name, dtype, 1)
            if len(a) != k:
                _layout_fail(name, a, f"expected {k} entries, one per ore (ore_positions has {k})")
        if not np.isin(self.ore_types, (0, 1)).all():
            _layout_fail("ore_types", self.ore_types, "expected 0 (iron) or 1 (calcite)")
        if (self.ore_values < 0).any():
            _layout_fail("ore_values", self.ore_values, "expected values >= 0")
        if (self.ore_radii <= 0).any():
            _layout_fail("ore_radii", self.ore_radii, "expected radii > 0")

        classes = arr("agent_classes", np.int64, 1)
        s = len(classes)
        if s < 1:
            _layout_fail("agent_classes", classes, "expected at least one agent")
        if not np.isin(classes, (0, 1, 2)).all():
            _layout_fail("agent_classes", classes, "expected 0 (rover), 1 (excavator) or 2 (refiner)")
        starts = arr("agent_starts", np.float64, 2)
        radii = arr("obs_radii", np.float64, 1)
        if len(starts) != s:
            _layout_fail("agent_starts", starts, f"expected {s} rows, one per agent (agent_classes has {s})")
        if len(radii) != s:
            _layout_fail("obs_radii", radii, f"expected {s} entries, one per agent (agent_classes has {s})")
        if (radii <= 0).any():
            _layout_fail("obs_radii", radii, "expected radii > 0")

    def __setstate__(self, state: dict[str, Any]) -> None:
        # Unpickled arrays come back writable: keep a layout read-only after a round trip as well.
        for name, value in state.items():
            value = np.array(value)
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @property
    def n_ores(self) -> int:
        return len(self.ore_types)

    @property
    def n_agents(self) -> int:
        return len(self.agent_classes)

    @property
    def composition(self) -> tuple[int, int, int]:
        counts = np.bincount(self.agent_classes, minlength=N_CLASSES)
        return int(counts[0]), int(counts[1]), int(counts[2])

    def check_fits(self, config: MiningConfig) -> None:
        """Raise if the layout does not lie inside ``config``'s map."""
        for name in ("ore_positions", "agent_starts"):
            a = getattr(self, name)
            if (a < 0).any() or (a > config.map_size).any():
                _layout_fail(name, a, f"expected coordinates in [0, map_size={config.map_size}]")

    def check_reachable(self, config: MiningConfig) -> None:
        """Raise if a class of this layout's team is short of ``config.coupling`` (unless
        ``config.allow_unreachable``): such a team can never refine an ore."""
        reason = _why_unreachable(self.composition, config.coupling)
        if reason and not config.allow_unreachable:
            _layout_fail("agent_classes", f"composition {self.composition}", reason)

    def config_for(self, config: MiningConfig) -> MiningConfig:
        """``config`` with its composition and ore counts set to this layout's (the layout is the truth)."""
        self.check_fits(config)
        self.check_reachable(config)
        n_iron = int((self.ore_types == 0).sum())
        return config.replace(composition=self.composition, n_iron=n_iron, n_calcite=self.n_ores - n_iron)

    def to_dict(self) -> dict[str, list]:
        return {f.name: getattr(self, f.name).tolist() for f in dataclasses.fields(self)}

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> "Layout":
        names = [f.name for f in dataclasses.fields(cls)]
        missing, unknown = set(names) - set(values), set(values) - set(names)
        if missing or unknown:
            raise ValueError(f"Layout fields: missing {sorted(missing)}, unknown {sorted(unknown)}; "
                             f"expected {names}")
        return cls(**values)


def sample_layout(config: MiningConfig, rng: np.random.Generator) -> Layout:
    """Draw a layout from ``config`` with ``rng``.

    Agents are listed by class (rovers, then excavators, then refiners); iron ores come before calcite ones.
    The order of draws is part of the env's version: ore positions, values, radii, then agent starts and
    observation radii.
    """
    k, s = config.n_ores, config.n_agents
    types = np.repeat([0, 1], [config.n_iron, config.n_calcite])
    positions = rng.uniform(0.0, config.map_size, size=(k, 2))
    values = rng.uniform(*config.ore_value_range, size=k)
    (iron_lo, iron_hi), (cal_lo, cal_hi) = config.radius_ranges
    u = rng.uniform(size=k)
    radii = np.where(types == 0, iron_lo + (iron_hi - iron_lo) * u, cal_lo + (cal_hi - cal_lo) * u)
    classes = np.repeat(np.arange(N_CLASSES), config.composition)
    starts = rng.uniform(*config.start_region, size=(s, 2))
    obs_radii = rng.uniform(*config.obs_radius_range, size=s)
    return Layout(positions, types, values, radii, classes, starts, obs_radii)


def layout_for_seed(config: MiningConfig) -> Layout:
    """The fixed layout of ``config.layout_seed`` (used when ``randomize_layout`` is off)."""
    return sample_layout(config, np.random.default_rng(config.layout_seed))


# -- objectives -----------------------------------------------------------------------------------------------
def team_fitness(refined: np.ndarray, layout: Layout, config: MiningConfig) -> np.ndarray:
    """``Phi = (phi_0, phi_1)`` (eq. 8, spec 1.6) for a boolean ``(K,)`` mask of refined ores."""
    refined = np.asarray(refined, dtype=bool)
    iron, calcite = layout.ore_types == 0, layout.ore_types == 1
    phi0 = float(layout.ore_values[refined & iron].sum())
    n = int((refined & calcite).sum())
    scale = float(layout.ore_values[refined & calcite].sum()) if config.phi1_value_weighted else float(n)
    return np.array([phi0, scale * math.exp(-n / config.psi)], dtype=np.float64)


def fitness_bounds(layout: Layout, config: MiningConfig) -> np.ndarray:
    """The largest ``(phi_0, phi_1)`` a team can reach on ``layout``: the normalisers of spec 1.6.

    ``phi_0``: all iron refined. ``phi_1``: the best number ``n`` of refined calcite ores (with
    ``phi1_value_weighted``, the ``n`` most valuable ones). A bound of 0 (no ore of that type, or zero values)
    is returned as 0; :func:`normalise_fitness` then reads that objective as 0.
    """
    iron_total = float(layout.ore_values[layout.ore_types == 0].sum())
    calcite_values = np.sort(layout.ore_values[layout.ore_types == 1])[::-1]
    n = np.arange(len(calcite_values) + 1)
    scale = np.concatenate([[0.0], np.cumsum(calcite_values)]) if config.phi1_value_weighted else n
    return np.array([iron_total, float(np.max(scale * np.exp(-n / config.psi)))], dtype=np.float64)


def normalise_fitness(phi: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    """``Phi / bounds``, objective-wise, with 0 where a bound is 0. Works on ``(..., 2)`` arrays."""
    phi = np.asarray(phi, dtype=np.float64)
    bounds = np.asarray(bounds, dtype=np.float64)
    safe = np.where(bounds > 0, bounds, 1.0)
    return np.where(bounds > 0, phi / safe, 0.0)


def agent_names(agent_classes: np.ndarray) -> list[str]:
    """``rover_0, rover_1, ..., excavator_0, ...``: each agent named by its class and its index within it."""
    counts = [0] * N_CLASSES
    names = []
    for c in np.asarray(agent_classes):
        names.append(f"{CLASS_NAMES[c]}_{counts[c]}")
        counts[c] += 1
    return names
