"""Known-answer scenarios of the reference env, each from an explicit layout (docs/rules.md)."""

import math

import numpy as np
import pytest

from mining_env import CooperativeMiningEnv, Layout, make_config

ROVER, EXCAVATOR, REFINER = 0, 1, 2
IRON, CALCITE = 0, 1
STAY_WORK, STAY_IDLE = (0.0, 0.0, 1.0), (0.0, 0.0, -1.0)


def scenario(ores, agents, **config):
    """An env on an explicit layout. ``ores``: (x, y, type, value, radius); ``agents``: (x, y, class[, obs_r]).

    A scenario isolates a rule with a partial team (three rovers, no excavator), which can never refine an ore:
    it asks for that with ``allow_unreachable``."""
    ores, agents = np.asarray(ores, dtype=float), [tuple(a) for a in agents]
    layout = Layout(ore_positions=ores[:, :2], ore_types=ores[:, 2].astype(int), ore_values=ores[:, 3],
                    ore_radii=ores[:, 4], agent_classes=[a[2] for a in agents],
                    agent_starts=[a[:2] for a in agents], obs_radii=[a[3] if len(a) > 3 else 12.0 for a in agents])
    env = CooperativeMiningEnv(make_config("c3", allow_unreachable=True, **config), layout=layout)
    env.reset(seed=0)
    return env


def step_all(env, action, n=1):
    """``n`` steps with every agent taking ``action``; returns the last step's outputs."""
    for _ in range(n):
        out = env.step({a: np.array(action, dtype=np.float32) for a in env.agents})
    return out


def test_c_working_rovers_mark_an_ore_and_c_minus_1_do_not():
    for n_rovers, expected_stage in ((3, 1), (2, 0), (4, 1)):
        env = scenario([(50, 50, IRON, 5.0, 8.0)], [(50 + i, 50, ROVER) for i in range(n_rovers)])
        step_all(env, STAY_WORK)
        snap = env.snapshot()
        assert snap["stages"].tolist() == [expected_stage], n_rovers
        assert snap["class_credits"].tolist() == [5.0 * expected_stage, 0.0, 0.0]


def test_rovers_that_do_not_work_mark_nothing():
    env = scenario([(50, 50, IRON, 5.0, 8.0)], [(50, 50, ROVER)] * 3)
    step_all(env, STAY_IDLE)
    assert env.snapshot()["stages"].tolist() == [0]


def test_work_threshold_is_strict():
    env = scenario([(50, 50, IRON, 5.0, 8.0)], [(50, 50, ROVER)] * 3, work_threshold=0.5)
    step_all(env, (0.0, 0.0, 0.5))
    assert env.snapshot()["stages"].tolist() == [0]
    step_all(env, (0.0, 0.0, 0.51))
    assert env.snapshot()["stages"].tolist() == [1]


def test_work_radius_is_inclusive():
    # (3, 4) from the centre is exactly 5 away: inside a radius-5 ore, outside a radius-4.99 one.
    env = scenario([(50, 50, IRON, 5.0, 5.0), (50, 50, CALCITE, 5.0, 4.99)], [(53, 54, ROVER)] * 3)
    step_all(env, STAY_WORK)
    assert env.snapshot()["stages"].tolist() == [1, 0]


def test_excavators_on_an_unmarked_ore_do_nothing():
    env = scenario([(50, 50, IRON, 5.0, 8.0)], [(50, 50, EXCAVATOR)] * 3 + [(50, 50, REFINER)] * 3)
    step_all(env, STAY_WORK, n=5)
    snap = env.snapshot()
    assert snap["stages"].tolist() == [0]
    assert snap["class_credits"].tolist() == [0.0, 0.0, 0.0]


def full_team_at(x, y):
    return [(x, y, cls) for cls in (ROVER, EXCAVATOR, REFINER) for _ in range(3)]


def test_pipeline_on_one_iron_ore_gives_phi0_equal_to_its_value_one_stage_per_step():
    env = scenario([(50, 50, IRON, 6.5, 8.0)], full_team_at(50, 50), max_steps=5)
    stages = []
    for _ in range(4):
        step_all(env, STAY_WORK)
        stages.append(int(env.snapshot()["stages"][0]))
    assert stages == [1, 2, 3, 3]  # the whole team is there from step 1, yet one advance per step
    snap = env.snapshot()
    assert snap["team_fitness"].tolist() == [6.5, 0.0]
    assert snap["class_credits"].tolist() == [6.5, 6.5, 6.5]
    _, rewards, _, truncations, infos = step_all(env, STAY_WORK)
    assert all(truncations.values())
    assert rewards["refiner_2"].tolist() == [6.5, 0.0]
    assert infos["rover_0"]["ores_refined"] == 1 and infos["rover_0"]["ores_refined_fraction"] == 1.0
    assert infos["rover_0"]["team_fitness"].tolist() == [6.5, 0.0]


@pytest.mark.parametrize("n", [1, 8, 12])
def test_phi1_for_n_refined_calcite_ores(n):
    ores = [(50, 50, CALCITE, 3.0, 5.0)] * n + [(10, 10, CALCITE, 3.0, 5.0)]  # the last one stays unmined
    env = scenario(ores, full_team_at(50, 50), max_steps=3)
    _, rewards, _, _, infos = step_all(env, STAY_WORK, n=3)
    expected = n * math.exp(-n / 8.0)
    assert rewards["rover_0"][1] == pytest.approx(expected, rel=1e-12)
    assert infos["rover_0"]["ores_refined"] == n


def test_phi1_value_weighted():
    ores = [(50, 50, CALCITE, 3.0, 5.0), (50, 50, CALCITE, 4.5, 5.0)]
    env = scenario(ores, full_team_at(50, 50), max_steps=3, phi1_value_weighted=True)
    step_all(env, STAY_WORK, n=3)
    assert env.snapshot()["team_fitness"][1] == pytest.approx(7.5 * math.exp(-2 / 8.0), rel=1e-12)


def test_presence_only_counts_idle_agents():
    env = scenario([(50, 50, IRON, 5.0, 8.0)], [(50, 50, ROVER)] * 3, presence_only=True)
    step_all(env, STAY_IDLE)
    assert env.snapshot()["stages"].tolist() == [1]


def test_agents_move_then_work_in_the_same_step():
    # 7 units from the centre of a radius-5 ore, one 5-unit move takes them to 2 units: they mark it this step.
    env = scenario([(50, 50, IRON, 5.0, 5.0)], [(43, 50, ROVER)] * 3)
    step_all(env, (1.0, 0.0, 1.0))
    snap = env.snapshot()
    assert snap["positions"][:, 0].tolist() == [48.0] * 3
    assert snap["stages"].tolist() == [1]


def test_moves_are_clamped_at_the_borders_and_actions_clipped():
    env = scenario([(50, 50, IRON, 5.0, 5.0)], [(1, 99, ROVER), (50, 50, ROVER), (98, 2, ROVER)])
    env.step({"rover_0": np.array([-1, 1, 0], np.float32), "rover_1": np.array([3.0, -7.0, 0], np.float32),
              "rover_2": np.array([1, -1, 0], np.float32)})
    positions = env.snapshot()["positions"]
    assert positions.tolist() == [[0.0, 100.0], [55.0, 45.0], [100.0, 0.0]]


def test_sensor_values_of_a_hand_placed_configuration():
    ores = [
        (50, 46, IRON, 4.0, 1.0),      # 4 below: quadrant 3, value / 4
        (56, 42, CALCITE, 5.0, 1.0),   # (6, -8): 10 away, on the radius (inclusive), quadrant 3
        (50, 50, IRON, 3.0, 1.0),      # coincident: quadrant 0, distance floored at 1
        (60.5, 50, CALCITE, 9.0, 1.0),  # 10.5 away: outside the radius
        (45, 55, CALCITE, 2.0, 1.0),   # (-5, 5): quadrant 1 (angle 3 pi / 4)
    ]
    agents = [
        (50, 50, ROVER, 10.0),        # the sensing agent
        (53, 54, ROVER, 10.0),        # (3, 4): d 5, quadrant 0
        (50, 50.5, EXCAVATOR, 10.0),  # straight up, d 0.5 -> floored to 1, angle pi / 2: quadrant 1
        (40, 50, REFINER, 10.0),      # d 10 exactly, angle pi: quadrant 2
        (50, 39.9, REFINER, 10.0),    # d 10.1: outside the radius
        (52, 48, REFINER, 10.0),      # (2, -2): quadrant 3
    ]
    env = scenario(ores, agents)
    obs = env.snapshot()["observations"][0]
    expected = np.zeros(20)
    expected[0] = 1 / 5
    expected[4 + 1] = 1.0
    expected[8 + 2] = 1 / 10
    expected[8 + 3] = 1 / math.sqrt(8)
    expected[12 + 3] = 4.0 / 4
    expected[12 + 0] = 3.0 / 1
    expected[16 + 3] = 5.0 / 10
    expected[16 + 1] = 2.0 / math.sqrt(50)
    np.testing.assert_allclose(obs, expected, rtol=1e-14, atol=0)


def test_empty_quadrants_read_the_configured_value():
    env = scenario([(50, 46, IRON, 4.0, 1.0)], [(50, 50, ROVER, 10.0), (53, 54, ROVER, 10.0)],
                   empty_quadrant_value=-1.0)
    obs = env.snapshot()["observations"][0]
    expected = np.full(20, -1.0)
    expected[0], expected[15] = 1 / 5, 1.0
    np.testing.assert_allclose(obs, expected, rtol=1e-14)


def test_refined_ores_are_hidden_from_the_sensors():
    ores = [(50, 50, IRON, 4.0, 8.0), (52, 50, CALCITE, 6.0, 1.0)]
    env = scenario(ores, full_team_at(50, 50), max_steps=10)
    iron_q0, calcite_q0 = 12, 16
    seen = []
    for _ in range(3):
        obs, *_ = step_all(env, STAY_WORK)
        seen.append((obs["rover_0"][iron_q0], obs["rover_0"][calcite_q0]))
    # the iron ore is seen at stages 1 and 2, gone once refined; the calcite one (never worked) stays.
    assert seen == [(4.0, 3.0), (4.0, 3.0), (0.0, 3.0)]


def test_utilities_with_and_without_stage_aware_utility():
    ores = [(50, 50, IRON, 4.0, 8.0), (50, 50, CALCITE, 6.0, 8.0), (90, 90, IRON, 7.0, 8.0)]
    agents = [(50, 50, ROVER), (50, 50, EXCAVATOR), (52, 50, REFINER)]
    for aware, expected in ((False, [0.7 * 4 + 0.3 * 6, 0.2 * 4 + 0.8 * 6, 0.5 * 4 + 0.5 * 6]),
                            (True, [0.7 * 4 + 0.3 * 6, 0.0, 0.0])):
        env = scenario(ores, agents, stage_aware_utility=aware)
        assert env.snapshot()["utilities"].tolist() == [0.0, 0.0, 0.0]  # zeros after reset
        _, _, _, _, infos = step_all(env, STAY_IDLE)
        got = [infos[a]["utility"] for a in ("rover_0", "excavator_0", "refiner_0")]
        np.testing.assert_allclose(got, expected, rtol=1e-14)


def test_stage_aware_utility_follows_the_stage():
    # three rovers mark the ore in step 1: from then on only excavators value it.
    env = scenario([(50, 50, IRON, 4.0, 8.0)], [(50, 50, ROVER)] * 3 + [(50, 50, EXCAVATOR)],
                   stage_aware_utility=True)
    _, _, _, _, infos = step_all(env, STAY_WORK)
    assert infos["rover_0"]["utility"] == 0.0
    assert infos["excavator_0"]["utility"] == pytest.approx(0.2 * 4.0)


@pytest.mark.parametrize("reward_mode", ["sparse", "increments"])
def test_rewards_sum_to_phi(reward_mode):
    ores = [(50, 50, IRON, 4.0, 8.0), (50, 50, CALCITE, 6.0, 8.0), (60, 50, CALCITE, 2.0, 8.0)]
    env = scenario(ores, full_team_at(50, 50), max_steps=8, reward_mode=reward_mode)
    total, per_step = np.zeros(2), []
    actions = [STAY_WORK] * 3 + [(1.0, 0.0, 1.0)] * 2 + [STAY_WORK] * 3  # refine two ores, then walk to the third
    for action in actions:
        _, rewards, _, _, infos = step_all(env, action)
        assert len({tuple(r) for r in rewards.values()}) == 1  # the same vector for every agent
        total += rewards["rover_0"]
        per_step.append(rewards["rover_0"].copy())
    phi = infos["rover_0"]["team_fitness"]
    assert phi.tolist() == pytest.approx([4.0, 2 * math.exp(-2 / 8)], rel=1e-12)
    np.testing.assert_allclose(total, phi, rtol=1e-12)
    if reward_mode == "sparse":
        assert all(not r.any() for r in per_step[:-1])
    else:
        assert per_step[2].tolist() == pytest.approx([4.0, math.exp(-1 / 8)])
