"""The front of a run's teams: non-dominated normalised ``Phi``, its hypervolume, and a metrics row's team columns.

Every objective-space function takes *normalised* team fitnesses (``mining_env.config.normalise_fitness``), which
are maximised and lie in ``[0, 1]^2``. Non-dominated filtering and hypervolume come from moocore.
"""

from __future__ import annotations

from typing import Any

import moocore
import numpy as np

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
