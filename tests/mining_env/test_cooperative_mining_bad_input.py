"""Bad input raises a clear ValueError naming what is wrong, at construction or at the faulty step."""

import re

import gymnasium as gym
import numpy as np
import pytest

from mining_env import CooperativeMiningEnv, Layout, LinearReward, make_config, parallel_env

BAD_FIELDS = [
    ("coupling", 0), ("coupling", 2.5), ("coupling", True),
    ("composition", (1, 2)), ("composition", (-1, 2, 3)), ("composition", (0, 0, 0)), ("composition", "abc"),
    ("n_iron", -1), ("n_calcite", -2), ("max_steps", 0), ("layout_seed", -1),
    ("map_size", 0.0), ("map_size", float("nan")), ("max_speed", -1.0), ("psi", 0), ("distance_floor", 0.0),
    ("distance_floor", 1e-50), ("distance_floor", 9e-4),
    ("empty_quadrant_value", float("inf")), ("work_threshold", 1.0), ("work_threshold", "0"),
    ("ore_value_range", (5.0, 2.0)), ("ore_value_range", (-1.0, 2.0)), ("ore_value_range", 3.0),
    ("iron_radius_range", (0.0, 3.0)), ("calcite_radius_range", (8.0, 4.0)), ("obs_radius_range", (0.0, 1.0)),
    ("start_region", (40.0, 200.0)),
    ("shared_radius", "yes"), ("presence_only", 1), ("phi1_value_weighted", None), ("stage_aware_utility", "no"),
    ("randomize_layout", 0), ("allow_unreachable", "yes"),
    ("utility_weights", ((1.0, 1.0),)), ("utility_weights", ((1, 1), (1, float("nan")), (1, 1))),
    ("reward_mode", "dense"),
]


@pytest.mark.parametrize(("field", "value"), BAD_FIELDS)
def test_every_invalid_config_field_is_named(field, value):
    with pytest.raises(ValueError, match=re.escape(f"MiningConfig.{field}=")):
        parallel_env("c3", **{field: value})


def test_no_ores_at_all_is_rejected():
    with pytest.raises(ValueError, match="MiningConfig.n_calcite=0 is invalid: ore counts"):
        parallel_env("c3", n_iron=0, n_calcite=0)


def test_a_class_short_of_the_coupling_is_rejected_unless_allowed():
    # Each of these could never refine an ore: every stage needs `coupling` agents of one class.
    with pytest.raises(ValueError, match=re.escape("MiningConfig.composition=(6, 5, 5) is invalid: class rover has 6 "
                                                   "agent(s), class excavator has 5 agent(s), class refiner has 5 "
                                                   "agent(s), fewer than coupling=99")):
        parallel_env("c3", coupling=99)
    with pytest.raises(ValueError, match=re.escape("class rover has 2 agent(s), fewer than coupling=3")):
        gym.make("mining_env/CooperativeMiningC3-v0", composition=(2, 5, 5))
    two_rovers = good_layout(agent_classes=[0, 0] + [1] * 3 + [2] * 3, agent_starts=[(50, 50)] * 8,
                             obs_radii=[10] * 8)
    with pytest.raises(ValueError, match=re.escape("Layout.agent_classes is invalid ('composition (2, 3, 3)'): "
                                                   "class rover has 2 agent(s), fewer than coupling=3")):
        CooperativeMiningEnv(make_config("c3"), layout=two_rovers)
    with pytest.raises(ValueError, match="allow_unreachable=True"):
        gym.make("mining_env/CooperativeMiningC3-v0", layout=two_rovers)
    # Asked for explicitly, such a team plays (and refines nothing).
    assert parallel_env("c3", coupling=99, allow_unreachable=True).config.coupling == 99
    env = CooperativeMiningEnv(make_config("c3", allow_unreachable=True), layout=two_rovers)
    assert env.config.composition == (2, 3, 3)


def test_unknown_config_field_preset_and_render_mode():
    with pytest.raises(ValueError, match=r"unknown MiningConfig field\(s\) \['speed'\]"):
        parallel_env("c3", speed=2.0)
    with pytest.raises(ValueError, match="preset='c5' is unknown"):
        parallel_env("c5")
    with pytest.raises(ValueError, match="render_mode='video' is invalid"):
        parallel_env("c3", render_mode="video")
    with pytest.raises(ValueError, match="config=.* is invalid: expected a MiningConfig"):
        CooperativeMiningEnv({"coupling": 3})


def good_layout(**changes):
    fields = dict(ore_positions=[(10, 10), (20, 20)], ore_types=[0, 1], ore_values=[3.0, 4.0], ore_radii=[5, 6],
                  agent_classes=[0, 1, 2], agent_starts=[(50, 50)] * 3, obs_radii=[10, 11, 12])
    fields.update(changes)
    return Layout(**fields)


@pytest.mark.parametrize(("field", "value", "message"), [
    ("ore_types", [0, 2], "expected 0 (iron) or 1 (calcite)"),
    ("ore_values", [3.0], "expected 2 entries, one per ore"),
    ("ore_values", [3.0, -1.0], "expected values >= 0"),
    ("ore_radii", [5, 0], "expected radii > 0"),
    ("ore_positions", [(10, 10, 1), (2, 2, 2)], "expected shape (n, 2)"),
    ("ore_positions", [(10, np.nan), (2, 2)], "expected finite values"),
    ("agent_classes", [0, 1, 3], "expected 0 (rover), 1 (excavator) or 2 (refiner)"),
    ("agent_classes", [0, 1.5, 2], "expected integers"),
    ("agent_starts", [(50, 50)] * 2, "expected 3 rows, one per agent"),
    ("obs_radii", [10, 11, -1], "expected radii > 0"),
])
def test_a_malformed_layout_is_named(field, value, message):
    with pytest.raises(ValueError, match="(?s)" + re.escape(f"Layout.{field} is invalid") + ".*" + re.escape(message)):
        good_layout(**{field: value})


def test_a_layout_outside_the_map_or_with_randomized_layouts_is_rejected():
    with pytest.raises(ValueError, match=r"(?s)Layout.agent_starts is invalid.*\[0, map_size=100.0\]"):
        CooperativeMiningEnv(layout=good_layout(agent_starts=[(50, 50), (50, 50), (101, 50)]))
    with pytest.raises(ValueError, match="randomize_layout=True"):
        CooperativeMiningEnv(make_config("c3", randomize_layout=True), layout=good_layout())
    with pytest.raises(ValueError, match="layout=.* is invalid: expected a mining_env.config.Layout"):
        CooperativeMiningEnv(layout={"ore_positions": []})


ONE_PER_CLASS = make_config("c3", coupling=1)
"""good_layout's team (one agent per class) can refine only under coupling 1."""


def started_env():
    env = CooperativeMiningEnv(ONE_PER_CLASS, layout=good_layout())
    env.reset(seed=0)
    return env


def actions(env, **changes):
    out = {a: np.zeros(3, np.float32) for a in env.agents}
    out.update(changes)
    return out


@pytest.mark.parametrize(("change", "message"), [
    ({"excavator_0": np.array([0.0, np.nan, 0.0])}, "action of excavator_0 is [0.0, nan, 0.0]: NaN"),
    ({"refiner_0": np.zeros(2)}, "action of refiner_0 has shape (2,): expected (3,)"),
    ({"rover_0": np.zeros((1, 3))}, "action of rover_0 has shape (1, 3)"),
    ({"rover_0": "left"}, "action of rover_0 is 'left': expected a numeric array"),
    ({"rover_9": np.zeros(3)}, "actions for unknown agent(s) ['rover_9']"),
])
def test_bad_actions_name_the_agent(change, message):
    env = started_env()
    with pytest.raises(ValueError, match=re.escape(message)):
        env.step(actions(env, **change))


def test_a_missing_agent_is_named_and_the_state_is_untouched():
    env = started_env()
    before = env.snapshot()
    partial = actions(env)
    del partial["excavator_0"]
    with pytest.raises(ValueError, match=re.escape("no action for agent(s) ['excavator_0']")):
        env.step(partial)
    with pytest.raises(ValueError, match="actions must be a dict"):
        env.step([np.zeros(3)] * 3)
    after = env.snapshot()
    assert after["t"] == 0 and np.array_equal(after["positions"], before["positions"])


def test_unknown_agents_in_space_queries():
    env = parallel_env("c3")
    for query in (env.observation_space, env.action_space, env.reward_space):
        with pytest.raises(ValueError, match="agent 'miner_0' is unknown"):
            query("miner_0")


def test_stepping_outside_an_episode():
    env = CooperativeMiningEnv(ONE_PER_CLASS.replace(max_steps=1), layout=good_layout())
    with pytest.raises(RuntimeError, match=r"step\(\) called before reset\(\)"):
        env.step({})
    with pytest.raises(RuntimeError, match=r"snapshot\(\) called before reset\(\)"):
        env.snapshot()
    env.reset(seed=0)
    env.step(actions(env))
    with pytest.raises(RuntimeError, match="after the episode ended"):
        env.step({})


def test_out_of_range_actions_are_clipped_as_documented():
    big, unit = started_env(), started_env()
    big.step(actions(big, rover_0=np.array([5.0, -7.0, 9.0]), refiner_0=np.array([-3.0, 2.0, -4.0])))
    unit.step(actions(unit, rover_0=np.array([1.0, -1.0, 1.0]), refiner_0=np.array([-1.0, 1.0, -1.0])))
    for key in ("positions", "observations", "utilities", "stages"):
        assert np.array_equal(big.snapshot()[key], unit.snapshot()[key]), key


def test_team_view_and_wrapper_input():
    env = gym.make("mining_env/CooperativeMiningC3-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=re.escape("action has shape (16, 2): expected (16, 3)")):
        env.step(np.zeros((16, 2), np.float32))
    bad = np.zeros((16, 3), np.float32)
    bad[7, 0] = np.nan
    with pytest.raises(ValueError, match="action of excavator_1 is"):
        env.step(bad)
    with pytest.raises(ValueError, match=r"weights=\[1.0\] is invalid: expected 2 finite numbers"):
        LinearReward(env, weights=(1.0,))
    with pytest.raises(ValueError, match="weights=.* is invalid"):
        LinearReward(env, weights=(np.nan, 1.0))
