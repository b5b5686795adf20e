"""Softmax weights over islands or mainlands and their entropy-regularised update (MO-AIM, MRL; SPEC 4.2, 4.3).

The update is MOI-IM's (``moiim.composition``: alg. 2, line 12), over any number of options instead of the
three classes:

    mu = softmax(w),    w <- w + alpha * J^T (f - nu * log mu),    J = diag(mu) - mu mu^T,

exact gradient ascent on ``L(w) = mu . f + nu * H(mu)`` (``f`` held fixed; see ``moiim.composition``), with the
paper's ``alpha = 1e-5`` and ``nu = 0.01``. MO-AIM keeps one ``w`` per island over its three mainlands (``f``: the
class utility summed on each mainland); MRL one per class over its three islands (``f``: the class's mean return
on each island). :func:`allocate` draws where each of ``n`` agents or policies goes.
"""

from __future__ import annotations

import numpy as np


def _vector(name: str, value: np.ndarray, n: int | None = None) -> np.ndarray:
    v = np.asarray(value, dtype=np.float64)
    if v.ndim != 1 or len(v) < 1 or (n is not None and len(v) != n) or not np.all(np.isfinite(v)):
        raise ValueError(f"{name}={value!r} is invalid: expected {n or 'one or more'} finite numbers, one per option")
    return v


def softmax(w: np.ndarray) -> np.ndarray:
    w = _vector("w", w)
    e = np.exp(w - w.max())
    return e / e.sum()


def objective(w: np.ndarray, f: np.ndarray, nu: float = 0.01) -> float:
    """``L(w) = mu . f + nu * H(mu)``."""
    mu = softmax(w)
    f = _vector("f", f, len(mu))
    return float(mu @ f - nu * (mu * np.log(mu)).sum())


def gradient(w: np.ndarray, f: np.ndarray, nu: float = 0.01) -> np.ndarray:
    """``J^T (f - nu log mu)`` (= ``grad L``)."""
    mu = softmax(w)
    f = _vector("f", f, len(mu))
    return (np.diag(mu) - np.outer(mu, mu)).T @ (f - nu * np.log(mu))


def update(w: np.ndarray, f: np.ndarray, alpha: float = 1e-5, nu: float = 0.01) -> np.ndarray:
    """``w + alpha * J^T (f - nu log mu)`` (a new array)."""
    for name, value in (("alpha", alpha), ("nu", nu)):
        if not (np.isfinite(value) and value >= 0):
            raise ValueError(f"{name}={value!r} is invalid: expected a finite number >= 0")
    return _vector("w", w) + alpha * gradient(w, f, nu)


def allocate(mu: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """``(n,)`` options drawn independently from ``Categorical(mu)``."""
    mu = _vector("mu", mu)
    if (mu < 0).any() or abs(mu.sum() - 1) > 1e-6:
        raise ValueError(f"mu={mu.tolist()} is invalid: expected probabilities summing to 1")
    return rng.choice(len(mu), size=int(n), p=mu / mu.sum())
