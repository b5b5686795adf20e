"""The engine's Gymnasium VectorEnv: registration, spaces, equality with the team view, autoreset modes."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.vector import AutoresetMode

import mining_env  # noqa: F401  (registers the ids)
from mining_env.vector_env import MiningVectorEnv

C3 = "mining_env/CooperativeMiningC3-v0"


def _team_envs(n, seed, **kwargs):
    envs = [gym.make(C3, **kwargs) for _ in range(n)]
    obs = np.stack([env.reset(seed=seed + i)[0] for i, env in enumerate(envs)])
    return envs, obs


def _actions(rng, n):
    return rng.uniform(-1, 1, (n, 16, 3)).astype(np.float32)


def test_make_vec_uses_the_vector_entry_point_with_batched_spaces():
    envs = gym.make_vec("mining_env/CooperativeMiningC4-v0", num_envs=3, vectorization_mode="vector_entry_point")
    assert isinstance(envs.unwrapped, MiningVectorEnv)
    assert envs.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert envs.single_observation_space.shape == (18, 20) and envs.observation_space.shape == (3, 18, 20)
    assert envs.action_space.shape == (3, 18, 3)
    assert envs.unwrapped.reward_space.shape == (2,)  # one sub-env's, MO-Gymnasium style
    assert envs.unwrapped.single_reward_space is envs.unwrapped.reward_space
    obs, infos = envs.reset(seed=1)
    assert envs.observation_space.contains(obs)
    obs, rewards, terminations, truncations, infos = envs.step(envs.action_space.sample())
    assert rewards.shape == (3, 2) and rewards.dtype == np.float64
    assert terminations.shape == truncations.shape == (3,) and not terminations.any()
    assert infos["utility"].shape == (3, 18)
    envs.close()


def test_mo_gymnasium_vector_wrappers_run_on_it_and_see_its_spaces_as_their_own():
    from mo_gymnasium.wrappers.vector import MORecordEpisodeStatistics, MOSyncVectorEnv

    kwargs = dict(max_steps=3, coupling=1, presence_only=True, reward_mode="increments")
    vec = gym.make_vec(C3, num_envs=4, vectorization_mode="vector_entry_point", **kwargs)
    envs = MORecordEpisodeStatistics(vec)  # reads the number of objectives as reward_space.shape[0]
    envs.reset(seed=0)
    total = np.zeros((4, 2))
    for _ in range(3):
        _, rewards, _, truncations, infos = envs.step(envs.action_space.sample())
        total += rewards
    assert truncations.all() and infos["_episode"].all() and infos["episode"]["l"].tolist() == [3] * 4
    np.testing.assert_allclose(infos["episode"]["r"], total, rtol=1e-6)
    np.testing.assert_allclose(total, infos["team_fitness"], rtol=1e-5, atol=1e-6)
    sync = MOSyncVectorEnv([lambda: gym.make(C3, **kwargs) for _ in range(4)])
    assert vec.unwrapped.reward_space == sync.reward_space  # one sub-env's Box((2,)), as MO-Gymnasium keeps it
    envs.close()
    sync.close()


@pytest.mark.parametrize("randomize", [False, True])
def test_matches_team_views_over_an_episode_and_the_next_step_autoreset(randomize):
    n, steps = 3, 6
    kwargs = dict(max_steps=steps, coupling=1, presence_only=True, reward_mode="increments",
                  randomize_layout=randomize)
    vec = gym.make_vec(C3, num_envs=n, vectorization_mode="vector_entry_point", dtype=torch.float64, **kwargs)
    obs, _ = vec.reset(seed=10)
    singles, want = _team_envs(n, 10, **kwargs)
    np.testing.assert_allclose(obs, want, rtol=1e-6, atol=1e-6)
    rng = np.random.default_rng(0)
    for t in range(steps):
        actions = _actions(rng, n)
        obs, rewards, _, truncations, infos = vec.step(actions)
        results = [env.step(a) for env, a in zip(singles, actions)]
        np.testing.assert_allclose(obs, np.stack([r[0] for r in results]), rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(rewards, np.stack([r[1] for r in results]), atol=1e-9)
        np.testing.assert_array_equal(truncations, [r[3] for r in results])
        np.testing.assert_allclose(infos["utility"], np.stack([r[4]["utilities"] for r in results]), atol=1e-9)
    assert truncations.all() and infos["_team_fitness"].all()
    for key in ("team_fitness", "ores_refined", "ores_refined_fraction", "class_credits"):
        np.testing.assert_allclose(infos[key], np.stack([r[4][key] for r in results]), atol=1e-9, err_msg=key)
    # NEXT_STEP: this step ignores the actions, restarts every episode, reward 0, not truncated.
    obs, rewards, _, truncations, infos = vec.step(_actions(rng, n))
    want = np.stack([env.reset()[0] for env in singles])
    np.testing.assert_allclose(obs, want, rtol=1e-6, atol=1e-6)
    assert not rewards.any() and not truncations.any() and "team_fitness" not in infos
    if randomize:  # a fresh layout per sub-env, as the team view draws it
        layouts = [env.unwrapped.parallel.layout for env in singles]
        np.testing.assert_array_equal(vec.unwrapped.engine.ore_values.numpy(),
                                      np.stack([lay.ore_values for lay in layouts]))


def test_next_step_autoreset_of_one_step_episodes():
    vec = MiningVectorEnv(2, max_steps=1)
    first, _ = vec.reset(seed=0)
    rng = np.random.default_rng(1)
    for _ in range(2):
        _, _, _, truncations, infos = vec.step(_actions(rng, 2))
        assert truncations.all() and infos["_team_fitness"].all()
        obs, rewards, _, truncations, infos = vec.step(_actions(rng, 2))  # the restart step ends nothing
        np.testing.assert_array_equal(obs, first)
        assert not rewards.any() and not truncations.any() and "team_fitness" not in infos


def test_same_step_autoreset_returns_the_first_observation_and_keeps_the_last_in_infos():
    vec = MiningVectorEnv(2, max_steps=3, autoreset_mode="SameStep")
    first, _ = vec.reset(seed=0)
    rng = np.random.default_rng(1)
    for _ in range(2):
        vec.step(_actions(rng, 2))
    last_actions = _actions(rng, 2)
    engine_last = vec.engine
    obs, rewards, _, truncations, infos = vec.step(last_actions)
    assert truncations.all() and infos["_final_obs"].all()
    np.testing.assert_array_equal(obs, first)  # fixed layout: the new episode starts where the first did
    assert not np.array_equal(infos["final_obs"][0], first[0])
    assert infos["final_info"]["_team_fitness"].all()
    assert engine_last.t.tolist() == [0, 0]


def test_disabled_autoreset_and_masked_reset():
    vec = MiningVectorEnv(2, max_steps=2, autoreset_mode=AutoresetMode.DISABLED)
    first, _ = vec.reset(seed=0)
    rng = np.random.default_rng(2)
    for _ in range(2):
        vec.step(_actions(rng, 2))
    with pytest.raises(RuntimeError, match=r"episode\(s\) \[0, 1\] that already reached max_steps=2"):
        vec.step(_actions(rng, 2))
    obs, _ = vec.reset(options={"reset_mask": np.array([True, False])})
    np.testing.assert_array_equal(obs[0], first[0])
    assert vec.engine.t.tolist() == [0, 2]
    with pytest.raises(RuntimeError, match=r"episode\(s\) \[1\]"):
        vec.step(_actions(rng, 2))


@pytest.mark.parametrize("kwargs, match", [
    (dict(num_envs=0), "num_envs"),
    (dict(render_mode="human"), "render_mode"),
    (dict(autoreset_mode="sometimes"), "autoreset_mode"),
    (dict(coupling=0), "coupling"),
    (dict(composition=(2, 7, 7)), "class rover has 2 agent"),
])
def test_bad_arguments_raise(kwargs, match):
    args = dict(num_envs=2)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        MiningVectorEnv(**args)


def test_bad_actions_and_step_before_reset_raise():
    vec = MiningVectorEnv(2)
    with pytest.raises(RuntimeError, match="reset"):
        vec.step(np.zeros((2, 16, 3)))
    vec.reset(seed=0)
    with pytest.raises(ValueError, match=r"\(2, 16, 3\)"):
        vec.step(np.zeros((16, 3)))


def test_one_seed_per_sub_env_equals_the_integer_seed():
    def first_obs(seed):
        vec = gym.make_vec(C3, num_envs=3, vectorization_mode="vector_entry_point", randomize_layout=True)
        return vec.reset(seed=seed)[0]

    assert np.array_equal(first_obs([7, 8, 9]), first_obs(7))
    assert not np.array_equal(first_obs([7, 8, 9]), first_obs([9, 8, 7]))
