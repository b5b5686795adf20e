"""Teams, and team sampling from the composition distribution ``mu`` (alg. 2, lines 6 and 13; spec 3).

A population of ``M`` teams of ``S`` agents is two ``(M, S)`` integer arrays: the policy id in each slot (ids of a
:class:`moiim.registry.PolicyRegistry`) and the class of each slot. One policy may sit in several slots and
several teams; it is the same policy (same id, same weights) everywhere.

Slots are kept ordered by class (rovers, then excavators, then refiners), the order in which the environments
list their agents (``mining_env.config.sample_layout``, ``agent_names``), so slot ``s`` of a team is agent ``s``
of its episode.

Random draws use a ``numpy.random.Generator`` (the convention of every bookkeeping module of ``moiim``: its
state is a plain dict that a checkpoint can hold).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from mining_env.config import N_CLASSES


@dataclass(frozen=True, eq=False)
class Teams:
    """``M`` teams of ``S`` slots: ``ids[m, s]`` is the policy in slot ``s`` of team ``m``, ``classes[m, s]`` its
    class. Arrays are copied to int64, made read-only, and each row is sorted by class."""

    ids: np.ndarray
    classes: np.ndarray

    def __post_init__(self) -> None:
        ids = np.array(self.ids, dtype=np.int64)
        classes = np.array(self.classes, dtype=np.int64)
        if ids.ndim != 2 or ids.shape[1] < 1:
            raise ValueError(f"Teams.ids has shape {ids.shape}; expected (M, S) with S >= 1")
        if classes.shape != ids.shape:
            raise ValueError(f"Teams.classes has shape {classes.shape}; expected {ids.shape}, one class per slot")
        if (ids < 0).any():
            raise ValueError(f"Teams.ids holds negative ids {np.unique(ids[ids < 0]).tolist()}; ids are >= 0")
        if ((classes < 0) | (classes >= N_CLASSES)).any():
            raise ValueError(f"Teams.classes holds {np.unique(classes).tolist()}; allowed: 0..{N_CLASSES - 1}")
        if (np.diff(classes, axis=1) < 0).any():
            raise ValueError("Teams.classes must be sorted by class within each team (rovers, excavators, "
                             "refiners), the environments' agent order; use Teams.from_unsorted")
        for a in (ids, classes):
            a.setflags(write=False)
        object.__setattr__(self, "ids", ids)
        object.__setattr__(self, "classes", classes)

    @classmethod
    def from_unsorted(cls, ids: np.ndarray, classes: np.ndarray) -> "Teams":
        """Teams whose slots are given in any order: each row is reordered by class (stable)."""
        ids, classes = np.asarray(ids, dtype=np.int64), np.asarray(classes, dtype=np.int64)
        order = np.argsort(classes, axis=-1, kind="stable")
        return cls(np.take_along_axis(ids, order, -1), np.take_along_axis(classes, order, -1))

    @classmethod
    def concatenate(cls, parts: Sequence["Teams"]) -> "Teams":
        """The teams of ``parts``, in order, as one population."""
        return cls(np.concatenate([p.ids for p in parts]), np.concatenate([p.classes for p in parts]))

    def __len__(self) -> int:
        return self.ids.shape[0]

    @property
    def team_size(self) -> int:
        """``S``."""
        return self.ids.shape[1]

    def __getitem__(self, index) -> "Teams":
        """A sub-population (``teams[:e]``, ``teams[[3, 1]]``); an integer index gives a population of one."""
        if isinstance(index, (int, np.integer)):
            index = [index]
        return Teams(self.ids[index], self.classes[index])

    def composition(self) -> np.ndarray:
        """``(M, 3)`` agents per class in each team."""
        return np.stack([(self.classes == c).sum(axis=1) for c in range(N_CLASSES)], axis=1)

    def policies_of_class(self, cls: int) -> np.ndarray:
        """The distinct ids of the class-``cls`` policies playing in these teams, ascending."""
        return np.unique(self.ids[self.classes == cls])


def _check_mu(mu: np.ndarray) -> np.ndarray:
    mu = np.asarray(mu, dtype=np.float64)
    if mu.shape != (N_CLASSES,) or not np.all(np.isfinite(mu)) or (mu < 0).any() or abs(mu.sum() - 1) > 1e-6:
        raise ValueError(f"mu={mu!r} is invalid: expected {N_CLASSES} non-negative probabilities summing to 1")
    return mu / mu.sum()


def sample_teams(n_teams: int, team_size: int, mu: np.ndarray, pools: Sequence[np.ndarray],
                 rng: np.random.Generator, shared: bool = False, classes: np.ndarray | None = None) -> Teams:
    """``n_teams`` teams of ``team_size`` slots: each slot draws its class from ``Categorical(mu)``, then a policy
    of that class uniformly from ``pools[class]`` (spec 3, alg. 2 lines 6 and 13).

    ``classes`` (``team_size`` class indices) gives every team that composition instead, and no class is drawn
    (``TrainConfig.composition="preset"``); a class it names must have a policy.

    ``shared=True`` draws one policy per class per team instead, and every slot of that class in the team plays
    it (parameter sharing within a class, as MARL commonly does between agents of one type).

    ``pools[c]`` holds the candidate ids of class ``c`` (duplicates count as extra weight). A class whose pool is
    empty cannot be drawn: ``mu`` is conditioned on the classes with a non-empty pool (renormalised over them);
    if none of the classes with ``mu > 0`` has a policy, this raises ``ValueError``.
    """
    if isinstance(n_teams, bool) or not isinstance(n_teams, (int, np.integer)) or n_teams < 0:
        raise ValueError(f"n_teams={n_teams!r} is invalid: expected an integer >= 0")
    if isinstance(team_size, bool) or not isinstance(team_size, (int, np.integer)) or team_size < 1:
        raise ValueError(f"team_size={team_size!r} is invalid: expected an integer >= 1")
    mu = _check_mu(mu)
    if len(pools) != N_CLASSES:
        raise ValueError(f"pools has {len(pools)} entries; expected {N_CLASSES}, one id array per class")
    pools = [np.asarray(p, dtype=np.int64).reshape(-1) for p in pools]
    available = mu * np.array([len(p) > 0 for p in pools])
    if available.sum() == 0:
        raise ValueError(f"no class with mu > 0 has a policy to draw: pool sizes {[len(p) for p in pools]}, "
                         f"mu={mu.tolist()}")
    if classes is None:
        classes = rng.choice(N_CLASSES, size=(n_teams, team_size), p=available / available.sum())
    else:
        layout = np.asarray(classes, dtype=np.int64)
        if layout.shape != (team_size,) or not np.isin(layout, np.flatnonzero([len(p) for p in pools])).all():
            raise ValueError(f"classes={layout.tolist()} is invalid: expected {team_size} class indices whose "
                             f"pools hold a policy (pool sizes {[len(p) for p in pools]})")
        classes = np.broadcast_to(layout, (n_teams, team_size)).copy()
    ids = np.empty_like(classes)
    for c, pool in enumerate(pools):
        slots = classes == c
        n = int(slots.sum())
        if n and shared:
            per_team = pool[rng.integers(len(pool), size=n_teams)]
            ids[slots] = np.broadcast_to(per_team[:, None], classes.shape)[slots]
        elif n:
            ids[slots] = pool[rng.integers(len(pool), size=n)]
    return Teams.from_unsorted(ids, classes)
