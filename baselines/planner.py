"""The ceiling of a task: a centralised, fully informed convoy planner (spec 4.4).

The planner knows the layout and plans every agent's actions in advance; the plan is then replayed in the real
rules (:class:`~mining_env.engine.BatchedMiningEngine`, float64), so the refined fraction it reports is what the
rules give, not what its model predicts. It is the row a learner's refined fraction is read against.

How it plans:

* **Travel is Chebyshev in whole steps.** A move is clipped per axis, so going from ``p`` to ``q`` at full speed
  takes ``ceil(max(|dx|, |dy|) / max_speed)`` steps (:func:`travel_steps`); heading straight for ``q`` with
  ``clip((q - p) / max_speed, -1, 1)`` takes exactly that many.
* **A pipelined convoy.** All classes of a convoy follow one list of waypoints, each inside the disk of the ore
  (or ores) it serves: the rovers stand on waypoint ``i`` at step ``a_i``, the excavators at ``a_i + 1``, the
  refiners at ``a_i + 2``, every agent always working. An ore then costs no dwell beyond passing through its
  disk, and it is refined at ``a_i + 2``. ``a_1`` is the formation time: when the ``coupling``-th fastest agent of
  each class can be there; then ``a_{i+1} = a_i + steps(w_i, w_{i+1})``. Agents slower than the
  ``coupling``-th chase their class's current waypoint and join when they can.
* **Waypoints by dynamic programming.** Each ore has candidate points in its disk (its centre, rings, the points
  nearest to every other ore and to the starts, the corners and middle of every lens it shares with an
  overlapping ore), all ``WAYPOINT_MARGIN`` inside its radius, since this package counts an agent in an ore iff
  ``|p - o_k| <= r_k``. A point inside several disks is a candidate of each of them, so consecutive overlapping
  ores can be served from one point in the same step. For a given ore order, a DP over consecutive ores' candidates
  gives every ore its earliest rover arrival exactly.
* **Ore order by simulated annealing** (2-opt reversals, relocations and swaps, a few restarts), scored by that
  DP: ores refined by step ``T``, then the arrival at the first ore missed (or the last one, when none is).
* **Several convoys** where the coupling leaves room (``floor(n_class / coupling) >= 2`` for every class, as at
  coupling 1): each class is dealt into contiguous groups by its agents' bearing from the starts' centre, the
  ore sequence carries separators between the convoys' tours, and the number of convoys that does best is kept.

    actions = plan(config, layout, seed=0).actions     # (T, S, 3), float64
    planner_score(config, layout, seed=0)              # refined fraction in the real rules
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import torch

from mining_env.config import ACT_DIM, N_CLASSES, Layout, MiningConfig
from mining_env.engine import BatchedMiningEngine, Rollout, rollout

WAYPOINT_MARGIN = 1e-6
"""Waypoints lie this far inside an ore's radius: float rounding of the positions (about 1e-13) never leaves it."""
BOUNDARY_POINTS = 32
"""Candidate points on each ore's (shrunk) boundary."""
INNER_POINTS = 12
"""Candidate points on a ring at 0.6 of each ore's radius."""
STEP_TOLERANCE = 1e-9
"""``ceil(d / speed - this)``: a distance a hair over a whole number of steps is reached within the margin."""


def travel_steps(origins: np.ndarray, targets: np.ndarray, speed: float) -> np.ndarray:
    """``(n, m)`` whole steps to go from each origin to each target at full speed (Chebyshev distance)."""
    chebyshev = np.abs(origins[:, None, :] - targets[None, :, :]).max(axis=-1)
    return np.ceil(chebyshev / speed - STEP_TOLERANCE).clip(min=0).astype(np.int64)


def candidate_points(layout: Layout, config: MiningConfig) -> tuple[np.ndarray, np.ndarray]:
    """Candidate waypoints ``(P, 2)`` inside the map, and ``(P, K)`` which ores' disks hold each one."""
    centres, radii = np.asarray(layout.ore_positions), np.asarray(layout.ore_radii) - WAYPOINT_MARGIN
    start_centre = np.asarray(layout.agent_starts).mean(axis=0)
    points = []
    for k, (centre, radius) in enumerate(zip(centres, radii)):
        for count, fraction in ((BOUNDARY_POINTS, 1.0), (INNER_POINTS, 0.6)):
            angle = 2 * np.pi * np.arange(count) / count
            points.append(centre + fraction * radius * np.stack([np.cos(angle), np.sin(angle)], axis=1))
        towards = np.vstack([np.delete(centres, k, axis=0), start_centre]) - centre
        length = np.linalg.norm(towards, axis=1, keepdims=True)
        points.append(centre + radius * towards / np.where(length > 0, length, 1.0))
        points.append(centre[None])
        for j in range(k + 1, len(centres)):
            points.append(_lens_points(centre, radius, centres[j], radii[j]))
    points = np.clip(np.vstack(points), 0.0, config.map_size)
    inside = np.linalg.norm(points[:, None] - centres[None], axis=-1) <= radii[None] + WAYPOINT_MARGIN / 2
    keep = inside.any(axis=1)
    points, index = np.unique(points[keep], axis=0, return_index=True)
    return points, inside[keep][index]


def _lens_points(c1: np.ndarray, r1: float, c2: np.ndarray, r2: float) -> np.ndarray:
    """The two corners and the middle of the lens where two disks overlap (none if they do not)."""
    gap = float(np.linalg.norm(c2 - c1))
    if gap >= r1 + r2 or gap == 0.0:
        return np.empty((0, 2))
    u = (c2 - c1) / gap
    middle = (c1 + u * r1 + c2 - u * r2) / 2
    along = (gap ** 2 + r1 ** 2 - r2 ** 2) / (2 * gap)  # circle intersection, from c1 along u
    if abs(along) >= r1:  # one disk inside the other: no corners
        return middle[None]
    foot, half = c1 + along * u, math.sqrt(r1 ** 2 - along ** 2)
    normal = np.array([-u[1], u[0]])
    # The exact corners lie on both boundaries; pull them to the lens's middle so that float rounding keeps them in.
    corners = [foot + half * normal, foot - half * normal]
    return np.array([corner + 1e-3 * (middle - corner) for corner in corners] + [middle])


def convoy_members(layout: Layout, n_convoys: int) -> list[np.ndarray]:
    """Agent slots of each of ``n_convoys`` convoys: each class dealt into contiguous groups by bearing from the
    starts' centre (so a convoy starts on one side); with ``n_convoys <= max_convoys`` every group is at least
    ``coupling`` strong."""
    starts, classes = np.asarray(layout.agent_starts), np.asarray(layout.agent_classes)
    offset = starts - starts.mean(axis=0)
    bearing = np.arctan2(offset[:, 1], offset[:, 0])
    groups: list[list[int]] = [[] for _ in range(n_convoys)]
    for cls in range(N_CLASSES):
        slots = np.flatnonzero(classes == cls)
        for g, part in enumerate(np.array_split(slots[np.argsort(bearing[slots], kind="stable")], n_convoys)):
            groups[g] += part.tolist()
    return [np.array(sorted(g), dtype=np.int64) for g in groups]


def max_convoys(layout: Layout, coupling: int) -> int:
    """How many convoys of ``coupling`` agents per class the team holds (0: no ore can be refined)."""
    return min(count // coupling for count in layout.composition)


@dataclasses.dataclass(frozen=True)
class ConvoyTour:
    """One convoy's plan: who, which ores in which order, where the rovers stand and when."""

    members: np.ndarray
    """Agent slots of the convoy."""
    ores: np.ndarray
    """``(m,)`` the ores of its tour, in order (only those it can refine by step ``T``)."""
    waypoints: np.ndarray
    """``(m, 2)`` where the convoy serves each of them."""
    rover_steps: np.ndarray
    """``(m,)`` the step at which the rovers stand on each waypoint (excavators one later, refiners two)."""


@dataclasses.dataclass(frozen=True)
class Plan:
    """What :func:`plan` returns."""

    actions: np.ndarray
    """``(T, S, 3)`` float64 actions of every agent at every step."""
    tours: tuple[ConvoyTour, ...]
    """The convoys' tours."""
    predicted_refined: int
    """Ores the travel model says the plan refines; the replay (:func:`replay`) is the truth."""


class _TourModel:
    """The exact integer-step model of convoy tours on one layout: the DP over waypoints and its score."""

    def __init__(self, config: MiningConfig, layout: Layout, convoys: list[np.ndarray]):
        self.config, self.layout, self.convoys = config, layout, convoys
        self.points, inside = candidate_points(layout, config)
        self.candidates = [np.flatnonzero(inside[:, k]) for k in range(layout.n_ores)]
        hop = travel_steps(self.points, self.points, config.max_speed)
        self.hops = [[hop[np.ix_(a, b)] for b in self.candidates] for a in self.candidates]
        starts, classes = np.asarray(layout.agent_starts), np.asarray(layout.agent_classes)
        self.formation = []  # per convoy, per ore: rover step at each candidate if the tour starts there
        for members in convoys:
            from_start = np.maximum(travel_steps(starts[members], self.points, config.max_speed), 1)
            rover_step = np.zeros(len(self.points), dtype=np.int64)
            for cls in range(N_CLASSES):
                steps = np.sort(from_start[classes[members] == cls], axis=0)[config.coupling - 1]
                rover_step = np.maximum(rover_step, steps - cls)
            self.formation.append([rover_step[c] for c in self.candidates])
        self.last_step = config.max_steps - (N_CLASSES - 1)  # rovers by then, or the refiners come too late

    def arrivals(self, convoy: int, ores: list[int]) -> list[int]:
        """Earliest rover step at each ore of the tour, up to and including the first that is too late."""
        best = self.formation[convoy][ores[0]]
        out = [int(best.min())]
        for prev, nxt in zip(ores, ores[1:]):
            if out[-1] > self.last_step:
                break
            best = (best[:, None] + self.hops[prev][nxt]).min(axis=0)
            out.append(int(best.min()))
        return out

    def energy(self, tours: list[list[int]]) -> float:
        """``2T`` per ore not refined, plus each convoy's step at its first ore too late (or its last ore)."""
        missed, time = self.layout.n_ores, 0
        for convoy, ores in enumerate(tours):
            if ores:
                steps = self.arrivals(convoy, ores)
                made = sum(s <= self.last_step for s in steps)
                missed -= made
                time += steps[min(made, len(steps) - 1)]
        return 2 * self.config.max_steps * missed + time

    def tour(self, convoy: int, ores: list[int]) -> ConvoyTour:
        """The tour cut to the ores it refines, with the waypoints of the DP's fastest path to its last one."""
        made = sum(s <= self.last_step for s in self.arrivals(convoy, ores)) if ores else 0
        ores = ores[:made]
        if not ores:
            empty = np.empty(0, dtype=np.int64)
            return ConvoyTour(self.convoys[convoy], empty, np.empty((0, 2)), empty)
        best, back = self.formation[convoy][ores[0]], []
        for prev, nxt in zip(ores, ores[1:]):
            total = best[:, None] + self.hops[prev][nxt]
            back.append(total.argmin(axis=0))
            best = total.min(axis=0)
        choice = [int(best.argmin())]
        for pointers in reversed(back):
            choice.append(int(pointers[choice[-1]]))
        choice.reverse()
        steps = [int(self.formation[convoy][ores[0]][choice[0]])]
        for i in range(1, made):
            steps.append(steps[-1] + int(self.hops[ores[i - 1]][ores[i]][choice[i - 1], choice[i]]))
        waypoints = np.array([self.points[self.candidates[k][c]] for k, c in zip(ores, choice)])
        return ConvoyTour(self.convoys[convoy], np.array(ores), waypoints, np.array(steps))


def _split(sequence: list[int], n_ores: int) -> list[list[int]]:
    """A sequence of ores with separators (values ``>= n_ores``) as one ore list per convoy."""
    tours: list[list[int]] = [[]]
    for item in sequence:
        if item >= n_ores:
            tours.append([])
        else:
            tours[-1].append(item)
    return tours


def _anneal(model: _TourModel, rng: np.random.Generator, iterations: int, restarts: int) -> list[list[int]]:
    """Simulated annealing over the ore sequence (with convoy separators); the lowest-energy tours found."""
    n_ores, n_items = model.layout.n_ores, model.layout.n_ores + len(model.convoys) - 1
    temperatures = np.geomspace(3.0, 0.05, iterations) if n_items >= 2 else []  # one item: nothing to reorder
    best_energy, best = math.inf, []
    for restart in range(restarts):
        sequence = _nearest_first(model) if restart == 0 else rng.permutation(n_items).tolist()
        energy = model.energy(_split(sequence, n_ores))
        if energy < best_energy:
            best_energy, best = energy, _split(sequence, n_ores)
        for temperature in temperatures:
            i, j = sorted(rng.choice(n_items, size=2, replace=False).tolist())
            move = rng.integers(3)
            if move == 0:
                trial = sequence[:i] + sequence[i:j + 1][::-1] + sequence[j + 1:]
            elif move == 1:
                trial = sequence[:i] + sequence[i + 1:j + 1] + [sequence[i]] + sequence[j + 1:]
            else:
                trial = sequence.copy()
                trial[i], trial[j] = trial[j], trial[i]
            trial_energy = model.energy(_split(trial, n_ores))
            if trial_energy <= energy or rng.random() < math.exp((energy - trial_energy) / temperature):
                sequence, energy = trial, trial_energy
                if energy < best_energy:
                    best_energy, best = energy, _split(sequence, n_ores)
    return best


def _nearest_first(model: _TourModel) -> list[int]:
    """Ores in nearest-neighbour order (Chebyshev steps between centres) from the starts' centre, with the convoy
    separators spread evenly through it."""
    centres = np.asarray(model.layout.ore_positions)
    steps = travel_steps(centres, centres, model.config.max_speed)
    here = int(travel_steps(np.asarray(model.layout.agent_starts).mean(axis=0)[None], centres,
                            model.config.max_speed)[0].argmin())
    order, left = [here], set(range(len(centres))) - {here}
    while left:
        here = min(left, key=lambda k: (steps[here, k], k))
        order.append(here)
        left.remove(here)
    n_convoys = len(model.convoys)
    for g in range(n_convoys - 1, 0, -1):
        order.insert(g * len(order) // n_convoys, len(centres) + g - 1)
    return order


def _actions(config: MiningConfig, layout: Layout, tours: tuple[ConvoyTour, ...]) -> np.ndarray:
    """Every agent heads at full speed for its class's current waypoint and always works: the rovers' waypoint
    ``i`` is current until step ``a_i``, the excavators' until ``a_i + 1``, the refiners' until ``a_i + 2``.
    Positions are followed with the engine's own arithmetic, so the replay sees exactly these moves."""
    classes = np.asarray(layout.agent_classes)
    positions = np.array(layout.agent_starts, dtype=np.float64)
    actions = np.zeros((config.max_steps, layout.n_agents, ACT_DIM))
    actions[..., 2] = 1.0
    for step in range(1, config.max_steps + 1):
        for tour in tours:
            for agent in tour.members:
                due = tour.rover_steps + classes[agent]
                current = np.flatnonzero(due >= step)
                if len(current):
                    move = (tour.waypoints[current[0]] - positions[agent]) / config.max_speed
                    actions[step - 1, agent, :2] = np.clip(move, -1.0, 1.0)
        positions = np.clip(positions + actions[step - 1, :, :2] * config.max_speed, 0.0, config.map_size)
    return actions


def plan(config: MiningConfig, layout: Layout, seed: int = 0, iterations: int = 4000, restarts: int = 3) -> Plan:
    """Plan every agent's actions on ``layout`` (``config``'s rules; the layout sets composition and ores).

    Deterministic for a given ``seed``. Every number of convoys from 1 to :func:`max_convoys` is annealed
    (``restarts`` runs of ``iterations`` moves each), and the one the model scores best is kept."""
    config = layout.config_for(config)
    rng = np.random.default_rng(seed)
    best_energy, best_tours, predicted = math.inf, (), 0
    for n_convoys in range(1, max_convoys(layout, config.coupling) + 1):
        model = _TourModel(config, layout, convoy_members(layout, n_convoys))
        tours = _anneal(model, rng, iterations, restarts)
        energy = model.energy(tours)
        if energy < best_energy:
            best_energy = energy
            best_tours = tuple(model.tour(g, ores) for g, ores in enumerate(tours))
            predicted = sum(len(t.ores) for t in best_tours)
    return Plan(_actions(config, layout, best_tours), best_tours, predicted)


def replay(config: MiningConfig, layout: Layout, actions: np.ndarray) -> Rollout:
    """Play ``(T, S, 3)`` actions from reset in the real rules (the engine, float64; one episode)."""
    config = layout.config_for(config)
    engine = BatchedMiningEngine(config, layout, dtype=torch.float64)
    steps = iter(torch.as_tensor(actions, dtype=torch.float64)[:, None])
    return rollout(engine, lambda obs: next(steps))


def planner_score(config: MiningConfig, layout: Layout, seed: int = 0, **plan_options) -> float:
    """The refined fraction of the plan, replayed in the real rules."""
    result = replay(config, layout, plan(config, layout, seed, **plan_options).actions)
    return float(result.refined_fraction[0])
