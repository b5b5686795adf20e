"""The front of a run's teams: non-dominated normalised ``Phi``, its hypervolume, and a metrics row's team columns.

Every objective-space function takes *normalised* team fitnesses (``mining_env.config.normalise_fitness``), which
are maximised and lie in ``[0, 1]^2``. Non-dominated filtering and hypervolume come from moocore.
"""

from __future__ import annotations

from typing import Any

import moocore
import numpy as np
import torch

from moiim.run.directory import front_outputs

HV_REFERENCE = (-0.1, -0.1)
"""Reference point of the hypervolume of normalised Phi (spec 5) [A]: 10 % beyond the worst value of each
objective, so that a front on an axis (teams that refine one ore type only) is not scored 0 like an empty set;
a front at ``(0, 0)`` scores 0.01."""


def check_points(points: np.ndarray) -> np.ndarray:
    """``points`` as a finite float64 ``(n, 2)`` array of normalised team fitnesses (``ValueError`` otherwise)."""
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or (len(points) and points.shape[1] != 2):
        raise ValueError(f"points has shape {points.shape}; expected (n, 2) normalised team fitnesses")
    if not np.all(np.isfinite(points)):
        raise ValueError("points must be finite")
    return points


def pareto_front(points: np.ndarray) -> np.ndarray:
    """The non-dominated points (maximisation), duplicates removed, sorted by the first objective."""
    points = check_points(points)
    if len(points) == 0:
        return points.reshape(0, 2)
    front = np.unique(moocore.filter_dominated(points, maximise=True), axis=0)
    return front[np.argsort(front[:, 0], kind="stable")]


def hypervolume(points: np.ndarray, reference: tuple[float, float] = HV_REFERENCE) -> float:
    """Area dominated by ``points`` and dominating ``reference`` (maximisation). Points that do not strictly
    dominate the reference contribute nothing; an empty set has hypervolume 0."""
    points = check_points(points)
    ref = np.asarray(reference, dtype=np.float64)
    points = points[np.all(points > ref, axis=1)]
    if len(points) == 0:
        return 0.0
    return float(moocore.hypervolume(points, ref=ref, maximise=True))


def front_indices(phi_normalised: np.ndarray) -> np.ndarray:
    """One index per distinct non-dominated point of ``phi_normalised`` (the first team with it), in the order of
    :func:`pareto_front` (by the first objective): the teams of a run's ``pareto_front.csv``."""
    phi_normalised = np.asarray(phi_normalised, dtype=np.float64)
    return np.array([int(np.flatnonzero((phi_normalised == point).all(axis=1))[0])
                     for point in pareto_front(phi_normalised)], dtype=np.int64)


def team_metrics(phi_normalised: np.ndarray, refined_fraction: np.ndarray) -> dict[str, Any]:
    """The team columns of a metrics row, over one set of teams: the best and mean refined fraction, the
    hypervolume of their front, the best of each normalised objective, and the front's size."""
    phi_normalised = np.asarray(phi_normalised, dtype=np.float64)
    return {"best_refined_fraction": float(np.max(refined_fraction)),
            "mean_refined_fraction": float(np.mean(refined_fraction)),
            "hypervolume": hypervolume(phi_normalised),
            "best_phi0_normalised": float(phi_normalised[:, 0].max()),
            "best_phi1_normalised": float(phi_normalised[:, 1].max()),
            "front_size": len(pareto_front(phi_normalised))}


class RunningFront:
    """The non-dominated teams of every team a learner has played so far (one per distinct point, by the first
    objective), with their weights, and its best team so far: the front and best team of a learner that keeps no
    population of its own (random search, MRL's island teams, the deep MARL rows' deterministic teams)."""

    def __init__(self, team_size: int, dim: int):
        self.team = np.empty(0, dtype=np.int64)
        """Each front team's number in the order of play."""
        self.phi, self.phi_normalised = np.empty((0, 2)), np.empty((0, 2))
        self.refined_fraction = np.empty(0)
        self.vectors = torch.empty(0, team_size, dim)
        self.played = 0
        self.best = np.zeros(3)
        """The best refined fraction, ``phi0_norm`` and ``phi1_norm`` of any team so far (each its own team's)."""
        self.best_team = torch.empty(0, team_size, dim)
        """``(1, S, D)``: the first team to reach ``best[0]``."""

    def add(self, phi: np.ndarray, phi_normalised: np.ndarray, refined_fraction: np.ndarray,
            vectors: torch.Tensor) -> None:
        """Teams just played, ``vectors (n, S, D)``."""
        top = int(np.argmax(refined_fraction))
        if refined_fraction[top] > self.best[0] or not len(self.best_team):
            self.best_team = vectors[top:top + 1].clone()
        self.best = np.maximum(self.best, [refined_fraction.max(), *np.asarray(phi_normalised).max(axis=0)])
        team = np.concatenate([self.team, np.arange(self.played, self.played + len(phi))])
        merged = (np.vstack([self.phi, phi]), np.vstack([self.phi_normalised, phi_normalised]),
                  np.concatenate([self.refined_fraction, refined_fraction]), torch.cat([self.vectors, vectors]))
        keep = front_indices(merged[1])
        self.team = team[keep]
        self.phi, self.phi_normalised, self.refined_fraction, self.vectors = (value[keep] for value in merged)
        self.played += len(phi)

    def team_metrics(self, mean_refined_fraction: float) -> dict[str, Any]:
        """The team columns of a metrics row (:func:`team_metrics`'s) over every team so far, the mean refined
        fraction given (a learner's own: its last batch's, say)."""
        return {"best_refined_fraction": float(self.best[0]), "mean_refined_fraction": float(mean_refined_fraction),
                "hypervolume": hypervolume(self.phi_normalised), "best_phi0_normalised": float(self.best[1]),
                "best_phi1_normalised": float(self.best[2]), "front_size": len(self.phi)}

    def outputs(self, classes: np.ndarray, best_team: torch.Tensor | None = None) -> tuple[Any, dict]:
        """``pareto_front.csv`` and ``pareto_teams.pt`` (``moiim.run.directory.front_outputs``) of a learner whose
        teams all have the slot ``classes (S,)``; its best team ``best_team (S, D)`` where the learner reports its
        own (MRL: its best island's team of the last report), else the best team so far."""
        best = self.best_team[0] if best_team is None else best_team
        return front_outputs(self.phi, self.phi_normalised, self.refined_fraction, np.tile(classes, (len(self.phi), 1)),
                             self.vectors, (classes, best), teams=self.team)

    def state_dict(self) -> dict[str, Any]:
        return {"team": torch.from_numpy(self.team.copy()), "phi": torch.from_numpy(self.phi.copy()),
                "phi_normalised": torch.from_numpy(self.phi_normalised.copy()),
                "refined_fraction": torch.from_numpy(self.refined_fraction.copy()), "vectors": self.vectors.clone(),
                "played": self.played, "best": torch.from_numpy(self.best.copy()), "best_team": self.best_team.clone()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        for name in ("team", "phi", "phi_normalised", "refined_fraction", "best"):
            setattr(self, name, state[name].numpy().copy())
        self.vectors, self.best_team = state["vectors"].clone(), state["best_team"].clone()
        self.played = state["played"]
