"""baselines.planner: the convoy planner's known answers on explicit layouts, its determinism, its model against
the real rules, and the ceiling it reaches on every ladder rung (spec 4.4)."""

import numpy as np
import pytest
import torch

from baselines.planner import candidate_points, max_convoys, plan, planner_score, replay, travel_steps
from mining_env.config import REFINED, Layout, layout_for_seed, make_config
from mining_env.engine import BatchedMiningEngine


def _layout(ores, radii, classes, start=(50.0, 50.0)):
    return Layout(ore_positions=ores, ore_types=[0] * len(ores), ore_values=[5.0] * len(ores), ore_radii=radii,
                  agent_classes=classes, agent_starts=[start] * len(classes), obs_radii=[12.0] * len(classes))


def _stage_history(config, layout, actions):
    """``(T, K)`` ore stages after every step of the replay."""
    engine = BatchedMiningEngine(layout.config_for(config), layout, dtype=torch.float64)
    history = []
    for step_actions in actions:
        engine.step(torch.as_tensor(step_actions)[None])
        history.append(engine.stages[0].tolist())
    return np.array(history)


def test_travel_is_chebyshev_in_whole_steps():
    steps = travel_steps(np.array([[0.0, 0.0]]), np.array([[10.0, 10.0], [10.0, 3.0], [10.1, 0.0], [0.0, 0.0]]), 5.0)
    assert steps.tolist() == [[2, 2, 3, 0]]


def test_one_ore_ahead_of_exactly_c_agents_per_class_is_marked_extracted_refined_on_consecutive_steps():
    # The nearest point of the disk is 16 units away: the rovers stand in it after ceil(16 / 5) = 4 steps, the
    # excavators one step later, the refiners two.
    config = make_config("c3")
    layout = _layout([(71.0, 50.0)], [5.0], [0, 0, 0, 1, 1, 1, 2, 2, 2])
    result = plan(config, layout, seed=0)
    assert result.predicted_refined == 1 and result.tours[0].rover_steps.tolist() == [4]
    stages = _stage_history(config, layout, result.actions)[:, 0]
    assert stages[:7].tolist() == [0, 0, 0, 1, 2, 3, 3]
    assert np.all(result.actions[..., 2] == 1.0) and np.abs(result.actions).max() <= 1.0


def test_an_ore_out_of_reach_in_the_episode_is_not_planned_and_not_refined():
    config = make_config("c1", max_steps=10)
    layout = _layout([(95.0, 95.0)], [4.0], [0, 1, 2], start=(5.0, 5.0))  # 16 steps away at best
    result = plan(config, layout, seed=0)
    assert result.predicted_refined == 0 and all(len(t.ores) == 0 for t in result.tours)
    assert float(replay(config, layout, result.actions).refined_fraction[0]) == 0.0


def test_overlapping_ores_are_served_together_from_their_lens():
    # The lens's near corner (68, 54) is 4 steps away; serving the ores one after the other takes 5.
    config = make_config("c3")
    layout = _layout([(71.0, 50.0), (71.0, 58.0)], [5.0, 5.0], [0, 0, 0, 1, 1, 1, 2, 2, 2])
    points, inside = candidate_points(layout, config)
    assert inside.all(axis=1).any()  # some candidates lie in both disks
    result = plan(config, layout, seed=0)
    steps = result.tours[0].rover_steps.tolist()
    assert steps == [4, 4]
    assert (_stage_history(config, layout, result.actions)[steps[0] + 1] == REFINED).all()


def test_at_coupling_one_the_team_splits_into_convoys_that_serve_opposite_ores():
    # One convoy cannot reach both ores in 12 steps (it would cross 60 units between them); two convoys can.
    config = make_config("c1", max_steps=12)
    layout = _layout([(10.0, 50.0), (90.0, 50.0)], [5.0, 5.0], [0, 0, 1, 1, 2, 2])
    assert max_convoys(layout, config.coupling) == 2
    result = plan(config, layout, seed=0)
    assert sorted(len(t.ores) for t in result.tours) == [1, 1]
    assert float(replay(config, layout, result.actions).refined_fraction[0]) == 1.0


def test_a_class_short_of_the_coupling_plans_nothing():
    layout = _layout([(60.0, 50.0)], [5.0], [0, 0, 0, 1, 1, 2, 2, 2])
    assert max_convoys(layout, 3) == 0
    result = plan(make_config("c3", allow_unreachable=True), layout, seed=0)
    assert result.tours == () and result.predicted_refined == 0 and not result.actions[..., :2].any()


def test_plans_are_deterministic_under_a_seed():
    config = make_config("c3", layout_seed=2)
    layout = layout_for_seed(config)
    first, second = plan(config, layout, seed=7, iterations=300, restarts=1), \
        plan(config, layout, seed=7, iterations=300, restarts=1)
    assert np.array_equal(first.actions, second.actions)


@pytest.mark.parametrize("rung", ["c1", "c2", "c3", "c4"])
def test_the_ceiling_of_every_rung_on_layout_seed_0(rung):
    config = make_config(rung, layout_seed=0)
    layout = layout_for_seed(config)
    result = plan(config, layout, seed=0)
    refined = float(replay(config, layout, result.actions).refined_fraction[0])
    assert refined >= 0.95
    assert round(refined * layout.n_ores) == result.predicted_refined  # the model is exact in the real rules


def test_planner_score_is_the_replayed_plan():
    config = make_config("c1", layout_seed=3)
    layout = layout_for_seed(config)
    replayed = replay(config, layout, plan(config, layout, seed=1, iterations=500).actions)
    assert planner_score(config, layout, seed=1, iterations=500) == float(replayed.refined_fraction[0])
