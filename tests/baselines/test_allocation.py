"""The softmax weights over islands or mainlands (baselines.allocation): the update against finite differences,
MOI-IM's update where both apply, and the allocation draws by a chi-square test."""

import numpy as np
import pytest
from scipy.stats import chisquare

from baselines import allocation
from moiim import composition


@pytest.mark.parametrize("n", [2, 3, 5])
def test_the_update_is_the_gradient_of_the_regularised_objective(n):
    rng = np.random.default_rng(n)
    for _ in range(5):
        w, f, nu = rng.normal(size=n), rng.normal(scale=10, size=n), 0.3
        h = 1e-6
        numeric = np.array([(allocation.objective(w + h * e, f, nu) - allocation.objective(w - h * e, f, nu)) / (2 * h)
                            for e in np.eye(n)])
        np.testing.assert_allclose(allocation.gradient(w, f, nu), numeric, rtol=1e-6, atol=1e-8)
        np.testing.assert_allclose(allocation.update(w, f, 0.01, nu), w + 0.01 * numeric, rtol=1e-9, atol=1e-9)


def test_over_three_options_it_is_moiim_s_composition_update():
    w, f = np.array([0.3, -1.0, 0.5]), np.array([120.0, 3.0, 40.0])
    assert np.array_equal(allocation.softmax(w), composition.softmax(w))
    assert np.array_equal(allocation.update(w, f), composition.update_weights(w, f))
    # the paper's rates: a small step toward the option with the larger f; the entropy pulls mu back to uniform
    step = allocation.update(np.zeros(3), np.array([1.0, 0.0, 0.0]))
    assert step[0] > 0 > step[1] and step[1] == step[2]
    np.testing.assert_allclose(allocation.update(np.zeros(3), np.zeros(3)), 0.0, atol=1e-20)  # uniform: stays
    skewed = np.array([2.0, 0.0, 0.0])
    assert allocation.softmax(allocation.update(skewed, np.zeros(3), alpha=1.0, nu=1.0)).max() < \
        allocation.softmax(skewed).max()


def test_allocation_draws_follow_mu_and_a_wrong_mu_is_rejected():
    mu = allocation.softmax(np.array([0.8, 0.0, -0.6]))
    draws = allocation.allocate(mu, 20_000, np.random.default_rng(0))
    counts = np.bincount(draws, minlength=3)
    assert chisquare(counts, mu * len(draws)).pvalue > 0.01
    wrong = np.full(3, 1 / 3)
    assert chisquare(counts, wrong * len(draws)).pvalue < 1e-6
    near = mu + np.array([0.02, -0.01, -0.01])
    assert chisquare(counts, near * len(draws)).pvalue < 1e-3


@pytest.mark.parametrize("call, words", [
    (lambda: allocation.update(np.zeros(3), np.zeros(3), alpha=-1), "alpha"),
    (lambda: allocation.update(np.zeros(3), np.zeros(2)), "f="),
    (lambda: allocation.softmax(np.array([np.nan, 0])), "w="),
    (lambda: allocation.allocate(np.array([0.5, 0.6]), 3, np.random.default_rng(0)), "summing to 1")])
def test_bad_inputs_are_clear_errors(call, words):
    with pytest.raises(ValueError, match=words):
        call()
