import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from hypothesis.extra.numpy import arrays

from leaderboard.metrics import (bootstrap_ci, cardinality, expected_action_variance, expected_utility,
                                 hypervolume, pareto_front)

unit_points = arrays(np.float64, st.tuples(st.integers(1, 12), st.just(2)),
                     elements=st.floats(0.0, 1.0, allow_nan=False))


def test_hypervolume_of_a_staircase():
    # Two boxes [0,1]x[0,0.5] and [0,0.5]x[0,1] overlap in [0,0.5]^2: 0.5 + 0.5 - 0.25.
    assert hypervolume(np.array([[1.0, 0.5], [0.5, 1.0]]), reference=(0.0, 0.0)) == pytest.approx(0.75)
    # From SPEC 5's (-0.1, -0.1): [-0.1, 1] x [-0.1, 0.5] plus the part of [-0.1, 0.5] x [-0.1, 1] above it.
    assert hypervolume(np.array([[1.0, 0.5], [0.5, 1.0]])) == pytest.approx(1.1 * 0.6 + 0.6 * 0.5)


def test_a_front_on_the_axes_scores_above_an_empty_one():
    assert hypervolume(np.array([[0.0, 0.0]])) == pytest.approx(0.01)  # SPEC 5's floor
    assert hypervolume(np.array([[1.0, 0.0], [0.0, 1.0]])) == pytest.approx(1.1 * 0.1 + 0.1 * 1.0)
    assert hypervolume(np.zeros((0, 2))) == 0.0
    assert hypervolume(np.array([[1.0, 0.0], [0.0, 1.0]]), reference=(0.0, 0.0)) == 0.0  # on the reference axes


def test_pareto_front_drops_dominated_and_duplicate_points():
    points = np.array([[0.2, 0.9], [0.5, 0.5], [0.4, 0.4], [0.5, 0.5], [0.9, 0.1]])
    np.testing.assert_array_equal(pareto_front(points), [[0.2, 0.9], [0.5, 0.5], [0.9, 0.1]])
    assert cardinality(points) == 3


@settings(max_examples=60, deadline=None)
@given(unit_points, unit_points)
def test_hypervolume_is_monotone_under_union(a, b):
    assert hypervolume(np.concatenate([a, b])) >= max(hypervolume(a), hypervolume(b)) - 1e-12


@settings(max_examples=60, deadline=None)
@given(unit_points)
def test_hypervolume_equals_that_of_its_front(points):
    assert hypervolume(points) == pytest.approx(hypervolume(pareto_front(points)), abs=1e-12)


def test_expected_utility_known_answer():
    # One point (1, 0): utility w for w evenly spaced in [0, 1] has mean 0.5.
    assert expected_utility(np.array([[1.0, 0.0]])) == pytest.approx(0.5)
    # Adding (0, 1) makes the best utility max(w, 1 - w), mean 0.75 on a fine grid.
    assert expected_utility(np.array([[1.0, 0.0], [0.0, 1.0]]), n_weights=10_001) == pytest.approx(0.75, abs=1e-4)


def test_expected_action_variance_known_answer():
    # Two policies, one state: actions (0, 0, 0) and (1, -1, 0): per-dim variances 0.25, 0.25, 0 -> 0.5.
    actions = np.array([[[0.0, 0.0, 0.0]], [[1.0, -1.0, 0.0]]])
    assert expected_action_variance(actions) == pytest.approx(0.5)
    assert expected_action_variance(np.repeat(actions[:1], 4, axis=0)) == 0.0


def test_bootstrap_ci_brackets_the_mean_and_shrinks_with_more_seeds():
    rng = np.random.default_rng(1)
    few, many = rng.normal(size=(5, 3)), rng.normal(size=(200, 3))
    for values in (few, many):
        mean, low, high = bootstrap_ci(values)
        assert np.all(low <= mean) and np.all(mean <= high)
    assert np.all((bootstrap_ci(many)[2] - bootstrap_ci(many)[1]) < (bootstrap_ci(few)[2] - bootstrap_ci(few)[1]))


@pytest.mark.parametrize("bad", [np.zeros((3, 3)), np.array([[np.nan, 0.0]])])
def test_bad_points_are_rejected(bad):
    with pytest.raises(ValueError, match="points"):
        hypervolume(bad)
