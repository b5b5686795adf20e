"""Team composition: the distribution ``mu`` over classes and its update (alg. 2, line 12; paper 3.3).

``mu = softmax(w)`` is the probability that a team slot holds an agent of class ``i``. After each mainland
phase the weights move by

    w <- w + alpha * sum_i grad_w mu_i * (f_i - nu * log mu_i)  =  w + alpha * J^T (f - nu * log mu),

with ``J = d mu / d w = diag(mu) - mu mu^T`` (symmetric), ``f_i`` the class credits summed over the mainland's
teams (the values of the ores class ``i`` marked, extracted or refined), ``alpha = 1e-5`` and ``nu = 0.01``
(paper 4.2.2).

This step is exact gradient ascent on

    L(w) = sum_i mu_i f_i + nu * H(mu),      H(mu) = -sum_i mu_i log mu_i,

the expected class credit of one slot plus ``nu`` times the entropy of ``mu``: ``grad_w H = -J^T (log mu + 1)``
and ``J^T 1 = mu - mu (1^T mu) = 0``, so ``grad_w L = J^T f - nu J^T log mu`` (``f`` held fixed). The entropy
term keeps every class in the teams (paper 3.3). :func:`composition_objective` is ``L``; a test compares
:func:`composition_gradient` with its finite differences.

Nothing here depends on there being three options: MO-AIM's softmax over its mainlands and MRL's over its islands
(spec 4.2, 4.3) are this update over their own options (``baselines.moaim``, ``baselines.mrl``).
"""

from __future__ import annotations

import numpy as np


def _vector(name: str, value: np.ndarray, n: int | None = None) -> np.ndarray:
    """``value`` as a float64 vector of one or more finite numbers (``n`` of them, when given)."""
    v = np.asarray(value, dtype=np.float64)
    if v.ndim != 1 or len(v) < 1 or (n is not None and len(v) != n) or not np.all(np.isfinite(v)):
        raise ValueError(f"{name}={value!r} is invalid: expected {n or 'one or more'} finite numbers, one per "
                         "option (class, mainland or island)")
    return v


def softmax(w: np.ndarray) -> np.ndarray:
    """``mu(w)_i = exp(w_i) / sum_k exp(w_k)`` (paper 3.3)."""
    w = _vector("w", w)
    e = np.exp(w - w.max())
    return e / e.sum()


def composition_objective(w: np.ndarray, f: np.ndarray, nu: float = 0.01) -> float:
    """``L(w) = mu . f + nu * H(mu)``, the objective the update ascends."""
    mu = softmax(w)
    f = _vector("f", f, len(mu))
    return float(mu @ f - nu * (mu * np.log(mu)).sum())


def composition_gradient(w: np.ndarray, f: np.ndarray, nu: float = 0.01) -> np.ndarray:
    """``J^T (f - nu log mu)`` with ``J = diag(mu) - mu mu^T``: the bracket of alg. 2, line 12 (= grad L)."""
    mu = softmax(w)
    f = _vector("f", f, len(mu))
    jacobian = np.diag(mu) - np.outer(mu, mu)
    return jacobian.T @ (f - nu * np.log(mu))


def update_weights(w: np.ndarray, f: np.ndarray, alpha: float = 1e-5, nu: float = 0.01) -> np.ndarray:
    """Alg. 2, line 12: ``w + alpha * J^T (f - nu log mu)`` (a new array)."""
    for name, value in (("alpha", alpha), ("nu", nu)):
        if not (np.isfinite(value) and value >= 0):
            raise ValueError(f"{name}={value!r} is invalid: expected a finite number >= 0")
    return _vector("w", w) + alpha * composition_gradient(w, f, nu)
