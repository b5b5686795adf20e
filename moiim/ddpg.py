"""DDPG on an island's replay buffer, with the class utility as the reward (paper 3.2.3, alg. 4 line 6).

The island reinforces its class's own preferences: DDPG (Lillicrap et al. 2015) samples minibatches of the
mainland's transitions ``(s, a, s', u)`` from the class buffer and trains a deterministic actor to maximise the
discounted sum of the dense utility ``u`` (eq. 9). It learns entirely offline: it never steps an environment,
so it costs no frames.

Why our own code and not stable-baselines3's DDPG: SB3's ``learn()`` collects its own experience from an env
into its own replay buffer; training from an external buffer of trajectories would mean a fake env, copying
transitions into SB3's buffer every generation, and writing the island's policy vector into SB3's actor,
target actor and optimiser by hand, around an actor whose module layout is not :class:`moiim.policy.Actor`.
The update itself is twenty lines (CleanRL's ``ddpg_continuous_action.py`` is the model), so it is written here
against :class:`moiim.buffers.TrajectoryBuffer` and :class:`moiim.policy.Actor` directly.

Networks: the actor is :class:`moiim.policy.Actor` (20 -> 64 -> 64 -> 64 -> 3, tanh). The critic ``Q(s, a)``
takes ``[s, a]`` (23 values) through 3 hidden ReLU layers of 64 (paper 4.2.2) to one value (the paper says
"three output neurons" for both networks; a Q-value of one scalar reward is one number).

The update (CleanRL's, without exploration noise since nothing is collected, and with the actor updated at every
step as in the original DDPG; CleanRL updates it every other step):

    y = u + gamma * (1 - done) * Q'(s', pi'(s'))       critic: minimise (Q(s, a) - y)^2
    actor: maximise Q(s, pi(s))                         targets: p' <- tau p + (1 - tau) p'

``done`` is 0 everywhere by default: the env truncates at ``T`` and never terminates, and an actor that does
not see the time cannot tell the last step from any other, so the value is bootstrapped through the end, as
Gymnasium's truncation semantics ask (``end_is_terminal=True`` stops the backup at ``t = T - 1`` instead).
No target policy smoothing, clipped double Q or delayed actor updates: those are TD3.

``action_l2`` (0 by default) adds a penalty on the actor's squared actions, as the DDPG of HER does.

Defaults [A] (the paper gives none): ``gamma = 0.95`` (a horizon of about 20 steps: an agent at full speed
crosses the map in 20 steps, and an episode is 50, so a longer horizon would mostly value states past the end);
``tau = 0.005``, Adam ``lr = 3e-4`` for both networks and minibatches of 256 (CleanRL's DDPG).

Use: one :class:`DDPGLearner` per island keeps its critic (and target critic) from generation to generation,
so the value of the class utility keeps being refined as the buffer changes. :meth:`DDPGLearner.train` takes
the minibatches to step on, the actor to start from (a flat vector, e.g. the island's current policy; it also
resets the target actor and the actor's optimiser) or ``None`` to continue from the last one, and returns the
trained actor's flat vector. Initial weights come from ``seed`` (inside ``torch.random.fork_rng``; the global RNG
is left alone), minibatches from :meth:`DDPGLearner.draw_minibatches` and the ``torch.Generator`` passed to it,
which may run before the buffer holds the transitions they read (``moiim.island`` draws a generation's minibatches
before the mainland feeds the buffer).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from functools import partial
from typing import Any, NamedTuple

import torch
from torch import nn
from torch.nn import functional as F

from mining_env.config import ACT_DIM, OBS_DIM
from moiim.buffers import TrajectoryBuffer
from moiim.flat_parameters import flatten_parameters, zero_grad
from moiim.policy import HIDDEN_SIZES, Actor, actor_to_vector, vector_to_actor
from moiim.validation import check

_check = partial(check, "DDPGConfig")


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and abs(value) < float("inf")


@dataclass(frozen=True)
class DDPGConfig:
    """Hyper-parameters of an island's DDPG (all [A]; see the module docstring for why)."""

    gamma: float = 0.95
    """Discount of the utility."""
    tau: float = 0.005
    """Polyak rate of the target networks, ``p' <- tau p + (1 - tau) p'``."""
    actor_lr: float = 3e-4
    """Adam learning rate of the actor."""
    critic_lr: float = 3e-4
    """Adam learning rate of the critic."""
    batch_size: int = 256
    """Transitions per gradient step, drawn uniformly from the buffer."""
    critic_hidden: tuple[int, ...] = (64, 64, 64)
    """Critic hidden widths (paper 4.2.2: 3 hidden ReLU layers)."""
    end_is_terminal: bool = False
    """Stop the backup at ``t = T - 1`` (the last step's target is ``u`` alone) instead of bootstrapping
    through the truncation."""
    action_l2: float = 0.0
    """Weight of a penalty on the actor's squared actions: ``actor loss = -Q(s, pi(s)) + action_l2 *
    mean(pi(s)^2)``, the ``action_l2`` of the DDPG of Andrychowicz et al. 2017 (HER), which uses 1. It keeps the
    ``tanh`` from running to its flat ends, where the gradient vanishes and an actor stays once there: trained
    on the mainland's buffers, an actor without it ends as one constant, saturated heading
    (``moiim.diagnostics.toward_ore``). 0: the original DDPG."""

    def __post_init__(self) -> None:
        _check("gamma", self.gamma, _is_number(self.gamma) and 0 <= self.gamma < 1, "expected a number in [0, 1)")
        _check("tau", self.tau, _is_number(self.tau) and 0 < self.tau <= 1, "expected a number in (0, 1]")
        for name in ("actor_lr", "critic_lr"):
            value = getattr(self, name)
            _check(name, value, _is_number(value) and value > 0, "expected a finite number > 0")
        _check("batch_size", self.batch_size, isinstance(self.batch_size, int) and not isinstance(
            self.batch_size, bool) and self.batch_size >= 1, "expected an integer >= 1")
        hidden = tuple(self.critic_hidden) if isinstance(self.critic_hidden, (tuple, list)) else ()
        _check("critic_hidden", self.critic_hidden, len(hidden) >= 1 and all(
            isinstance(h, int) and not isinstance(h, bool) and h >= 1 for h in hidden),
               "expected a non-empty sequence of integers >= 1")
        object.__setattr__(self, "critic_hidden", hidden)
        _check("end_is_terminal", self.end_is_terminal, isinstance(self.end_is_terminal, bool),
               "expected True or False")
        _check("action_l2", self.action_l2, _is_number(self.action_l2) and self.action_l2 >= 0,
               "expected a finite number >= 0")


class Critic(nn.Module):
    """``Q(s, a)``: ``[obs, action] -> hidden ReLU layers -> 1``."""

    def __init__(self, hidden: tuple[int, ...] = (64, 64, 64), obs_dim: int = OBS_DIM, act_dim: int = ACT_DIM):
        super().__init__()
        sizes = (obs_dim + act_dim, *hidden)
        layers: list[nn.Module] = []
        for n_in, n_out in zip(sizes[:-1], sizes[1:]):
            layers += [nn.Linear(n_in, n_out), nn.ReLU()]
        self.net = nn.Sequential(*layers, nn.Linear(sizes[-1], 1))

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([obs, action], dim=-1)).squeeze(-1)


class DDPGStats(NamedTuple):
    """Means over one :meth:`DDPGLearner.train` call's steps (NaN for 0 steps)."""

    critic_loss: float
    actor_loss: float
    q_mean: float


class DDPGLearner:
    """One island's DDPG: a persistent critic, and an actor that each :meth:`train` may restart from a vector."""

    def __init__(self, config: DDPGConfig = DDPGConfig(), seed: int = 0, actor_hidden: tuple[int, ...] = HIDDEN_SIZES,
                 device: torch.device | str = "cpu"):
        self.config, self.actor_hidden = config, tuple(actor_hidden)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            self.critic = Critic(config.critic_hidden).to(device)
            actor = Actor(self.actor_hidden).to(device)
        self.critic_target = copy.deepcopy(self.critic)
        # Each network on one flat tensor (moiim.flat_parameters): Adam's step and the Polyak average are one
        # kernel per operation, with the per-tensor result.
        self._critic, self._critic_target = flatten_parameters(self.critic), flatten_parameters(self.critic_target)
        self.critic_optimizer = torch.optim.Adam([self._critic], lr=config.critic_lr)
        self._set_actor(actor)

    @property
    def device(self) -> torch.device:
        return next(self.critic.parameters()).device

    def _set_actor(self, actor: Actor) -> None:
        self.actor = actor
        self.actor_target = copy.deepcopy(actor)
        self._actor, self._actor_target = flatten_parameters(self.actor), flatten_parameters(self.actor_target)
        self.actor_optimizer = torch.optim.Adam([self._actor], lr=self.config.actor_lr)

    def actor_vector(self) -> torch.Tensor:
        """The current actor's flat vector (a copy)."""
        return actor_to_vector(self.actor)

    def draw_minibatches(self, buffer: TrajectoryBuffer, steps: int, generator: torch.Generator,
                         size: int | None = None) -> list[torch.Tensor]:
        """The transition indices of ``steps`` minibatches of ``buffer`` once it holds ``size`` trajectories
        (default: as many as now), for :meth:`train`."""
        if isinstance(steps, bool) or not isinstance(steps, int) or steps < 0:
            raise ValueError(f"DDPGLearner.draw_minibatches: steps={steps!r} is invalid: expected an integer >= 0")
        return [buffer.draw(self.config.batch_size, generator, size) for _ in range(steps)]

    def train(self, buffer: TrajectoryBuffer, minibatches: list[torch.Tensor],
              start_from: torch.Tensor | None = None) -> tuple[torch.Tensor, DDPGStats]:
        """A DDPG update on each of ``minibatches`` of ``buffer`` (alg. 4 line 6); returns the actor's flat vector.

        ``minibatches``: transition indices from :meth:`draw_minibatches`. ``start_from``: a flat actor vector to
        restart the actor, its target and its optimiser from (the island's current policy), or ``None`` to go on
        from the current actor.
        """
        if start_from is not None:
            self._set_actor(vector_to_actor(start_from.detach().to(torch.float32), self.actor_hidden).to(self.device))
        cfg, totals = self.config, torch.zeros(3, device=self.device)
        for indices in minibatches:
            batch = buffer.transitions(indices)
            obs, actions, next_obs = (x.to(self.device, torch.float32) for x in batch[:3])
            utility = batch.utility.to(self.device, torch.float32)
            with torch.no_grad():
                not_done = (~batch.last.to(self.device)).float() if cfg.end_is_terminal else 1.0
                target = utility + cfg.gamma * not_done * self.critic_target(next_obs, self.actor_target(next_obs))
            q = self.critic(obs, actions)
            critic_loss = F.mse_loss(q, target)
            zero_grad(self._critic)
            critic_loss.backward()
            self.critic_optimizer.step()

            action = self.actor(obs)
            self.critic.requires_grad_(False)  # the actor's loss needs no critic gradient: skip computing one
            actor_loss = -self.critic(obs, action).mean()
            self.critic.requires_grad_(True)
            if cfg.action_l2:
                actor_loss = actor_loss + cfg.action_l2 * action.pow(2).mean()
            zero_grad(self._actor)
            actor_loss.backward()
            self.actor_optimizer.step()

            with torch.no_grad():  # Polyak averaging of the targets
                self._critic_target.lerp_(self._critic, cfg.tau)
                self._actor_target.lerp_(self._actor, cfg.tau)
            totals += torch.stack([critic_loss.detach(), actor_loss.detach(), q.detach().mean()])
        means = (totals / len(minibatches)).tolist() if minibatches else [float("nan")] * 3
        return self.actor_vector(), DDPGStats(*means)

    # -- checkpoints --------------------------------------------------------------------------------------------
    _STATE = ("critic", "critic_target", "critic_optimizer", "actor", "actor_target", "actor_optimizer")

    def state_dict(self) -> dict[str, Any]:
        return {name: getattr(self, name).state_dict() for name in self._STATE}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if set(state) != set(self._STATE):
            raise ValueError(f"DDPGLearner.load_state_dict: the state has keys {sorted(state)}; "
                             f"expected {sorted(self._STATE)}")
        for name in self._STATE:
            getattr(self, name).load_state_dict(state[name])
