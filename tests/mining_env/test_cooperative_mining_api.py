"""Official API checks, registration, determinism, fresh arrays, pickling, spaces, snapshot and rendering."""

import ast
import dataclasses
import inspect
import pickle
import re
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pettingzoo
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test

import mining_env
from mining_env import config as config_module
from mining_env import cooperative_mining
from mining_env import CooperativeMiningEnv, CooperativeMiningTeamEnv, LinearReward, make_config, parallel_env
from mining_env.config import fitness_bounds, layout_for_seed

C3_ID = "mining_env/CooperativeMiningC3-v0"


def random_actions(env, rng):
    return {a: rng.uniform(-1.2, 1.2, 3).astype(np.float32) for a in env.agents}


def rollout(env, seed, action_seed):
    """Every output of one whole episode, as a list of per-step tuples (reset first)."""
    rng = np.random.default_rng(action_seed)
    steps = [env.reset(seed=seed)]
    while env.agents:
        steps.append(env.step(random_actions(env, rng)))
    return steps


def assert_same(a, b, path="out"):
    if isinstance(a, dict):
        assert a.keys() == b.keys(), path
        for key in a:
            assert_same(a[key], b[key], f"{path}[{key!r}]")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same(x, y, f"{path}[{i}]")
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and np.array_equal(a, b), path
    else:
        assert a == b, path


@pytest.mark.parametrize("preset", ["c3", "c4"])
def test_pettingzoo_parallel_api_test(preset):
    parallel_api_test(parallel_env(preset), num_cycles=60)


def test_gymnasium_check_env_warns_only_about_the_vector_reward(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")  # check_env also opens the "human" mode
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(gym.make(C3_ID).unwrapped)
    messages = [str(w.message) for w in caught]
    assert messages and all("The reward returned by `step()` must be a float" in m for m in messages), messages


def test_gym_make_with_module_prefix_in_a_fresh_interpreter():
    code = ("import gymnasium as gym, sys; env = gym.make('mining_env:mining_env/CooperativeMiningC4-v0');"
            "obs, _ = env.reset(seed=1); print(obs.shape, env.action_space.shape, 'mining_env' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split("\n")[0] == "(18, 20) (18, 3) True"


def test_registered_ids_build_the_presets():
    for preset, env_id in [*mining_env.ENV_IDS.items(), ("c3", mining_env.DEFAULT_ENV_ID)]:
        team = gym.make(env_id, reward_mode="increments").unwrapped
        assert isinstance(team, CooperativeMiningTeamEnv)
        assert team.config == make_config(preset, reward_mode="increments")
        par = pettingzoo.make("parallel", env_id)
        assert isinstance(par, CooperativeMiningEnv) and par.config == make_config(preset)


def test_team_view_stacks_the_agents_and_returns_the_vector_reward():
    team = gym.make(C3_ID, max_steps=4).unwrapped
    par = parallel_env("c3", max_steps=4)
    obs, info = team.reset(seed=3)
    par_obs, _ = par.reset(seed=3)
    assert obs.shape == (16, 20) and obs.dtype == np.float32 and info == {}
    assert np.array_equal(obs, np.stack([par_obs[a] for a in par.possible_agents]))
    rng = np.random.default_rng(0)
    for t in range(4):
        action = rng.uniform(-1, 1, (16, 3)).astype(np.float32)
        obs, reward, terminated, truncated, info = team.step(action)
        par_obs, par_rewards, _, _, par_infos = par.step(dict(zip(par.possible_agents, action)))
        assert np.array_equal(obs, np.stack([par_obs[a] for a in par.possible_agents]))
        assert reward.shape == (2,) and reward.dtype == np.float64 and team.reward_space.contains(reward)
        assert np.array_equal(info["utilities"], [par_infos[a]["utility"] for a in par.possible_agents])
        assert terminated is False and truncated == (t == 3)
    assert set(info) == {"utilities", "team_fitness", "ores_refined", "ores_refined_fraction", "class_credits"}


def test_linear_reward_scalarises_with_its_weights():
    ores = [(50, 50), (50, 50)]
    layout = mining_env.Layout(ore_positions=ores, ore_types=[0, 1], ore_values=[4.0, 6.0], ore_radii=[5, 5],
                               agent_classes=[0, 0, 0, 1, 1, 1, 2, 2, 2], agent_starts=[(50, 50)] * 9,
                               obs_radii=[10] * 9)
    env = LinearReward(gym.make(C3_ID, layout=layout, max_steps=3), weights=(0.25, 2.0))
    env.reset(seed=0)
    work = np.tile([0.0, 0.0, 1.0], (9, 1)).astype(np.float32)
    for _ in range(3):
        _, reward, _, _, info = env.step(work)
    phi = np.array([4.0, np.exp(-1 / 8)])
    np.testing.assert_allclose(info["vector_reward"], phi, rtol=1e-12)
    assert isinstance(reward, float) and reward == pytest.approx(0.25 * phi[0] + 2.0 * phi[1], rel=1e-12)


@pytest.mark.parametrize("overrides", [{}, {"randomize_layout": True, "reward_mode": "increments"}])
def test_whole_episodes_are_deterministic_under_a_seed(overrides):
    first = rollout(parallel_env("c3", **overrides), seed=11, action_seed=5)
    second = rollout(parallel_env("c3", **overrides), seed=11, action_seed=5)
    assert len(first) == 51
    assert_same(first, second)
    env = parallel_env("c3", **overrides)  # the same env, reset again with the seed, repeats itself too
    rollout(env, seed=2, action_seed=1)
    assert_same(rollout(env, seed=11, action_seed=5), first)


def test_randomized_layouts_follow_the_seed():
    env = parallel_env("c3", randomize_layout=True)
    env.reset(seed=1)
    a = env.layout
    env.reset(seed=2)
    b = env.layout
    env.reset(seed=1)
    assert not np.array_equal(a.ore_positions, b.ore_positions)
    assert np.array_equal(env.layout.ore_positions, a.ore_positions)
    env.reset()  # unseeded: the generator goes on, a new layout
    assert not np.array_equal(env.layout.ore_positions, a.ore_positions)


def test_no_returned_array_or_dict_is_reused_between_steps():
    env = parallel_env("c3", reward_mode="increments")
    steps = rollout(env, seed=0, action_seed=0)  # keeps every output alive, so ids cannot be recycled
    arrays, dicts = [], []

    def collect(value, step):
        if isinstance(value, dict):
            dicts.append(value)
            for v in value.values():
                collect(v, step)
        elif isinstance(value, (list, tuple)):
            for v in value:
                collect(v, step)
        elif isinstance(value, np.ndarray):
            arrays.append((step, value))

    for t, outputs in enumerate(steps):
        collect(outputs, t)
    assert len({id(d) for d in dicts}) == len(dicts)
    for i, (t1, a) in enumerate(arrays):
        for t2, b in arrays[i + 1:]:
            if t1 != t2:
                assert not np.shares_memory(a, b), (t1, t2)


def test_spaces_are_stable_objects_and_contain_every_output():
    env = parallel_env("c3", reward_mode="increments")
    for agent in env.possible_agents:
        assert env.observation_space(agent) is env.observation_space(agent) is env.observation_spaces[agent]
        assert env.action_space(agent) is env.action_spaces[agent]
        assert env.reward_space(agent) is env.reward_spaces[agent]
    assert set(env.reward_spaces) == set(env.possible_agents)
    for outputs in rollout(env, seed=0, action_seed=3)[1:]:
        obs, rewards = outputs[0], outputs[1]
        for agent in env.possible_agents:
            assert env.observation_space(agent).contains(obs[agent])
            assert env.reward_space(agent).contains(rewards[agent])


def test_reward_spaces_bound_phi_by_the_layouts_best():
    sparse = parallel_env("c3").reward_space("rover_0")
    bound = fitness_bounds(layout_for_seed(make_config("c3")), make_config("c3"))
    assert sparse.shape == (2,) and sparse.dtype == np.float64
    np.testing.assert_array_equal(sparse.low, [0, 0])
    np.testing.assert_array_equal(sparse.high, bound)
    increments = parallel_env("c3", reward_mode="increments").reward_space("rover_0")
    np.testing.assert_array_equal(increments.low, [0, -bound[1]])
    random = parallel_env("c3", randomize_layout=True).reward_space("rover_0")
    assert random.high[0] == 8 * 8.0 and random.high[1] == pytest.approx(8 * np.exp(-1))


@pytest.mark.parametrize("factory", [lambda: parallel_env("c4", reward_mode="increments"),
                                     lambda: gym.make(C3_ID, max_steps=7).unwrapped])
def test_pickle_round_trip_rebuilds_the_same_env(factory):
    env = factory()
    env.reset(seed=4)
    clone = pickle.loads(pickle.dumps(env))
    assert type(clone) is type(env)
    assert clone.config == env.config
    assert_same(clone.reset(seed=4), env.reset(seed=4))


def test_snapshot_is_a_float64_copy_of_the_state():
    env = parallel_env("c3")
    obs, _ = env.reset(seed=0)
    snap = env.snapshot()
    assert set(snap) == {"positions", "stages", "observations", "utilities", "class_credits", "team_fitness", "t"}
    assert snap["positions"].shape == (16, 2) and snap["positions"].dtype == np.float64
    assert snap["stages"].shape == (16,) and snap["stages"].dtype == np.int64
    assert snap["observations"].shape == (16, 20) and snap["observations"].dtype == np.float64
    assert snap["utilities"].tolist() == [0.0] * 16 and snap["t"] == 0 and isinstance(snap["t"], int)
    assert np.array_equal(snap["positions"], env.layout.agent_starts)
    assert np.array_equal(snap["observations"].astype(np.float32), np.stack([obs[a] for a in env.agents]))
    snap["positions"][:] = -1.0  # a copy: the env does not see it
    env.step({a: np.zeros(3, np.float32) for a in env.agents})
    assert np.array_equal(env.snapshot()["positions"], env.layout.agent_starts)
    assert env.snapshot()["t"] == 1


def test_an_explicit_layout_is_the_truth():
    layout = layout_for_seed(make_config("c4", layout_seed=3))
    env = CooperativeMiningEnv(make_config("c3"), layout=layout)
    assert env.config == layout.config_for(make_config("c3"))
    assert env.config.composition == (6, 6, 6) and env.config.coupling == 3
    assert env.layout is layout and len(env.possible_agents) == 18


def test_rgb_array_frames_show_the_state():
    env = parallel_env("c3", render_mode="rgb_array", max_steps=3)
    assert parallel_env("c3").render() is None  # no render_mode: nothing drawn
    env.reset(seed=0)
    first = env.render()
    assert first.dtype == np.uint8 and first.ndim == 3 and first.shape[2] == 3
    assert len(np.unique(first.reshape(-1, 3), axis=0)) > 10  # ores, agents, legend: many colours
    env.step({a: np.array([1.0, 1.0, 0.0], np.float32) for a in env.agents})
    second = env.render()
    assert second.shape == first.shape and not np.array_equal(first, second)


def test_human_mode_shows_frames_in_a_pygame_window(monkeypatch):
    pytest.importorskip("pygame")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")  # a window without a display
    env = parallel_env("c3", render_mode="human", max_steps=2)
    env.reset(seed=0)
    assert env.render() is None
    env.step({a: np.zeros(3, np.float32) for a in env.agents})
    env.close()


def test_the_documentation_page_lists_every_config_field_with_its_a_mark():
    """Each MiningConfig field has a row in the env's docstring table, marked [A] iff config.py marks it."""
    tree = ast.parse(inspect.getsource(config_module.MiningConfig))
    body = tree.body[0].body
    marked = {}
    for node, doc in zip(body, body[1:]):
        if isinstance(node, ast.AnnAssign) and isinstance(doc, ast.Expr) and isinstance(doc.value, ast.Constant):
            marked[node.target.id] = "[A]" in doc.value.value
    assert set(marked) == {f.name for f in dataclasses.fields(mining_env.MiningConfig)}
    rows = {}
    for line in cooperative_mining.__doc__.splitlines():
        for name in re.findall(r"^\| (`\w+`(?:, `\w+`)*)", line):
            for field in re.findall(r"`(\w+)`", name):
                rows[field] = "[A]" in line
    assert rows == marked
