"""mining_env.torchrl_env: TorchRL's own spec check, the groups, a known-answer reward, and parity with the
PettingZoo env on seeded actions."""

import math

import numpy as np
import pytest
import torch

pytest.importorskip("torchrl", reason="the marl extra (pip install -e '.[marl]')")
from torchrl.envs.utils import check_env_specs  # noqa: E402

from mining_env import parallel_env  # noqa: E402
from mining_env.config import Layout, fitness_bounds, layout_for_seed, make_config  # noqa: E402
from mining_env.torchrl_env import MiningTorchRLEnv, state_size, state_stages  # noqa: E402


def test_the_specs_pass_torchrls_check_and_group_the_agents_by_class():
    config = make_config("c3-wholemap")
    env = MiningTorchRLEnv(config, layout_for_seed(config), num_envs=4, weights=(0.5, 0.5))
    check_env_specs(env)
    assert env.group_map == {"rover": [f"rover_{i}" for i in range(6)],
                             "excavator": [f"excavator_{i}" for i in range(5)],
                             "refiner": [f"refiner_{i}" for i in range(5)]}
    assert env.observation_spec["rover", "observation"].shape == (4, 6, 20)
    assert env.action_spec["refiner", "action"].shape == (4, 5, 3)
    assert env.observation_spec["state"].shape == (4, state_size(16, 16)) == (4, 2 * 16 + 3 * 16 + 1)
    rollout = env.rollout(60, break_when_any_done=True)
    assert rollout.shape == (4, 50)  # truncated at T = 50, never terminated
    assert rollout["next", "done"][:, -1].all() and not rollout["next", "done"][:, :-1].any()
    assert not rollout["next", "terminated"].any()


def test_a_team_on_its_ore_is_rewarded_w_dot_dphi_norm_on_the_step_it_refines():
    # coupling 1, one agent of each class standing on the one iron ore, all working: marked at step 1, extracted
    # at 2, refined at 3; Phi_norm goes from (0, 0) to (1, 0), so the reward is w_0 at step 3 only.
    layout = Layout(ore_positions=[(50, 50)], ore_types=[0], ore_values=[5.0], ore_radii=[8.0],
                    agent_classes=[0, 1, 2], agent_starts=[(50, 50)] * 3, obs_radii=[12.0] * 3)
    env = MiningTorchRLEnv(make_config("c1"), layout, num_envs=2, weights=(0.75, 0.25))
    td = env.reset()
    rewards = []
    for _ in range(4):
        for group in env.group_map:
            td[group, "action"] = torch.tensor([0.0, 0.0, 1.0]).expand(2, 1, 3).clone()
        td = env.step(td)
        rewards.append(td["next", "rover", "reward"][:, 0, 0].tolist())
        td = td["next"]
    assert rewards == [[0.0, 0.0], [0.0, 0.0], [0.75, 0.75], [0.0, 0.0]]
    assert td["state"][0, -1].item() == pytest.approx(4 / 50)  # the step, over T
    assert td["state"][0, 6 + 2:6 + 3].tolist() == [1.0]  # the ore's stage (3) over 3
    assert state_stages(td["state"], 3, 1).tolist() == [[3], [3]] == env.engine.stages.tolist()


def test_seeded_actions_give_the_pettingzoo_envs_observations_and_rewards():
    config = make_config("c3", layout_seed=2)
    layout = layout_for_seed(config)
    weights, utility_coef = (0.3, 0.7), 0.1
    env = MiningTorchRLEnv(config, layout, num_envs=1, weights=weights, utility_coef=utility_coef)
    reference = parallel_env("c3", layout=layout, reward_mode="increments")
    observations, _ = reference.reset(seed=0)
    bounds = fitness_bounds(layout, config)
    td = env.reset()
    rng = np.random.default_rng(0)
    slots = {group: env.group_map[group] for group in env.group_map}
    for _ in range(config.max_steps):
        for group, names in slots.items():
            np.testing.assert_allclose(td[group, "observation"][0].numpy(),
                                       np.stack([observations[name] for name in names]), atol=2e-3, rtol=1e-5)
        actions = {name: rng.uniform(-1, 1, 3).astype(np.float32) for name in reference.agents}
        for group, names in slots.items():
            td[group, "action"] = torch.from_numpy(np.stack([actions[name] for name in names]))[None]
        td = env.step(td)
        observations, rewards, _, _, infos = reference.step(actions)
        for group, names in slots.items():
            expected = [sum(w * r / b for w, r, b in zip(weights, rewards[name], bounds) if b > 0)
                        + utility_coef * infos[name]["utility"] for name in names]
            np.testing.assert_allclose(td["next", group, "reward"][0, :, 0].numpy(), expected, atol=1e-4)
        td = td["next"]
    assert td["done"].all() and not reference.agents
    assert math.isclose(float(env.engine.team_fitness[0, 0]), float(infos["rover_0"]["team_fitness"][0]),
                        abs_tol=1e-4)
