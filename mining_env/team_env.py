"""The Gymnasium view of cooperative mining: one centralised controller acts for the whole team.

``gym.make("mining_env/CooperativeMiningC3-v0")`` (or ``C4``) builds a :class:`CooperativeMiningTeamEnv`:

* observation ``Box(S, 20)`` float32: row ``i`` is agent ``i``'s 20 sensor values (agents in
  ``possible_agents`` order: rovers, excavators, refiners);
* action ``Box(-1, 1, (S, 3))`` float32: row ``i`` is agent ``i``'s ``(dx, dy, work)``;
* reward: the team's 2-vector ``(phi_0, phi_1)`` (float64), bounded by ``env.unwrapped.reward_space``, as
  MO-Gymnasium does; ``info["utilities"]`` holds the ``(S,)`` class utilities of the step, and the last step's
  info adds ``team_fitness``, ``ores_refined``, ``ores_refined_fraction`` and ``class_credits``.

Keyword arguments of ``gym.make`` are those of :func:`mining_env.parallel_env`: ``layout``, ``render_mode`` and
any :class:`~mining_env.config.MiningConfig` field. Single-objective libraries (stable-baselines3) need a
float reward: wrap the env in :class:`LinearReward`::

    env = LinearReward(gym.make("mining_env/CooperativeMiningC3-v0"), weights=(0.5, 0.5))
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle

from mining_env.config import ACT_DIM, N_OBJECTIVES, Layout
from mining_env.cooperative_mining import CooperativeMiningEnv, parallel_env


class CooperativeMiningTeamEnv(gym.Env, EzPickle):
    """The whole team as one agent: stacked observations and actions, the team's vector reward."""

    metadata = CooperativeMiningEnv.metadata

    def __init__(self, preset: str = "c3", layout: Layout | None = None, render_mode: str | None = None,
                 **config_overrides: Any):
        EzPickle.__init__(self, preset=preset, layout=layout, render_mode=render_mode, **config_overrides)
        self.parallel = parallel_env(preset, layout=layout, render_mode=render_mode, **config_overrides)
        self.render_mode = render_mode
        agents = self.parallel.possible_agents
        first = agents[0]
        s = len(agents)
        obs_space = self.parallel.observation_space(first)
        self.observation_space = spaces.Box(np.tile(obs_space.low, (s, 1)), np.tile(obs_space.high, (s, 1)),
                                            dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (s, ACT_DIM), np.float32)
        self.reward_space = self.parallel.reward_space(first)

    @property
    def config(self):
        return self.parallel.config

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        observations, _ = self.parallel.reset(seed=seed, options=options)
        return self._stack(observations), {}

    def step(self, action):
        action = np.asarray(action)
        if action.shape != self.action_space.shape:
            raise ValueError(f"action has shape {action.shape}: expected {self.action_space.shape} "
                             f"(one (dx, dy, work) row per agent, in possible_agents order)")
        agents = self.parallel.possible_agents
        observations, rewards, _, truncations, infos = self.parallel.step(dict(zip(agents, action)))
        first = agents[0]
        info = {key: value for key, value in infos[first].items() if key != "utility"}
        info["utilities"] = np.array([infos[a]["utility"] for a in agents])
        return self._stack(observations), rewards[first], False, truncations[first], info

    def _stack(self, observations: dict) -> np.ndarray:
        return np.stack([observations[a] for a in self.parallel.possible_agents])

    def snapshot(self) -> dict[str, Any]:
        return self.parallel.snapshot()

    def render(self):
        return self.parallel.render()

    def close(self):
        self.parallel.close()


class LinearReward(gym.Wrapper):
    """Scalarise the vector reward: ``reward = weights . (phi_0, phi_1)``; the vector stays in
    ``info["vector_reward"]``. Weights are any finite pair (``(1, 0)``: iron only; ``(0.5, 0.5)``: both)."""

    def __init__(self, env: gym.Env, weights=(0.5, 0.5)):
        super().__init__(env)
        weights = np.asarray(weights, dtype=np.float64)
        if weights.shape != (N_OBJECTIVES,) or not np.isfinite(weights).all():
            raise ValueError(f"weights={weights.tolist()!r} is invalid: expected {N_OBJECTIVES} finite numbers, "
                             "one per objective (phi_0 iron, phi_1 calcite)")
        self.weights = weights

    def step(self, action):
        observation, reward, terminated, truncated, info = self.env.step(action)
        info = {**info, "vector_reward": reward}
        return observation, float(self.weights @ reward), terminated, truncated, info
