"""The metrics of the leaderboard (spec 5, paper section 4.2.3) beside the front and hypervolume every run reports
(``moiim.run.fronts``).

All objective-space metrics take *normalised* team fitnesses (``mining_env.config.normalise_fitness``), which
are maximised and lie in ``[0, 1]^2``.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from moiim.run.fronts import check_points, pareto_front


def cardinality(points: np.ndarray) -> int:
    """Number of distinct non-dominated points."""
    return len(pareto_front(points))


def expected_utility(points: np.ndarray, n_weights: int = 101) -> float:
    """Mean, over ``n_weights`` evenly spaced weights ``(w, 1 - w)``, of the best linear utility on the set
    (the expected utility metric of Zintgraf et al. 2015). An empty set scores 0."""
    points = check_points(points)
    if n_weights < 2:
        raise ValueError(f"n_weights={n_weights!r} is invalid: expected an integer >= 2")
    if len(points) == 0:
        return 0.0
    w = np.linspace(0.0, 1.0, n_weights)
    weights = np.stack([w, 1.0 - w], axis=1)
    return float((weights @ points.T).max(axis=1).mean())


def expected_action_variance(actions: np.ndarray) -> float:
    """Behavioural diversity of a set of policies (McKee et al. 2022, spec 5 [A]).

    ``actions`` is ``(P, N, A)``: the actions of ``P`` compared policies on the same ``N`` sampled states. The
    variance across policies of each action dimension, summed over dimensions, averaged over states.
    """
    actions = np.asarray(actions, dtype=np.float64)
    if actions.ndim != 3 or actions.shape[0] < 2:
        raise ValueError(f"actions has shape {actions.shape}; expected (P >= 2 policies, N states, A dims)")
    return float(actions.var(axis=0).sum(axis=-1).mean())


def bootstrap_ci(values: np.ndarray, confidence: float = 0.95, n_resamples: int = 10_000,
                 seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over seeds (axis 0) and its percentile-bootstrap confidence interval, element-wise.

    ``values`` is ``(n_seeds, ...)``, e.g. a learning curve per seed. Returns ``(mean, low, high)``. With one
    seed the interval is the value itself.
    """
    values = np.asarray(values, dtype=np.float64)
    if values.ndim < 1 or len(values) < 1:
        raise ValueError(f"values has shape {values.shape}; expected (n_seeds >= 1, ...)")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence={confidence!r} is invalid: expected a number in (0, 1)")
    mean = values.mean(axis=0)
    if len(values) == 1:
        return mean, mean.copy(), mean.copy()
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(values), size=(n_resamples, len(values)))
    means = values[idx].mean(axis=1)
    tail = (1.0 - confidence) / 2.0
    low, high = np.quantile(means, [tail, 1.0 - tail], axis=0)
    return mean, low, high


def running_best(metrics: pd.DataFrame, frames: np.ndarray) -> np.ndarray:
    """The best refined fraction seen up to each of ``frames`` (0 before the first generation) of one run's
    ``metrics.csv``: the curve the paper's figures 3 and 4 plot, held constant between generations."""
    best = np.maximum.accumulate(metrics["best_refined_fraction"].to_numpy())
    idx = np.searchsorted(metrics["frames"].to_numpy(), frames, side="right") - 1
    return np.where(idx >= 0, best[np.clip(idx, 0, None)], 0.0)
