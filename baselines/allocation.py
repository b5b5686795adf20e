"""Where agents or policies go under softmax weights over islands or mainlands (MO-AIM, MRL; spec 4.2, 4.3).

The weights and their update are MOI-IM's (``moiim.composition``: alg. 2, line 12, ``softmax`` and
``update_weights``), over any number of options instead of the three classes:

    mu = softmax(w),    w <- w + alpha * J^T (f - nu * log mu),    J = diag(mu) - mu mu^T,

exact gradient ascent on ``L(w) = mu . f + nu * H(mu)`` (``f`` held fixed; see ``moiim.composition``), with the
paper's ``alpha = 1e-5`` and ``nu = 0.01``. MO-AIM keeps one ``w`` per island over its three mainlands (``f``: the
class utility summed on each mainland); MRL one per class over its three islands (``f``: the class's mean return
on each island). :func:`allocate` draws where each of ``n`` agents or policies goes.
"""

from __future__ import annotations

import numpy as np


def allocate(mu: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """``(n,)`` options drawn independently from ``Categorical(mu)``."""
    mu = np.asarray(mu, dtype=np.float64)
    if mu.ndim != 1 or len(mu) < 1 or not np.all(np.isfinite(mu)) or (mu < 0).any() or abs(mu.sum() - 1) > 1e-6:
        raise ValueError(f"mu={mu.tolist()} is invalid: expected probabilities summing to 1")
    return rng.choice(len(mu), size=int(n), p=mu / mu.sum())
