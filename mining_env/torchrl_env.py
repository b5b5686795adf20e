"""A TorchRL environment over the batched engine: ``B`` episodes in one ``EnvBase`` of batch size ``[B]``, its
agents grouped by class, for multi-agent learners such as BenchMARL's (needs the ``marl`` extra: torchrl).

=================  ===========================================================================================
Batch size         ``[B]``: ``B`` episodes of one layout, stepped together by ``BatchedMiningEngine``
Groups             ``rover``, ``excavator``, ``refiner``: each the slots of that class, in the team's order
Observation        ``(group, "observation")``: ``(B, n_group, 20)`` float32, the 20 density sensors (spec 1.5)
Action             ``(group, "action")``: ``(B, n_group, 3)`` in ``[-1, 1]``, ``(dx, dy, work)`` (spec 1.3)
Reward             ``(group, "reward")``: ``(B, n_group, 1)``, every agent the same team reward
                   ``weights . (Phi_norm(t) - Phi_norm(t-1))`` plus ``utility_coef`` times its class utility
State              ``"state"``: ``(B, 2 S + 3 K + 1)``, for a centralised critic: every agent's and ore's
                   position over the map size, each ore's stage over 3, and ``t / T``
Done               ``"done"``, ``"truncated"`` ``(B, 1)``: true at ``T``; ``"terminated"`` never (the episode is
                   truncated, so that a value bootstraps through the time limit)
=================  ===========================================================================================

``Phi_norm`` is ``Phi`` over the layout's bounds (spec 1.6): summed over an episode, the team reward is
``weights . Phi_norm`` at its end. Episodes reset where ``"_reset"`` says (all of them, as a collector asks after
``T`` steps), to the layout's starts; the env draws nothing at random, so its seed only seeds nothing.
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from mining_env.config import (ACT_DIM, CLASS_NAMES, OBS_DIM, REFINED, Layout, MiningConfig, agent_names,
                               fitness_bounds)
from mining_env.engine import BatchedMiningEngine


def state_size(n_agents: int, n_ores: int) -> int:
    """The length of ``"state"``: positions of agents and ores, ores' stages, the step."""
    return 2 * n_agents + 3 * n_ores + 1


def state_stages(state: torch.Tensor, n_agents: int, n_ores: int) -> torch.Tensor:
    """``(..., K)`` int64: each ore's stage (0 unmarked to ``REFINED``), read back from ``"state"`` ``(..., 2 S + 3 K
    + 1)`` (:meth:`MiningTorchRLEnv.state`)."""
    start = 2 * n_agents + 2 * n_ores
    return torch.round(state[..., start:start + n_ores] * REFINED).long()


class MiningTorchRLEnv(EnvBase):
    """``num_envs`` episodes of ``layout`` under ``config``, as a TorchRL ``EnvBase`` (module docstring)."""

    def __init__(self, config: MiningConfig, layout: Layout, num_envs: int, weights: tuple[float, float],
                 utility_coef: float = 0.0, device: str | torch.device = "cpu"):
        super().__init__(device=device, batch_size=torch.Size([num_envs]))
        config = layout.config_for(config)
        self.mining_config, self.layout = config, layout
        self.engine = BatchedMiningEngine(config, layout, batch_size=num_envs, device=device, check_actions=False)
        self.weights = torch.as_tensor(weights, dtype=torch.float32, device=device)
        bounds = torch.as_tensor(fitness_bounds(layout, config), dtype=torch.float32, device=device)
        self.weighted_bounds = torch.where(bounds > 0, self.weights / bounds.clamp(min=1e-12), 0.0)
        self.utility_coef = float(utility_coef)
        classes = torch.tensor(np.array(layout.agent_classes), device=device)
        names = agent_names(layout.agent_classes)
        self.group_slots = {name: (classes == c).nonzero().reshape(-1) for c, name in enumerate(CLASS_NAMES)
                            if (classes == c).any()}
        self.group_map = {group: [names[i] for i in slots.tolist()] for group, slots in self.group_slots.items()}
        self._make_specs()

    def _make_specs(self) -> None:
        b = self.batch_size
        groups = {group: len(slots) for group, slots in self.group_slots.items()}
        self.observation_spec = Composite(
            {group: Composite({"observation": Unbounded((*b, n, OBS_DIM), device=self.device)}, shape=(*b, n))
             for group, n in groups.items()},
            state=Unbounded((*b, state_size(self.engine.n_agents, self.engine.n_ores)), device=self.device),
            shape=b, device=self.device)
        self.action_spec = Composite(
            {group: Composite({"action": Bounded(-1.0, 1.0, (*b, n, ACT_DIM), device=self.device)}, shape=(*b, n))
             for group, n in groups.items()}, shape=b, device=self.device)
        self.reward_spec = Composite(
            {group: Composite({"reward": Unbounded((*b, n, 1), device=self.device)}, shape=(*b, n))
             for group, n in groups.items()}, shape=b, device=self.device)
        flag = dict(n=2, shape=(*b, 1), dtype=torch.bool, device=self.device)
        self.done_spec = Composite(done=Categorical(**flag), terminated=Categorical(**flag),
                                   truncated=Categorical(**flag), shape=b, device=self.device)

    # -- the TorchRL interface ------------------------------------------------------------------------------
    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        mask = tensordict.get("_reset", None) if tensordict is not None else None
        obs = self.engine.reset(None if mask is None else mask.reshape(-1))
        return self._output(obs, reward=None)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        actions = torch.empty(self.engine.batch_size, self.engine.n_agents, ACT_DIM, device=self.device)
        for group, slots in self.group_slots.items():
            actions[:, slots] = tensordict.get((group, "action"))
        before = self.engine.team_fitness.clone()
        obs, _, utility, _ = self.engine.step(actions)
        team = ((self.engine.team_fitness - before) * self.weighted_bounds).sum(dim=1)  # (B,): w . dPhi_norm
        reward = team[:, None] + self.utility_coef * utility  # (B, S)
        return self._output(obs, reward)

    def _set_seed(self, seed: int | None) -> None:
        """Nothing to seed: the layout is fixed and a step draws nothing."""

    # -- pieces ---------------------------------------------------------------------------------------------
    def state(self) -> torch.Tensor:
        """``(B, 2 S + 3 K + 1)``: the centralised critic's input (module docstring)."""
        engine, size = self.engine, self.mining_config.map_size
        b = engine.batch_size
        return torch.cat([engine.positions.reshape(b, -1) / size, engine.ore_positions.reshape(b, -1) / size,
                          engine.stages.to(torch.float32) / REFINED,
                          (engine.t.to(torch.float32) / self.mining_config.max_steps)[:, None]], dim=1)

    def _output(self, obs: torch.Tensor, reward: torch.Tensor | None) -> TensorDictBase:
        ended = (self.engine.t >= self.mining_config.max_steps)[:, None]
        source = {"state": self.state(), "done": ended, "truncated": ended.clone(),
                  "terminated": torch.zeros_like(ended)}
        for group, slots in self.group_slots.items():
            entry = {"observation": obs[:, slots]}
            if reward is not None:
                entry["reward"] = reward[:, slots, None]
            source[group] = TensorDict(entry, batch_size=(*self.batch_size, len(slots)), device=self.device)
        return TensorDict(source, batch_size=self.batch_size, device=self.device)
