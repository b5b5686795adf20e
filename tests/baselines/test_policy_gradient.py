"""SB3's PPO with the spec 2 actor on the batched engine (baselines.policy_gradient): the actor round-trips to
moiim.policy vectors, the VecEnv's steps and frames, the seeding that makes PPO exact, PPO raising the utility."""

import random

import numpy as np
import pytest
import torch
from torch import nn

from baselines.behaviour import describe
from baselines.policy_gradient import AgentVecEnv, PolicyGradientConfig, actor_vector, load_actor_vector, \
    make_ppo, reset_exploration, seeded
from mining_env.config import Layout, make_config
from mining_env.engine import BatchedMiningEngine
from moiim.evaluation import TeamEvaluator
from moiim.policy import PolicyStack, n_parameters, random_vectors, vector_to_actor

CONFIG = make_config("c3").replace(allow_unreachable=True)
# Three rovers beside an iron ore they see (10 away, within their 12) but do not stand in (radius 4).
SMALL = Layout(ore_positions=[(60, 50), (10, 90)], ore_types=[0, 1], ore_values=[5.0, 3.0], ore_radii=[4.0, 4.0],
               agent_classes=[0, 0, 0], agent_starts=[(50, 50), (50, 52), (50, 48)], obs_radii=[12.0] * 3)
SETTINGS = {"learning_rate": 1e-3, "n_epochs": 4}


def small_ppo(episodes=16, key=(0, 1)):
    env = AgentVecEnv(BatchedMiningEngine(CONFIG, SMALL, batch_size=episodes), range(3))
    return make_ppo(env, 50, 4, SETTINGS, -0.5, key), env


def test_the_sb3_actor_is_the_spec_2_actor_and_round_trips_to_a_flat_vector():
    model, _ = small_ppo(episodes=2)
    layers = [m for m in model.policy.mlp_extractor.policy_net] + [model.policy.action_net]
    assert [type(m) for m in layers] == [nn.Linear, nn.ReLU] * 3 + [nn.Linear]
    assert [(m.in_features, m.out_features) for m in layers if isinstance(m, nn.Linear)] == \
        [(20, 64), (64, 64), (64, 64), (64, 3)]
    vector = random_vectors(1, torch.Generator().manual_seed(3), scale=5.0)[0]
    load_actor_vector(model.policy, vector)
    assert torch.equal(actor_vector(model.policy), vector)
    obs = torch.rand(40, 20, generator=torch.Generator().manual_seed(4)) * 3
    deterministic = torch.as_tensor(model.policy.predict(obs.numpy(), deterministic=True)[0])
    torch.testing.assert_close(deterministic, vector_to_actor(vector)(obs).detach(), rtol=0, atol=1e-6)
    stacked = PolicyStack.from_vectors(vector[None].expand(40, -1))(obs[:, None])[:, 0]
    # batched matmuls sum in another order: float32 rounding of pre-activations in the hundreds, not a layout error
    torch.testing.assert_close(deterministic, stacked, rtol=1e-4, atol=1e-4)
    assert (deterministic.abs() <= 1).all()  # tanh output; the Gaussian's noise is around it
    with pytest.raises(ValueError, match="spec 2 actor"):
        load_actor_vector(model.policy, torch.zeros(n_parameters() - 1))


def test_the_vecenv_has_a_sub_env_per_agent_and_episode_and_counts_one_frame_per_episode_step():
    engine = BatchedMiningEngine(CONFIG, SMALL, batch_size=4)
    env = AgentVecEnv(engine, [0, 2])
    assert env.num_envs == 8
    obs = env.reset()
    assert obs.shape == (8, 20) and obs.dtype == np.float32
    twin = BatchedMiningEngine(CONFIG, SMALL, batch_size=4)
    twin.reset()
    rng = np.random.default_rng(0)
    for t in range(50):
        actions = rng.uniform(-1, 1, size=(8, 3)).astype(np.float32)
        full = torch.zeros(4, 3, 3)
        full[:, [0, 2]] = torch.as_tensor(actions).reshape(4, 2, 3)  # slot 1 idles
        twin_obs, _, utility, _ = twin.step(full)
        obs, rewards, dones, infos = env.step(actions)
        np.testing.assert_array_equal(rewards, utility[:, [0, 2]].reshape(-1).numpy())
        if t < 49:
            assert not dones.any() and np.array_equal(obs, twin_obs[:, [0, 2]].reshape(8, 20).numpy())
    assert dones.all() and all(info["TimeLimit.truncated"] for info in infos)
    np.testing.assert_array_equal(np.stack([i["terminal_observation"] for i in infos]),
                                  twin_obs[:, [0, 2]].reshape(8, 20).numpy())
    assert np.array_equal(obs, env.reset())  # the next episodes started from the layout's starts
    assert env.frames == 4 * 50 and int(engine.t.max()) == 0


def test_seeded_blocks_repeat_exactly_and_leave_the_global_generators_alone():
    torch.manual_seed(123)
    np.random.seed(123)
    random.seed(123)
    before = (torch.get_rng_state(), np.random.get_state()[1].copy(), random.getstate())
    with seeded(7, 1):
        a = (torch.rand(3), np.random.rand(3), random.random())
    with seeded(7, 1):
        b = (torch.rand(3), np.random.rand(3), random.random())
    with seeded(7, 2):
        c = torch.rand(3)
    assert torch.equal(a[0], b[0]) and np.array_equal(a[1], b[1]) and a[2] == b[2] and not torch.equal(a[0], c)
    assert torch.equal(torch.get_rng_state(), before[0]) and np.array_equal(np.random.get_state()[1], before[1])
    assert random.getstate() == before[2]


def test_ppo_raises_the_class_utility_on_a_small_task_and_is_exact_under_seeded():
    vector = random_vectors(1, torch.Generator().manual_seed(0))[0]
    assert describe(CONFIG, SMALL, vector[None]).utility[0] == 0  # the random actor never reaches the ore
    products = []
    for _ in range(2):
        model, env = small_ppo()
        load_actor_vector(model.policy, vector)
        reset_exploration(model, -0.5)
        for k in range(6):
            with seeded(0, k):
                model.learn(50 * env.num_envs)
        products.append(actor_vector(model.policy))
        assert env.frames == 6 * 50 * 16  # every step of every episode of every rollout
    assert torch.equal(products[0], products[1])
    utility = describe(CONFIG, SMALL, products[0][None]).utility[0]
    assert utility > 100  # of at most 0.7 * 5 * 50 = 175 per rover: it walks into the ore and stays
    # and it plays on the mainland's engine as it is: a team of the product refines nothing here, but moves alike
    team = TeamEvaluator(CONFIG, SMALL).evaluate(np.array([[0, 0, 0]]), products[0][None].expand(3, -1),
                                                 record=True)
    torch.testing.assert_close(team.rollout.utility.sum(dim=1).mean().double(),
                               torch.tensor(utility, dtype=torch.float64), rtol=1e-5, atol=1e-4)


def test_reset_exploration_gives_a_fresh_adam_and_the_initial_noise():
    model, env = small_ppo(episodes=2)
    with seeded(0, 0):
        model.learn(50 * env.num_envs)
    assert model.policy.optimizer.state and not torch.all(model.policy.log_std == -0.5)
    reset_exploration(model, -0.5)
    assert not model.policy.optimizer.state and torch.all(model.policy.log_std == -0.5)
    assert model.policy.optimizer.param_groups[0]["lr"] == SETTINGS["learning_rate"]


@pytest.mark.parametrize("field, value, words", [
    ("rollout_episodes", 0, "integer >= 1"), ("ppo_epochs", 1.5, "integer >= 1"), ("ppo_minibatches", 0, ">= 1"),
    ("ppo_learning_rate", 0, "> 0"), ("ppo_gamma", 1.5, r"\[0, 1\]"), ("ppo_clip_range", -0.1, "> 0"),
    ("ppo_ent_coef", -1, ">= 0"), ("ppo_log_std_init", float("nan"), "finite")])
def test_bad_ppo_values_are_clear_errors(field, value, words):
    with pytest.raises(ValueError, match=rf"PolicyGradientConfig\.{field}=.*{words}"):
        PolicyGradientConfig(**{field: value})

