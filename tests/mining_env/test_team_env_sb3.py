"""The scalarised team view trains with stable-baselines3 PPO, as the README shows."""

import warnings

import gymnasium as gym
import numpy as np
from gymnasium.wrappers import FlattenObservation
from stable_baselines3 import PPO
from stable_baselines3.common.env_checker import check_env

from mining_env import LinearReward


def test_short_ppo_run_on_the_scalarised_view(tmp_path, monkeypatch):
    monkeypatch.setenv("SB3_LOGDIR", str(tmp_path))  # sb3's logger makes a folder; not in the shared /tmp
    team = gym.make("mining_env/CooperativeMiningC3-v0", reward_mode="increments")
    env = FlattenObservation(LinearReward(team, weights=(0.5, 0.5)))  # (16, 20) -> (320,) for MlpPolicy
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # sb3's checker finds nothing to warn about
        check_env(env, warn=True)
    model = PPO("MlpPolicy", env, n_steps=100, batch_size=50, n_epochs=2, seed=0, device="cpu", verbose=0)
    model.learn(total_timesteps=200)
    assert model.num_timesteps == 200
    assert len(model.ep_info_buffer) == 4  # 200 steps = 4 whole 50-step episodes, each logged
    assert all(info["l"] == 50 for info in model.ep_info_buffer)

    obs, _ = env.reset(seed=1)
    action, _ = model.predict(obs, deterministic=True)
    assert obs.shape == (320,) and action.shape == (16, 3) and np.all(np.abs(action) <= 1.0)
    _, reward, _, _, info = env.step(action)
    assert isinstance(reward, float) and reward == float(np.dot((0.5, 0.5), info["vector_reward"]))
