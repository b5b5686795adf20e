"""moiim.sampling: the four strategies chi draw with the probabilities of eqs. 1-5 (hand-computed on an explicit
archive, then a chi-square test on seeded draws), and their fallbacks."""

import numpy as np
import pytest
from scipy.stats import chisquare

from moiim.archives import EliteArchive
from moiim.sampling import STRATEGIES, sample_parent, selection_probabilities
from moiim.teams import Teams

P_MIN = 1e-4  # seeded draws: a fixed outcome; a correct sampler passes far above this, a wrong one far below
LAMBDA = (0.7, 0.3)  # the rover's utility weights
Z = (1.0, 1.0)


def describe(ids):
    return np.stack([np.asarray(ids, float), np.zeros(len(ids))], axis=1)


def _archive():
    """Rovers 0..3 from three elite teams, and a fresh ES product 4 that has played in no team.

    team 0: rovers 0, 1, Phi (4, 0), on the front; team 1: rovers 1, 2, Phi (0, 2), on the front;
    team 2: rover 3, Phi (1, 1), dominated.
    """
    teams = Teams([[0, 1, 5], [1, 2, 6], [3, 6, 6]], [[0, 0, 1], [0, 0, 2], [0, 1, 2]])
    archive = EliteArchive(0, latent_dim=2)
    archive.refresh(teams, np.array([[4.0, 0.0], [0.0, 2.0], [1.0, 1.0]]), np.array([True, True, False]), describe)
    archive.add([4], describe)
    return archive


# mean Phi: 0 (4, 0); 1 (2, 1); 2 (0, 2); 3 (1, 1); 4 none.
# eq. 4: kappa = 0.7 phi_0 + 0.3 phi_1 = 2.8, 1.7, 0.6, 1.0, 0.
# eq. 5: mean |Phi - Z| = 0 (3, 1); 1 mean((3, 1), (1, 1)) = (2, 1); 2 (1, 1); 3 (0, 0)
#        varkappa = max(0.7 d_0, 0.3 d_1) = 2.1, 1.4, 0.7, 0, 0. (|mean Phi - Z| would give 0.7 for policy 1.)
EXPECTED = {
    "uniform": np.full(5, 1 / 5),
    "uniform_pf": np.array([1, 1, 1, 0, 0]) / 3,
    "biased": np.array([2.8, 1.7, 0.6, 1.0, 0.0]) / 6.1,
    "chebyshev": np.array([2.1, 1.4, 0.7, 0.0, 0.0]) / 4.2,
}


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_probabilities_are_those_of_the_equations(strategy):
    p = selection_probabilities(_archive(), strategy, LAMBDA, Z)
    np.testing.assert_allclose(p, EXPECTED[strategy], rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_draws_follow_the_probabilities(strategy):
    archive, rng, n = _archive(), np.random.default_rng(STRATEGIES.index(strategy)), 8000
    draws = [sample_parent(archive, strategy, rng, LAMBDA, Z) for _ in range(n)]
    counts = np.array([draws.count(pid) for pid in archive.ids])
    p = EXPECTED[strategy]
    assert counts[p == 0].sum() == 0
    assert chisquare(counts[p > 0], p[p > 0] * n).pvalue > P_MIN
    if strategy != "uniform":  # the test has power: the same draws are far from uniform
        assert chisquare(counts, np.full(5, n / 5)).pvalue < 1e-12


def test_fallbacks_to_uniform():
    teams = Teams([[0, 1], [2, 3]], [[0, 0], [0, 0]])
    archive = EliteArchive(0, latent_dim=2)
    archive.refresh(teams, np.zeros((2, 2)), np.array([False, False]), describe)  # no ore refined, no front
    uniform = np.full(4, 0.25)
    for strategy in ("uniform_pf", "biased"):
        np.testing.assert_allclose(selection_probabilities(archive, strategy, LAMBDA), uniform)
    # every member exactly at Z: varkappa is 0 everywhere
    np.testing.assert_allclose(selection_probabilities(archive, "chebyshev", LAMBDA, (0.0, 0.0)), uniform)
    # only fresh products: nobody has a fitness
    fresh = EliteArchive(0, latent_dim=2)
    fresh.add([7, 8], describe)
    for strategy in STRATEGIES:
        np.testing.assert_allclose(selection_probabilities(fresh, strategy, LAMBDA, Z), [0.5, 0.5])


@pytest.mark.parametrize("kwargs, match", [
    (dict(strategy="greedy"), "strategy"),
    (dict(strategy="biased", utility_weights=None), "utility_weights"),
    (dict(strategy="biased", utility_weights=(-0.1, 1.0)), "utility_weights"),
    (dict(strategy="chebyshev", target=None), "target"),
    (dict(strategy="chebyshev", target=(1.0,)), "target"),
])
def test_bad_arguments_raise(kwargs, match):
    args = dict(archive=_archive(), strategy="uniform", utility_weights=LAMBDA, target=Z) | kwargs
    with pytest.raises(ValueError, match=match):
        selection_probabilities(**args)


def test_empty_archive_and_negative_fitness_raise():
    with pytest.raises(ValueError, match="empty"):
        selection_probabilities(EliteArchive(1, latent_dim=2), "uniform")
    archive = EliteArchive(0, latent_dim=2)
    archive.refresh(Teams([[0]], [[0]]), np.array([[-1.0, 0.0]]), np.array([True]), describe)
    with pytest.raises(ValueError, match="non-negative"):
        selection_probabilities(archive, "biased", LAMBDA)

