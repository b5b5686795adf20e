"""stable-baselines3's PPO on the batched engine, with the spec 2 actor as its policy (MO-AIM's and MRL's islands).

The policy (:class:`ActorPolicy`) is SB3's ``ActorCriticPolicy`` with ``net_arch=dict(pi=[64, 64, 64],
vf=[64, 64, 64])`` and ``activation_fn=nn.ReLU``, and one change: the Gaussian's mean is
``tanh(action_net(latent_pi))``. Its actor, ``mlp_extractor.policy_net`` (``20 -> 64 -> 64 -> 64``, ReLU after each
layer) then ``action_net`` (``64 -> 3``) then tanh, is exactly ``moiim.policy.Actor`` (spec 2): the deterministic
action (``predict(obs, deterministic=True)``) is the actor's output, and the actor's weights are a
``moiim.policy`` flat vector both ways (:func:`actor_vector`, :func:`load_actor_vector`), so that a policy that
PPO improved plays on the mainland's engine as it is. Why not SB3's own options: ``squash_output=True`` is only
allowed with gSDE and squashes the *sample* (a tanh-Gaussian, whose log-probability SB3 then corrects); a tanh on
the mean keeps SB3's plain ``DiagGaussianDistribution`` and its learnt, state-independent ``log_std`` [A]
(``log_std_init`` sets it; a sample is ``tanh(mean) + std * eps``, clipped to ``[-1, 1]`` by SB3 before the env
step, as it does for every Box action). The value network is SB3's, separate from the actor.

:class:`AgentVecEnv` is the SB3 ``VecEnv`` of spec 4.2: ``B`` episodes on one ``BatchedMiningEngine``, one
sub-environment per agent slot that learns (all agents of the island's class, in every episode), so that
``B * slots`` transitions come out of one tensor step. Rewards come from a function of the step (the class
utility for MO-AIM; MRL's mixed reward). All episodes end together at ``max_steps``: SB3 then gets
``TimeLimit.truncated`` and the last observation (``terminal_observation``) in every sub-env's info, bootstraps
the value there as it does for any time limit, and the engine starts the next episodes. Frames: one per episode
per engine step (``frames`` counts them), i.e. ``B`` per ``VecEnv`` step, whatever the number of sub-envs.

Randomness: SB3 draws from the global generators (``torch``'s for action samples and initial weights, ``numpy``'s
for minibatch permutations). :func:`seeded` runs a block with all three global generators (``random``, ``numpy``,
``torch``) seeded from a key, and restores them afterwards: every SB3 call of a learner runs inside it, keyed by
``(seed, what, counter)``. A learner's SB3 randomness is then a function of its seed and position in the run,
nothing that happens elsewhere in the process changes it, and a resumed run needs no generator state of SB3's
(only weights and, where they persist, optimiser moments: torch ``state_dict``s).
"""

from __future__ import annotations

import contextlib
import random
from dataclasses import dataclass
from typing import Any, Callable, Iterator, Sequence

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.distributions import DiagGaussianDistribution
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.vec_env import VecEnv
from torch import nn

from mining_env.config import ACT_DIM, OBS_DIM
from mining_env.engine import BatchedMiningEngine
from moiim.policy import HIDDEN_SIZES, n_parameters
from moiim.run.config import RunConfig, check_number
from moiim.validation import check, is_int

# -- the policy ---------------------------------------------------------------------------------------------------
POLICY_KWARGS: dict[str, Any] = {"net_arch": {"pi": list(HIDDEN_SIZES), "vf": list(HIDDEN_SIZES)},
                                 "activation_fn": nn.ReLU}
"""``policy_kwargs`` that make SB3's actor the spec 2 actor (with :class:`ActorPolicy`)."""


class ActorPolicy(ActorCriticPolicy):
    """SB3's actor-critic with the Gaussian's mean ``tanh(action_net(latent_pi))``: the spec 2 actor plus noise."""

    def _get_action_dist_from_latent(self, latent_pi: torch.Tensor):
        if not isinstance(self.action_dist, DiagGaussianDistribution):
            raise ValueError("ActorPolicy needs a Box action space and no gSDE (a diagonal Gaussian)")
        return self.action_dist.proba_distribution(torch.tanh(self.action_net(latent_pi)), self.log_std)


def _actor_parameters(policy: ActorCriticPolicy) -> list[nn.Parameter]:
    """The actor's parameters in ``moiim.policy`` order: each layer's weight then bias, input layer first."""
    layers = [m for m in policy.mlp_extractor.policy_net if isinstance(m, nn.Linear)] + [policy.action_net]
    return [p for layer in layers for p in (layer.weight, layer.bias)]


def actor_vector(policy: ActorCriticPolicy) -> torch.Tensor:
    """The SB3 policy's actor as a ``moiim.policy`` flat ``(D,)`` float32 vector (a copy)."""
    return nn.utils.parameters_to_vector(_actor_parameters(policy)).detach().to(torch.float32).clone()


def load_actor_vector(policy: ActorCriticPolicy, vector: torch.Tensor) -> None:
    """Set the SB3 policy's actor to the ``moiim.policy`` flat ``vector`` (the value network is not touched)."""
    vector = torch.as_tensor(vector)
    if vector.shape != (n_parameters(),):
        raise ValueError(f"vector has shape {tuple(vector.shape)}; expected ({n_parameters()},), a spec 2 actor")
    with torch.no_grad():
        nn.utils.vector_to_parameters(vector.detach().to(policy.log_std.dtype).clone(), _actor_parameters(policy))


# -- randomness ---------------------------------------------------------------------------------------------------
def key_seed(*key: int) -> int:
    """A 32-bit seed from a tuple of non-negative integers (``numpy.random.SeedSequence``)."""
    return int(np.random.SeedSequence([int(k) for k in key]).generate_state(1)[0])


@contextlib.contextmanager
def seeded(*key: int) -> Iterator[None]:
    """Run the block with ``random``, ``numpy.random`` and ``torch``'s CPU generator seeded from ``key``; restore
    all three afterwards, so that the block neither depends on nor changes anyone else's draws."""
    seed = key_seed(*key)
    python_state, numpy_state = random.getstate(), np.random.get_state()
    with torch.random.fork_rng(devices=[]):
        random.seed(seed)
        np.random.seed(seed)
        torch.manual_seed(seed)
        try:
            yield
        finally:
            random.setstate(python_state)
            np.random.set_state(numpy_state)


# -- the VecEnv ---------------------------------------------------------------------------------------------------
Reward = Callable[[BatchedMiningEngine, torch.Tensor, torch.Tensor], torch.Tensor]
"""``reward(engine, team_reward (B, 2), utility (B, S)) -> (B, S)``, called after each engine step."""


def utility_reward(engine: BatchedMiningEngine, team_reward: torch.Tensor, utility: torch.Tensor) -> torch.Tensor:
    """The class utility (eq. 9) of each agent: MO-AIM's island reward."""
    return utility


class AgentVecEnv(VecEnv):
    """One SB3 sub-environment per learning agent slot of every episode of ``engine`` (row-major: episode, then
    slot). ``actions`` of the other slots (``others(obs (B, S, 20)) -> (B, S, 3)``; default: idle, all zeros)."""

    def __init__(self, engine: BatchedMiningEngine, slots: Sequence[int], reward: Reward = utility_reward,
                 others: Callable[[torch.Tensor], torch.Tensor] | None = None):
        self.engine = engine
        self.slots = torch.as_tensor(list(slots), dtype=torch.int64)
        if len(self.slots) == 0 or self.slots.min() < 0 or self.slots.max() >= engine.n_agents:
            raise ValueError(f"slots={list(slots)} is invalid: expected slot indices in [0, {engine.n_agents})")
        self.reward, self.others = reward, others
        self.frames = 0
        observation_space = gym.spaces.Box(-np.inf, np.inf, (OBS_DIM,), np.float32)
        action_space = gym.spaces.Box(-1.0, 1.0, (ACT_DIM,), np.float32)
        self.render_mode = None
        super().__init__(engine.batch_size * len(self.slots), observation_space, action_space)
        self._obs: torch.Tensor | None = None
        self._actions: np.ndarray | None = None

    def _learner_obs(self, obs: torch.Tensor) -> np.ndarray:
        return obs[:, self.slots].reshape(-1, OBS_DIM).to(torch.float32).cpu().numpy()

    def reset(self) -> np.ndarray:
        self._obs = self.engine.reset()
        return self._learner_obs(self._obs)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        engine, b = self.engine, self.engine.batch_size
        own = torch.as_tensor(np.asarray(self._actions), dtype=engine.dtype, device=engine.device)
        if self.others is None:
            actions = torch.zeros(b, engine.n_agents, ACT_DIM, dtype=engine.dtype, device=engine.device)
        else:
            actions = self.others(self._obs).to(engine.dtype)
        actions[:, self.slots] = own.reshape(b, len(self.slots), ACT_DIM)
        obs, team_reward, utility, truncated = engine.step(actions)
        self.frames += b
        rewards = self.reward(engine, team_reward, utility)[:, self.slots].reshape(-1).double().cpu().numpy()
        learner_obs = self._learner_obs(obs)
        if bool(truncated.all()):  # every episode ends at max_steps, together
            infos = [{"terminal_observation": o, "TimeLimit.truncated": True} for o in learner_obs]
            dones = np.ones(self.num_envs, dtype=bool)
            self._obs = engine.reset()
            learner_obs = self._learner_obs(self._obs)
        else:
            infos = [{} for _ in range(self.num_envs)]
            dones = np.zeros(self.num_envs, dtype=bool)
            self._obs = obs
        return learner_obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        pass

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self, attr_name)] * len(list(self._get_indices(indices)))

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        raise AttributeError(f"AgentVecEnv has no per-sub-env method {method_name!r}")

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * len(list(self._get_indices(indices)))


# -- PPO ------------------------------------------------------------------------------------------------------------
def make_ppo(env: VecEnv, n_steps: int, minibatches: int, settings: dict[str, Any], log_std_init: float,
             key: Sequence[int]) -> PPO:
    """SB3's ``PPO`` with :class:`ActorPolicy` on ``env``: rollouts of ``n_steps`` per sub-env, ``minibatches``
    minibatches per epoch, ``settings`` its other keyword arguments (``learning_rate``, ``n_epochs``, ...); its
    initial weights drawn under :func:`seeded` ``(*key)``; SB3's logger writes nowhere."""
    buffer = n_steps * env.num_envs
    with seeded(*key):
        model = PPO(ActorPolicy, env, n_steps=n_steps, batch_size=max(2, buffer // minibatches), seed=None,
                    device="cpu", verbose=0, policy_kwargs={**POLICY_KWARGS, "log_std_init": log_std_init},
                    **settings)
    model.set_logger(Logger(folder=None, output_formats=[]))
    return model


def reset_exploration(model: PPO, log_std_init: float) -> None:
    """A fresh Adam (its moments belonged to the actor it last trained) and ``log_std = log_std_init``."""
    policy = model.policy
    with torch.no_grad():
        policy.log_std.fill_(log_std_init)
    policy.optimizer = policy.optimizer_class(policy.parameters(), lr=model.lr_schedule(1.0),
                                              **policy.optimizer_kwargs)


# -- the PPO fields of a learner's config -----------------------------------------------------------------------------
@dataclass(frozen=True)
class PolicyGradientConfig(RunConfig):
    """The fields of SB3's PPO that MO-AIM's and MRL's configs share (SB3's defaults unless marked [A])."""

    rollout_episodes: int = 32
    """Episodes played side by side in one PPO rollout: its ``VecEnv`` has one sub-env per learning agent of
    each (``n_steps`` is the episode length ``T``, so every rollout is whole episodes). [A]"""
    ppo_learning_rate: float = 3e-4
    """Adam's step size (SB3's default)."""
    ppo_epochs: int = 4
    """Passes over each rollout (SB3's default is 10; 4 keeps training a few thousand frames a second on one core,
    where the islands' rollouts are one engine step for every agent of 32 episodes). [A]"""
    ppo_minibatches: int = 4
    """Minibatches per pass (``batch_size = n_steps * n_envs // ppo_minibatches``; SB3's default is a fixed 64,
    which would be 150 minibatches a pass here). [A]"""
    ppo_gamma: float = 0.99
    """Discount (SB3's default)."""
    ppo_gae_lambda: float = 0.95
    """GAE's lambda (SB3's default)."""
    ppo_clip_range: float = 0.2
    """PPO's clipping (SB3's default)."""
    ppo_ent_coef: float = 0.0
    """Entropy bonus (SB3's default)."""
    ppo_vf_coef: float = 0.5
    """Value loss weight (SB3's default)."""
    ppo_max_grad_norm: float = 0.5
    """Gradient norm clip (SB3's default)."""
    ppo_log_std_init: float = -0.5
    """Initial log std of the Gaussian around the actor's action (SB3's default 0, std 1, is the whole action
    range). [A]"""

    def __post_init__(self) -> None:
        super().__post_init__()
        owner = type(self).__name__
        for name in ("rollout_episodes", "ppo_epochs", "ppo_minibatches"):
            value = getattr(self, name)
            check(owner, name, value, is_int(value) and value >= 1, "expected an integer >= 1")
        check_number(owner, "ppo_learning_rate", self.ppo_learning_rate, 0.0)
        for name in ("ppo_gamma", "ppo_gae_lambda"):
            value = getattr(self, name)
            check(owner, name, value, isinstance(value, (int, float)) and not isinstance(value, bool)
                  and 0.0 <= value <= 1.0, "expected a number in [0, 1]")
        check_number(owner, "ppo_clip_range", self.ppo_clip_range, 0.0)
        for name in ("ppo_ent_coef", "ppo_vf_coef"):
            check_number(owner, name, getattr(self, name), 0.0, strict=False)
        check_number(owner, "ppo_max_grad_norm", self.ppo_max_grad_norm, 0.0)
        check_number(owner, "ppo_log_std_init", self.ppo_log_std_init, -20.0)

    def ppo_settings(self) -> dict[str, Any]:
        """The keyword arguments of SB3's ``PPO`` that these fields set (see :func:`make_ppo`)."""
        return {"learning_rate": self.ppo_learning_rate, "n_epochs": self.ppo_epochs, "gamma": self.ppo_gamma,
                "gae_lambda": self.ppo_gae_lambda, "clip_range": self.ppo_clip_range, "ent_coef": self.ppo_ent_coef,
                "vf_coef": self.ppo_vf_coef, "max_grad_norm": self.ppo_max_grad_norm}
