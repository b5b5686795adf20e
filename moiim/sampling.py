"""The sampling strategies ``chi``: how an island draws the policy its NS-ES starts from (paper 3.2.2; alg. 4,
line 3).

All four draw one member of the island's elite archive ``A_i^E`` (:class:`moiim.archives.EliteArchive`), with

* ``"uniform"`` (eq. 1): ``P(theta) = 1 / |A^E|``;
* ``"uniform_pf"`` (eq. 2): uniform over ``A_PF``, the members that play in a Pareto-front team;
* ``"biased"`` (eqs. 3, 4): ``P(theta) ~ kappa_i(theta) = sum_j lambda_j mean_t Phi_j(t)``, the class's linear
  utility of the mean fitness of the teams ``theta`` played in;
* ``"chebyshev"`` (eq. 5): ``P(theta) ~ varkappa_i(theta) = max_j lambda_j mean_t |Phi_j(t) - Z_j|``, the
  largest weighted deviation from the desired trade-off ``Z`` (it favours the policies furthest from ``Z``).

``lambda`` is the class's ``utility_weights`` row (``mining_env.config``). ``Z`` must be in the units of the
``Phi`` the archive recorded: the default ``Z`` is half of each normalised objective (``TrainConfig.
target_tradeoff = (0.5, 0.5)``), which is ``Z = target_tradeoff * fitness_bounds`` if the archive holds raw
``Phi``. (With raw ``Phi``, ``phi_0`` -- up to the summed iron values, about 40 -- outweighs ``phi_1`` -- at most
``8 / e``, about 2.9 -- in ``kappa`` whatever ``lambda`` is; normalised ``Phi`` lets ``lambda`` decide.)

Members that have played in no team (fresh island products) have ``kappa = varkappa = 0`` and are not on the
front. Fallbacks, so that a draw is always defined on a non-empty archive:

* ``uniform_pf`` with an empty ``A_PF`` draws uniformly over ``A^E`` (eq. 1);
* ``biased`` / ``chebyshev`` whose weights sum to 0 (e.g. no team has refined an ore yet) draw uniformly over
  ``A^E`` (eq. 1).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from moiim.archives import EliteArchive

STRATEGIES: tuple[str, ...] = ("uniform", "uniform_pf", "biased", "chebyshev")


def _vector2(name: str, value: Sequence[float] | None, strategy: str, non_negative: bool) -> np.ndarray:
    if value is None:
        raise ValueError(f"{name} is required by the {strategy!r} strategy")
    v = np.asarray(value, dtype=np.float64)
    if v.shape != (2,) or not np.all(np.isfinite(v)) or (non_negative and (v < 0).any()):
        sign = "non-negative " if non_negative else ""
        raise ValueError(f"{name}={value!r} is invalid: expected 2 finite {sign}numbers, one per objective")
    return v


def selection_probabilities(archive: EliteArchive, strategy: str, utility_weights: Sequence[float] | None = None,
                            target: Sequence[float] | None = None) -> np.ndarray:
    """``(len(archive),)`` probability of drawing each member under ``strategy`` (eqs. 1-5, with the fallbacks
    of the module docstring). ``utility_weights`` (``lambda``) is needed by ``biased`` and ``chebyshev``,
    ``target`` (``Z``) by ``chebyshev``."""
    if strategy not in STRATEGIES:
        raise ValueError(f"strategy={strategy!r} is invalid: expected one of {STRATEGIES}")
    n = len(archive)
    if n == 0:
        raise ValueError(f"the elite archive of class {archive.cls} is empty: there is no policy to draw")
    if strategy == "uniform":
        weights = np.ones(n)
    elif strategy == "uniform_pf":
        weights = archive.on_front.astype(np.float64)
    else:
        lam = _vector2("utility_weights", utility_weights, strategy, non_negative=True)
        played = archive.n_teams > 0
        if strategy == "biased":
            mean = archive.mean_fitness[played]
            if (mean < 0).any():
                raise ValueError("biased sampling needs non-negative team fitnesses (kappa is a probability "
                                 "weight); the archive holds negative Phi")
            kappa = mean @ lam  # eq. 4
        else:
            z = _vector2("target", target, strategy, non_negative=False)
            kappa = (lam * archive.mean_deviation(z)[played]).max(axis=1)  # eq. 5
        weights = np.zeros(n)
        weights[played] = kappa
    total = weights.sum()
    if total == 0:
        weights, total = np.ones(n), float(n)  # the fallback to eq. 1
    return weights / total


def sample_parent(archive: EliteArchive, strategy: str, rng: np.random.Generator,
                  utility_weights: Sequence[float] | None = None, target: Sequence[float] | None = None) -> int:
    """The id of one member of ``archive`` drawn under ``strategy`` (alg. 4, line 3)."""
    p = selection_probabilities(archive, strategy, utility_weights, target)
    return int(archive.ids[rng.choice(len(p), p=p)])
