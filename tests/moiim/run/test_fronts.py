"""moiim.run.fronts: the non-dominated set and hypervolume of normalised Phi, known answers and properties, and the
team columns of a metrics row."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from hypothesis.extra.numpy import arrays

from moiim.run.fronts import front_indices, hypervolume, pareto_front, team_metrics

unit_points = arrays(np.float64, st.tuples(st.integers(1, 12), st.just(2)),
                     elements=st.floats(0.0, 1.0, allow_nan=False))


def test_hypervolume_of_a_staircase():
    # Two boxes [0,1]x[0,0.5] and [0,0.5]x[0,1] overlap in [0,0.5]^2: 0.5 + 0.5 - 0.25.
    assert hypervolume(np.array([[1.0, 0.5], [0.5, 1.0]]), reference=(0.0, 0.0)) == pytest.approx(0.75)
    # From spec 5's (-0.1, -0.1): [-0.1, 1] x [-0.1, 0.5] plus the part of [-0.1, 0.5] x [-0.1, 1] above it.
    assert hypervolume(np.array([[1.0, 0.5], [0.5, 1.0]])) == pytest.approx(1.1 * 0.6 + 0.6 * 0.5)


def test_a_front_on_the_axes_scores_above_an_empty_one():
    assert hypervolume(np.array([[0.0, 0.0]])) == pytest.approx(0.01)  # spec 5's floor
    assert hypervolume(np.array([[1.0, 0.0], [0.0, 1.0]])) == pytest.approx(1.1 * 0.1 + 0.1 * 1.0)
    assert hypervolume(np.zeros((0, 2))) == 0.0
    assert hypervolume(np.array([[1.0, 0.0], [0.0, 1.0]]), reference=(0.0, 0.0)) == 0.0  # on the reference axes


def test_pareto_front_drops_dominated_and_duplicate_points():
    points = np.array([[0.2, 0.9], [0.5, 0.5], [0.4, 0.4], [0.5, 0.5], [0.9, 0.1]])
    np.testing.assert_array_equal(pareto_front(points), [[0.2, 0.9], [0.5, 0.5], [0.9, 0.1]])


@settings(max_examples=60, deadline=None)
@given(unit_points, unit_points)
def test_hypervolume_is_monotone_under_union(a, b):
    assert hypervolume(np.concatenate([a, b])) >= max(hypervolume(a), hypervolume(b)) - 1e-12


@settings(max_examples=60, deadline=None)
@given(unit_points)
def test_hypervolume_equals_that_of_its_front(points):
    assert hypervolume(points) == pytest.approx(hypervolume(pareto_front(points)), abs=1e-12)


def test_front_indices_name_the_first_team_of_each_front_point_in_the_fronts_order():
    points = np.array([[0.5, 0.5], [0.9, 0.1], [0.5, 0.5], [0.2, 0.9], [0.1, 0.1]])
    assert front_indices(points).tolist() == [3, 0, 1]


def test_team_metrics_known_answer():
    row = team_metrics(np.array([[0.5, 0.5], [0.9, 0.1], [0.5, 0.5]]), np.array([0.25, 0.5, 0.0]))
    assert row == {"best_refined_fraction": 0.5, "mean_refined_fraction": 0.25,
                   "hypervolume": pytest.approx(hypervolume(np.array([[0.5, 0.5], [0.9, 0.1]]))),
                   "best_phi0_normalised": 0.9, "best_phi1_normalised": 0.5, "front_size": 2}


@pytest.mark.parametrize("bad", [np.zeros((3, 3)), np.array([[np.nan, 0.0]])])
def test_bad_points_are_rejected(bad):
    with pytest.raises(ValueError, match="points"):
        hypervolume(bad)


def test_a_running_front_keeps_the_non_dominated_teams_and_the_first_best_team_through_a_round_trip():
    import torch

    from moiim.run.fronts import RunningFront

    front = RunningFront(team_size=2, dim=3)
    teams = torch.arange(4 * 2 * 3, dtype=torch.float32).reshape(4, 2, 3)
    front.add(np.array([[1.0, 0.0], [0.0, 1.0]]), np.array([[0.5, 0.0], [0.0, 0.5]]), np.array([0.25, 0.25]),
              teams[:2])
    front.add(np.array([[2.0, 2.0], [0.1, 0.1]]), np.array([[0.6, 0.6], [0.1, 0.1]]), np.array([0.25, 0.125]),
              teams[2:])
    assert front.team.tolist() == [2] and front.played == 4  # (0.6, 0.6) dominates the rest
    assert torch.equal(front.vectors, teams[2:3]) and front.best.tolist() == [0.25, 0.6, 0.6]
    assert torch.equal(front.best_team, teams[0:1])  # the first team to refine 0.25, not a later equal one
    again = RunningFront(2, 3)
    again.load_state_dict(front.state_dict())
    assert again.team.tolist() == [2] and torch.equal(again.best_team, front.best_team) and again.played == 4
