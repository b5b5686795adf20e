"""baselines.allocation: where agents or policies go under mu, by a chi-square test that rejects a wrong mu."""

import numpy as np
import pytest
from scipy.stats import chisquare

from baselines import allocation
from moiim import composition


def test_allocation_draws_follow_mu_and_a_wrong_mu_is_rejected():
    mu = composition.softmax(np.array([0.8, 0.0, -0.6]))
    draws = allocation.allocate(mu, 20_000, np.random.default_rng(0))
    counts = np.bincount(draws, minlength=3)
    assert chisquare(counts, mu * len(draws)).pvalue > 0.01
    wrong = np.full(3, 1 / 3)
    assert chisquare(counts, wrong * len(draws)).pvalue < 1e-6
    near = mu + np.array([0.02, -0.01, -0.01])
    assert chisquare(counts, near * len(draws)).pvalue < 1e-3


@pytest.mark.parametrize("mu", [np.array([0.5, 0.6]), np.array([np.nan, 1.0]), np.array([1.5, -0.5]), np.zeros(0)])
def test_a_mu_that_is_not_a_distribution_is_a_clear_error(mu):
    with pytest.raises(ValueError, match="summing to 1"):
        allocation.allocate(mu, 3, np.random.default_rng(0))
