"""leaderboard.metrics: expected utility, action variance, cardinality and bootstrap intervals."""

import numpy as np
import pytest

from leaderboard.metrics import bootstrap_ci, cardinality, expected_action_variance, expected_utility


def test_cardinality_counts_the_distinct_non_dominated_points():
    points = np.array([[0.2, 0.9], [0.5, 0.5], [0.4, 0.4], [0.5, 0.5], [0.9, 0.1]])
    assert cardinality(points) == 3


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
