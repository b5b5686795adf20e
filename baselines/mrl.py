"""MRL, Malthusian reinforcement learning (Leibo et al. 2019; spec 4.3): three islands, one policy per class on each,
per-class softmax weights over the islands, and PPO on a mix of team fitness and class utility.

The agents: each class ``c`` is a species of ``3 n_c`` agents (``n_c`` its count in the preset's composition, times
the number of islands). Each has a start position and an observation radius: the first ``n_c`` of a class are
the run layout's own slots of that class, the others are drawn once per run from the env's start region and
radius range [A]. Every island plays the run's layout (ores, values, radii) [A: "three instances of the
environment"; the paper gives no reason for them to differ].

One ecological step (one ``metrics.csv`` row):

1. Every agent of class ``c`` picks an island from ``mu_c = softmax(w_c)`` (``baselines.allocation.allocate``).
   An island where no agent of a class landed gets one agent of it anyway, at that class's first start [A: spec
   4.3's "a minimum of one agent per class"], so that every policy plays and is scored on every island.
2. Each island plays ``rollout_episodes`` episodes with the agents that landed on it, every class-``c`` agent
   playing the island's class-``c`` policy (sampled from its Gaussian). Each agent's reward per step is
   ``fitness_weight * (d Phi_norm . objective_weights) + utility_weight * u`` (``d Phi_norm`` the step's change of
   the team's normalised fitness, so that it sums to ``Phi_norm . objective_weights`` over the episode; ``u`` the
   agent's class utility, eq. 9) [A: spec 4.3's ``0.5 (Phi_norm . (0.5, 0.5)) + 0.5 u``].
3. Each island's three policies learn by SB3's PPO update (``PPO.train``) from their own agents' transitions of
   that rollout, each in its own ``RolloutBuffer`` (SB3's GAE, with SB3's bootstrap of the value at the time
   limit). The rollout itself is this module's loop over the island's ``AgentVecEnv`` (``baselines.
   policy_gradient``, one sub-env per agent of every episode), not SB3's ``collect_rollouts``: SB3 steps an env
   with one policy, and on an MRL island three policies act in the same episodes and learn at the same time
   (independent learners, as MRL's). Each policy keeps its own value network and Adam across steps.
4. Island fitness of class ``c`` on island ``i``: the mean return (the reward above summed over an episode) of
   the class-``c`` agents there; ``w_c`` moves by ``moiim.composition.update_weights`` (``alpha = 1e-5``,
   ``nu = 0.01``).
5. The report: each island's team (its three policies, deterministic, in the preset's composition) plays one
   episode on the run's layout; ``best_refined_fraction`` and the best normalised objectives are the best
   island's; ``hypervolume``, ``front_size`` and ``pareto_front.csv`` are over every island team played so far.

Frames: every engine step of every episode: the islands' rollouts (``rollout_episodes * T`` per island per step)
and the report's ``n_islands * T``.

Randomness: a ``numpy.random.Generator`` seeded by ``seed`` for the islands the agents pick; a ``torch.Generator``
for the initial actors; SB3's draws (action samples, minibatches) under ``baselines.policy_gradient.seeded``
keyed by ``(seed, step, island)``. A checkpoint holds every policy's SB3 ``state_dict`` (actor, value network,
``log_std``) and its Adam ``state_dict``, the weights ``w``, the generator state and the front so far: a resumed
run continues bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
import torch
from stable_baselines3.common.buffers import RolloutBuffer

from baselines import allocation
from baselines.policy_gradient import AgentVecEnv, PolicyGradientConfig, actor_vector, load_actor_vector, \
    make_ppo, seeded
from mining_env.config import CLASS_NAMES, N_CLASSES, Layout, fitness_bounds, layout_for_seed
from mining_env.engine import BatchedMiningEngine
from moiim import composition
from moiim.evaluation import TeamEvaluator
from moiim.policy import n_parameters, random_vectors
from moiim.run.config import check_number
from moiim.run.fronts import RunningFront, hypervolume
from moiim.validation import check, is_int


@dataclass(frozen=True)
class MRLConfig(PolicyGradientConfig):
    """An MRL run (spec 4.3). Two runs with equal configs write equal files."""

    n_islands: int = 3
    """Islands, each an instance of the environment (the paper: three)."""
    fitness_weight: float = 0.5
    """Weight of the team's normalised fitness in the reward. [A: spec 4.3]"""
    utility_weight: float = 0.5
    """Weight of the agent's class utility in the reward. [A: spec 4.3]"""
    objective_weights: tuple[float, float] = (0.5, 0.5)
    """How the normalised fitness is scalarised: ``Phi_norm . objective_weights``. [A: spec 4.3]"""
    init_scale: float = 1.0
    """Factor on the initial actors' weights (``moiim.policy.random_vectors``; 1: the actor's own init). [A]"""
    mu_learning_rate: float = 1e-5
    """``alpha`` of each class's update over the islands (paper 4.2.2)."""
    mu_entropy: float = 0.01
    """``nu`` of that update (paper 4.2.2)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        owner = type(self).__name__
        check(owner, "n_islands", self.n_islands, is_int(self.n_islands) and self.n_islands >= 1,
              "expected an integer >= 1")
        for name in ("fitness_weight", "utility_weight", "mu_learning_rate", "mu_entropy"):
            check_number(owner, name, getattr(self, name), 0.0, strict=False)
        check_number(owner, "init_scale", self.init_scale, 0.0)
        try:
            weights = tuple(float(x) for x in self.objective_weights)
        except (TypeError, ValueError):
            weights = ()
        check(owner, "objective_weights", self.objective_weights,
              len(weights) == 2 and all(np.isfinite(x) and x >= 0 for x in weights),
              "expected two finite weights >= 0 (phi_0, phi_1)")
        object.__setattr__(self, "objective_weights", weights)


class MRLLearner:
    ALGORITHM = "mrl"
    CHECKPOINT_FORMAT = 2
    """2: the front of the island teams as ``moiim.run.fronts.RunningFront``'s state."""

    def __init__(self, config: MRLConfig):
        self.config = config
        self.env = config.env_config()
        self.layout = layout_for_seed(self.env)
        self.classes = np.asarray(self.layout.agent_classes, dtype=np.int64)
        self.evaluator = TeamEvaluator(self.env, self.layout, torch.device(config.device))
        self.bounds = torch.as_tensor(fitness_bounds(self.layout, self.env))
        self.rng = np.random.default_rng(config.seed)
        self.roster = self._roster()
        # One PPO per (class, island): its policy is the class's actor there, with its value network and Adam.
        placeholder = AgentVecEnv(BatchedMiningEngine(self.env, self.layout, batch_size=1, device=config.device),
                                  range(self.layout.n_agents))
        self.models = [[make_ppo(placeholder, self.env.max_steps, config.ppo_minibatches, config.ppo_settings(),
                                 config.ppo_log_std_init, (config.seed, 2, c, i)) for i in range(config.n_islands)]
                       for c in range(N_CLASSES)]
        self.w = np.zeros((N_CLASSES, config.n_islands))
        self.island_fitness = np.zeros((N_CLASSES, config.n_islands))
        self.landed = np.zeros((N_CLASSES, config.n_islands), dtype=np.int64)
        self.last: dict[str, np.ndarray] = {}
        self.front = RunningFront(self.layout.n_agents, n_parameters())
        self.generation = 0
        self.frames = 0

    def _roster(self) -> list[dict[str, np.ndarray]]:
        """Per class: the starts and observation radii of its ``n_islands * n_c`` agents."""
        rng = np.random.default_rng((self.config.seed, 3))
        roster = []
        for c in range(N_CLASSES):
            own = np.flatnonzero(self.classes == c)
            extra = (self.config.n_islands - 1) * len(own)
            starts = rng.uniform(*self.env.start_region, size=(extra, 2))
            radii = rng.uniform(*self.env.obs_radius_range, size=extra)
            roster.append({"starts": np.vstack([self.layout.agent_starts[own], starts]),
                           "radii": np.concatenate([self.layout.obs_radii[own], radii])})
        return roster

    # -- the run ----------------------------------------------------------------------------------------------
    def start(self) -> None:
        generator = torch.Generator().manual_seed(self.config.seed)
        vectors = random_vectors(N_CLASSES * self.config.n_islands, generator, scale=self.config.init_scale)
        for c in range(N_CLASSES):
            for i in range(self.config.n_islands):
                load_actor_vector(self.models[c][i].policy, vectors[c * self.config.n_islands + i])
        self.step()

    def step(self) -> None:
        cfg = self.config
        picks = [allocation.allocate(composition.softmax(self.w[c]), len(self.roster[c]["radii"]), self.rng)
                 for c in range(N_CLASSES)]
        returns = np.zeros((N_CLASSES, cfg.n_islands))
        for i in range(cfg.n_islands):
            layout = self._island_layout([np.flatnonzero(p == i) for p in picks])
            self.landed[:, i] = np.bincount(layout.agent_classes, minlength=N_CLASSES)
            with seeded(cfg.seed, 4, self.generation, i):
                returns[:, i] = self._island_step(i, layout)
        self.island_fitness = returns
        for c in range(N_CLASSES):
            self.w[c] = composition.update_weights(self.w[c], returns[c], cfg.mu_learning_rate, cfg.mu_entropy)
        self._report()
        self.generation += 1

    def _island_layout(self, agents: list[np.ndarray]) -> Layout:
        """The run's ores with the roster agents ``agents[c]`` of each class (one at the class's first start if
        none)."""
        classes, starts, radii = [], [], []
        for c, picked in enumerate(agents):
            picked = picked if len(picked) else np.zeros(1, dtype=np.int64)
            classes += [c] * len(picked)
            starts.append(self.roster[c]["starts"][picked])
            radii.append(self.roster[c]["radii"][picked])
        lay = self.layout
        return Layout(lay.ore_positions, lay.ore_types, lay.ore_values, lay.ore_radii, np.array(classes),
                      np.vstack(starts), np.concatenate(radii))

    def _reward(self, engine: BatchedMiningEngine, team_reward: torch.Tensor, utility: torch.Tensor) -> torch.Tensor:
        cfg = self.config
        bounds = self.bounds.to(team_reward.dtype)
        normalised = torch.where(bounds > 0, team_reward / torch.where(bounds > 0, bounds, 1.0), 0.0)
        fitness = normalised @ torch.tensor(cfg.objective_weights, dtype=team_reward.dtype)
        return cfg.fitness_weight * fitness[:, None] + cfg.utility_weight * utility

    def _island_step(self, island: int, layout: Layout) -> np.ndarray:
        """Island ``island``'s rollout with every class's policy acting, then each policy's PPO update on its own
        agents' transitions; returns the mean return of each class's agents."""
        cfg, steps = self.config, self.env.max_steps
        engine = BatchedMiningEngine(self.env.replace(allow_unreachable=True), layout,
                                     batch_size=cfg.rollout_episodes, device=cfg.device)
        venv = AgentVecEnv(engine, range(layout.n_agents), reward=self._reward)
        slot_class = np.tile(layout.agent_classes, cfg.rollout_episodes)  # the class of each sub-env
        rows = [np.flatnonzero(slot_class == c) for c in range(N_CLASSES)]
        models = [self.models[c][island] for c in range(N_CLASSES)]
        buffers = [RolloutBuffer(steps, venv.observation_space, venv.action_space, device="cpu",
                                 gamma=cfg.ppo_gamma, gae_lambda=cfg.ppo_gae_lambda, n_envs=len(r)) for r in rows]
        returns = np.zeros(venv.num_envs)
        for model in models:
            model.policy.set_training_mode(False)
        obs, starts = venv.reset(), np.ones(venv.num_envs, dtype=bool)
        for _ in range(steps):
            actions, values, log_probs = np.zeros((venv.num_envs, 3), dtype=np.float32), [], []
            for model, r in zip(models, rows):
                with torch.no_grad():
                    a, v, logp = model.policy(torch.as_tensor(obs[r]))
                actions[r] = a.numpy()
                values.append(v)
                log_probs.append(logp)
            new_obs, rewards, dones, infos = venv.step(np.clip(actions, -1.0, 1.0))
            returns += rewards
            for model, r, buffer, v, logp in zip(models, rows, buffers, values, log_probs):
                reward = rewards[r].copy()
                if dones.all():  # the time limit: SB3's bootstrap, V(last observation), for every sub-env at once
                    terminal = np.stack([infos[j]["terminal_observation"] for j in r])
                    with torch.no_grad():
                        reward += cfg.ppo_gamma * model.policy.predict_values(torch.as_tensor(terminal))[:, 0].numpy()
                buffer.add(obs[r], actions[r], reward, starts[r], v, logp)
            obs, starts = new_obs, dones
        for model, r, buffer in zip(models, rows, buffers):
            with torch.no_grad():
                last = model.policy.predict_values(torch.as_tensor(obs[r]))
            buffer.compute_returns_and_advantage(last_values=last, dones=starts[r])
            model.rollout_buffer, model.n_envs = buffer, len(r)
            model.batch_size = max(2, steps * len(r) // cfg.ppo_minibatches)
            model.train()
        self.frames += venv.frames
        return np.array([returns[r].mean() for r in rows])  # each sub-env played one episode

    def _island_teams(self) -> torch.Tensor:
        """``(n_islands * S, D)``: each island's policies in the preset's slots."""
        vectors = [[actor_vector(self.models[c][i].policy) for c in range(N_CLASSES)]
                   for i in range(self.config.n_islands)]
        return torch.stack([vectors[i][c] for i in range(self.config.n_islands) for c in self.classes])

    def _report(self) -> None:
        """Each island's team plays one episode on the run's layout; the front of every team so far."""
        n = self.config.n_islands
        vectors = self._island_teams()
        evaluation = self.evaluator.evaluate(np.tile(self.classes, (n, 1)), vectors)
        self.frames += evaluation.frames
        self.last = {name: getattr(evaluation, name) for name in ("phi", "phi_normalised", "refined_fraction")}
        self.front.add(evaluation.phi, evaluation.phi_normalised, evaluation.refined_fraction,
                       vectors.reshape(n, len(self.classes), -1))

    # -- reporting --------------------------------------------------------------------------------------------
    def metrics_row(self) -> dict[str, Any]:
        refined, phi = self.last["refined_fraction"], self.last["phi_normalised"]
        best = int(np.argmax(refined))
        row: dict[str, Any] = {
            "best_refined_fraction": float(refined[best]), "mean_refined_fraction": float(refined.mean()),
            "hypervolume": hypervolume(self.front.phi_normalised),
            "best_phi0_normalised": float(phi[:, 0].max()), "best_phi1_normalised": float(phi[:, 1].max()),
            "front_size": len(self.front.phi), "best_island": best}
        for i in range(self.config.n_islands):
            row[f"refined_fraction_island{i}"] = float(refined[i])
        for c, name in enumerate(CLASS_NAMES):
            for i, p in enumerate(composition.softmax(self.w[c])):
                row[f"mu_{name}_island{i}"] = float(p)
            for i in range(self.config.n_islands):
                row[f"agents_{name}_island{i}"] = int(self.landed[c, i])
                row[f"fitness_{name}_island{i}"] = float(self.island_fitness[c, i])
        return row

    def pareto_front(self) -> tuple[pd.DataFrame, dict]:
        """The non-dominated island teams of every step so far (one per distinct point), by the first objective."""
        best = int(np.argmax(self.last["refined_fraction"]))  # the best island's team of the last report
        best_team = self._island_teams().reshape(self.config.n_islands, len(self.classes), -1)[best]
        return self.front.outputs(self.classes, best_team)

    # -- checkpoints ------------------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        def policy(model):
            return {"policy": {k: v.clone() for k, v in model.policy.state_dict().items()},
                    "optimizer": model.policy.optimizer.state_dict(), "n_updates": model._n_updates}

        return {"rng": self.rng.bit_generator.state, "w": torch.from_numpy(self.w.copy()),
                "island_fitness": torch.from_numpy(self.island_fitness.copy()),
                "landed": torch.from_numpy(self.landed.copy()),
                "last": {k: torch.from_numpy(np.array(v)) for k, v in self.last.items()},
                "front": self.front.state_dict(),
                "models": [[policy(model) for model in per_class] for per_class in self.models]}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.rng.bit_generator.state = state["rng"]
        self.w, self.island_fitness = state["w"].numpy().copy(), state["island_fitness"].numpy().copy()
        self.landed = state["landed"].numpy().copy()
        self.last = {k: v.numpy().copy() for k, v in state["last"].items()}
        self.front.load_state_dict(state["front"])
        for per_class, states in zip(self.models, state["models"]):
            for model, saved in zip(per_class, states):
                model.policy.load_state_dict(saved["policy"])
                model.policy.optimizer.load_state_dict(saved["optimizer"])
                model._n_updates = saved["n_updates"]
