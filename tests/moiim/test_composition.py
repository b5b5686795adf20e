"""moiim.composition: the mu update of alg. 2 line 12 is the exact gradient of L(w) = mu.f + nu H(mu)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from moiim.composition import composition_gradient, composition_objective, softmax, update_weights

vectors3 = arrays(np.float64, 3, elements=st.floats(-3, 3))
credits3 = arrays(np.float64, 3, elements=st.floats(0, 50))


def test_softmax_known_answer():
    np.testing.assert_allclose(softmax(np.log([1.0, 2.0, 5.0])), [0.125, 0.25, 0.625])
    np.testing.assert_allclose(softmax(np.array([1000.0, 1000.0, 1000.0])), np.full(3, 1 / 3))  # no overflow


def test_gradient_is_the_papers_bracket_written_out():
    """sum_i grad_w mu_i (f_i - nu log mu_i), with grad_w mu_i = mu_i (e_i - mu), term by term."""
    w, f, nu = np.array([0.3, -1.0, 0.5]), np.array([10.0, 3.0, 7.0]), 0.01
    mu = softmax(w)
    bracket = sum(mu[i] * (np.eye(3)[i] - mu) * (f[i] - nu * np.log(mu[i])) for i in range(3))
    np.testing.assert_allclose(composition_gradient(w, f, nu), bracket, rtol=1e-13)


@settings(max_examples=100, deadline=None)
@given(vectors3, credits3, st.floats(0.0, 1.0))
def test_gradient_equals_central_finite_differences_of_the_objective(w, f, nu):
    h = 1e-5
    numeric = np.array([(composition_objective(w + h * e, f, nu) - composition_objective(w - h * e, f, nu)) / (2 * h)
                        for e in np.eye(3)])
    np.testing.assert_allclose(composition_gradient(w, f, nu), numeric, rtol=1e-6, atol=1e-6)


def test_update_is_alpha_times_the_gradient_and_keeps_the_sum_of_weights():
    w, f = np.array([0.1, 0.2, -0.3]), np.array([120.0, 40.0, 5.0])
    new = update_weights(w, f, alpha=1e-5, nu=0.01)
    np.testing.assert_allclose(new, w + 1e-5 * composition_gradient(w, f, 0.01), rtol=0, atol=0)
    assert new.sum() == pytest.approx(w.sum(), abs=1e-15)  # 1^T J = 0: softmax is shift-invariant anyway
    assert softmax(new)[0] > softmax(w)[0]  # the class with the largest credit gains weight


def test_ascent_converges_to_the_maximiser_softmax_of_f_over_nu():
    """The maximiser of mu.f + nu H(mu) on the simplex is mu* = softmax(f / nu)."""
    f, nu, w = np.array([2.0, 1.0, 0.0]), 0.5, np.zeros(3)
    for _ in range(3000):
        w = update_weights(w, f, alpha=1.0, nu=nu)
    np.testing.assert_allclose(softmax(w), softmax(f / nu), atol=1e-8)
    # with no credit at all, the entropy term alone pulls mu to uniform
    w = np.array([2.0, -1.0, 0.0])
    for _ in range(3000):
        w = update_weights(w, np.zeros(3), alpha=10.0, nu=nu)
    np.testing.assert_allclose(softmax(w), np.full(3, 1 / 3), atol=1e-8)


@pytest.mark.parametrize("n", [2, 3, 5])
def test_the_update_serves_any_number_of_options(n):
    """MO-AIM's mainlands and MRL's islands: the same exact gradient ascent over n options."""
    rng = np.random.default_rng(n)
    w, f, nu, h = rng.normal(size=n), rng.normal(scale=10, size=n), 0.3, 1e-6
    numeric = np.array([(composition_objective(w + h * e, f, nu) - composition_objective(w - h * e, f, nu)) / (2 * h)
                        for e in np.eye(n)])
    np.testing.assert_allclose(composition_gradient(w, f, nu), numeric, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(update_weights(w, f, 0.01, nu), w + 0.01 * composition_gradient(w, f, nu), rtol=0)
    with pytest.raises(ValueError, match="f="):
        update_weights(w, np.zeros(n + 1))


@pytest.mark.parametrize("kwargs, match", [
    (dict(w=np.zeros(0)), "w="),
    (dict(w=np.zeros((3, 1))), "w="),
    (dict(f=np.array([1.0, np.nan, 0.0])), "f="),
    (dict(alpha=-1.0), "alpha"),
    (dict(nu=float("inf")), "nu"),
])
def test_bad_arguments_raise(kwargs, match):
    args = dict(w=np.zeros(3), f=np.ones(3), alpha=1e-5, nu=0.01) | kwargs
    with pytest.raises(ValueError, match=match):
        update_weights(**args)
