"""One island of MOI-IM: an agent class's buffer, behaviour space, archives, NS-ES and DDPG (alg. 4).

An island lives through *periods* (alg. 2's outer iterations, ``TrainConfig.migration_period`` generations):

* :meth:`Island.retrain` (alg. 4, line 2): retrain the autoencoder on the buffer and re-project both archives
  into the new latent space; :meth:`Island.draw_parent` (line 3): draw the policy the ES starts from with the
  sampling strategy ``chi``;
* :meth:`Island.es_steps` and :meth:`Island.ddpg_steps`, once per mainland generation (lines 4-6, in lock step
  with the mainland), on the random draws that :meth:`Island.plan_steps` made before the mainland's generation;
* :meth:`Island.end_period` (line 7): the ES result ``theta^n`` and the DDPG actor ``theta^pg`` are registered
  and enter both archives.

Behaviours. A policy is described by its trajectory in its latest mainland generation (in the first of its
teams in population order, when it plays in several), kept as the autoencoder's fixed-size summary; every
member of either archive has one, so re-projecting an archive after a retrain needs no new rollout. The novelty
archive's descriptors are refreshed at each retrain, not when a member plays again. A perturbed or new island
policy is described by one episode in the ES parent's team (spec 3: the team it last played in; here the first
elite team it plays in at the last archive refresh [A]), in every slot the parent plays there, and those frames
count.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np
import torch

from mining_env.config import CLASS_NAMES, MiningConfig
from mining_env.engine import Rollout
from moiim.archives import EliteArchive, NoveltyArchive
from moiim.autoencoder import BehaviourAutoencoder
from moiim.buffers import TrajectoryBuffer
from moiim.config import TrainConfig
from moiim.ddpg import DDPGLearner
from moiim.diagnostics import ORE_PROBE_STATES, PROBE_STATES, action_change, toward_ore
from moiim.evaluation import TeamEvaluator
from moiim.mainland import mutate
from moiim.novelty_es import draw_noise, es_step, knn_novelty, perturbed
from moiim.registry import PolicyRegistry
from moiim.sampling import sample_parent
from moiim.teams import Teams


@dataclass
class IslandPlan:
    """An island's steps of one generation, drawn before the mainland's generation: ``moiim.train`` rolls the
    first ES step out in the mainland's batch, and the torch generator is read in the order it was when each
    island drew as it stepped (ES noise, then DDPG minibatches, island by island), which no draw depends on."""

    es_noise: list[torch.Tensor]
    """The noise of each ES step (``novelty_es.draw_noise``)."""
    minibatches: list[torch.Tensor]
    """The transition indices of each DDPG step, in the buffer as the mainland's generation leaves it."""
    first_es_rollout: Rollout | None = None
    """The first ES step's episodes (:meth:`Island.first_es_teams`) once played; ``None``: not played yet."""


class Island:
    """The island of class ``cls`` (0 rover, 1 excavator, 2 refiner)."""

    def __init__(self, cls: int, config: TrainConfig, env_config: MiningConfig, device: torch.device):
        self.cls, self.config = cls, config
        self.utility_weights = env_config.utility_weights[cls]
        seed = 1000 * config.seed + cls  # one stream per island and run
        self.buffer = TrajectoryBuffer(config.buffer_capacity, env_config.max_steps, device=device)
        self.autoencoder = BehaviourAutoencoder(config.autoencoder, seed=seed, device=device)
        self.ddpg = DDPGLearner(config.ddpg, seed=seed, device=device)
        latent = config.autoencoder.latent_dim
        self.elite = EliteArchive(cls, latent)
        self.novelty = NoveltyArchive(latent)
        self._summary_rows: dict[int, int] = {}  # policy id -> its row of _summaries
        self._summaries = torch.zeros(0, device=device)  # rows beyond len(_summary_rows) are spare capacity
        self._uncatalogued: list[int] = []  # observed before the first retrain: not yet in the novelty archive
        # The team each elite-archive member last played in: (classes (S,), flat weights (S, D), its slots).
        self._teams: dict[int, tuple[np.ndarray, torch.Tensor, np.ndarray]] = {}
        # The search of the current period: the ES vector, its parent, and the parent's team.
        self.es_theta: torch.Tensor | None = None
        self.es_parent = -1
        self.es_team: tuple[np.ndarray, torch.Tensor, np.ndarray] | None = None
        self.last_ddpg_id = -1
        self.stats: dict[str, float] = {}

    # -- behaviours --------------------------------------------------------------------------------------------
    def observe(self, ids: np.ndarray, next_obs: torch.Tensor, actions: torch.Tensor) -> None:
        """Keep the behaviour summaries of policies ``ids`` from their trajectories ``(n, T, 20)``, ``(n, T, 3)``."""
        summaries = self.autoencoder.summarize(next_obs, actions)
        new = [int(i) for i in ids if int(i) not in self._summary_rows]
        for i in new:
            self._summary_rows[i] = len(self._summary_rows)
        self._uncatalogued += new
        needed = len(self._summary_rows)
        if self._summaries.ndim != 2 or needed > len(self._summaries):  # grow by doubling: amortised O(1)
            grown = summaries.new_zeros(max(needed, 2 * len(self._summaries)), summaries.shape[1])
            if self._summaries.ndim == 2:
                grown[:len(self._summaries)] = self._summaries
            self._summaries = grown
        rows = torch.tensor([self._summary_rows[int(i)] for i in ids], dtype=torch.int64, device=summaries.device)
        self._summaries[rows] = summaries

    def describe(self, ids: np.ndarray) -> torch.Tensor:
        """Behaviour descriptors of observed policies, in the current latent space."""
        rows = torch.tensor([self._summary_rows[int(i)] for i in ids], dtype=torch.int64,
                            device=self._summaries.device)
        return self.autoencoder.encode_summaries(self._summaries[rows])

    def catalogue(self) -> None:
        """Every observed policy enters the novelty archive ``A^N`` (once the behaviour space exists)."""
        if self.autoencoder.fitted and self._uncatalogued:
            self.novelty.add(np.array(self._uncatalogued, dtype=np.int64), self.describe)
            self._uncatalogued = []

    # -- a period --------------------------------------------------------------------------------------------
    def retrain(self, generator: torch.Generator) -> None:
        """Alg. 4, line 2: retrain the autoencoder on the buffer, re-project both archives."""
        stats = self.autoencoder.retrain(self.buffer, self.config.ae_train_steps, generator)
        self.stats["ae_loss"] = stats.loss_after
        if len(self.elite):
            self.elite.reproject(self.describe)
        if len(self.novelty):
            self.novelty.reproject(self.describe)
        self.catalogue()

    def draw_parent(self, registry: PolicyRegistry, target: np.ndarray, rng: np.random.Generator) -> None:
        """Alg. 4, line 3: the ES of this period starts from a policy drawn by ``chi`` (``target``: ``Z``)."""
        self.es_parent = sample_parent(self.elite, self.config.sampling, rng, self.utility_weights, target)
        self.es_theta = registry.vectors([self.es_parent])[0]
        self.es_team = self._teams[self.es_parent]

    def _es_teams(self, vectors: torch.Tensor) -> tuple[np.ndarray, torch.Tensor]:
        """The teams that play ``vectors`` in the ES parent's place in its team (every slot the parent plays, so
        that a shared team stays shared): their classes ``(n, S)`` and flat weights ``(n * S, D)``."""
        classes, team, slots = self.es_team
        batch = team.unsqueeze(0).repeat(len(vectors), 1, 1)
        batch[:, slots] = vectors.to(batch.dtype).unsqueeze(1)
        return np.tile(classes, (len(vectors), 1)), batch.flatten(0, 1)

    def _in_es_team(self, result: Rollout) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, int]:
        """What the episodes of :meth:`_es_teams` tell of their vectors: the trajectories ``next_obs``, ``actions``
        of the first of the parent's slots, each vector's mean class utility per agent-step over its slots, and
        the frames used."""
        slots = self.es_team[2]
        first = int(slots[0])
        utility = result.utility[:, :, torch.from_numpy(np.asarray(slots))].mean(dim=(1, 2))
        return result.next_obs[:, :, first], result.actions[:, :, first], utility, result.frames

    def plan_steps(self, generator: torch.Generator, new_trajectories: int) -> IslandPlan:
        """Draw this generation's ES noise and DDPG minibatches, before the mainland adds ``new_trajectories`` to
        the buffer."""
        es_noise = [draw_noise(self.es_theta, generator, self.config.es)
                    for _ in range(self.config.es_steps_per_generation)]
        minibatches = self.ddpg.draw_minibatches(self.buffer, self.config.ddpg_steps_per_generation, generator,
                                                 self.buffer.size_after(new_trajectories))
        return IslandPlan(es_noise, minibatches)

    def first_es_teams(self, plan: IslandPlan) -> tuple[np.ndarray, torch.Tensor]:
        """The teams of the plan's first ES step, to play before the step (``plan.first_es_rollout``)."""
        return self._es_teams(perturbed(self.es_theta, plan.es_noise[0], self.config.es))

    def es_steps(self, plan: IslandPlan, evaluator: TeamEvaluator) -> int:
        """Alg. 4, line 5: the plan's NS-ES steps of the period's search; returns the frames they used."""
        frames = 0
        for step, eps in enumerate(plan.es_noise):
            played = plan.first_es_rollout if step == 0 else None
            describe = partial(self._describe, evaluator=evaluator, played=played)
            archive = torch.as_tensor(self.novelty.descriptors, dtype=torch.float32)
            self.es_theta, stats = es_step(self.es_theta, describe, archive, eps, self.config.es)
            self.stats["es_novelty"] = stats.mean_novelty
            frames += stats.frames
        return frames

    def _describe(self, vectors: torch.Tensor, evaluator: TeamEvaluator,
                  played: Rollout | None) -> tuple[torch.Tensor, int]:
        """NS-ES's ``describe``: the descriptors of ``vectors`` played in the ES team, and the frames used;
        ``played``: their episodes if already played."""
        if played is None:
            played = evaluator.evaluate(*self._es_teams(vectors), record=True).rollout
        next_obs, actions, _, frames = self._in_es_team(played)
        return self.autoencoder.encode(next_obs, actions), frames

    def ddpg_steps(self, plan: IslandPlan) -> None:
        """Alg. 4, line 6: DDPG updates on the plan's minibatches of the buffer, with the class utility as reward."""
        _, stats = self.ddpg.train(self.buffer, plan.minibatches)
        self.stats.update(critic_loss=stats.critic_loss, actor_loss=stats.actor_loss)

    def end_period(self, registry: PolicyRegistry, evaluator: TeamEvaluator, generation: int
                   ) -> tuple[np.ndarray, int, dict[str, Any]]:
        """Alg. 4, line 7: register ``theta^n`` and ``theta^pg``, describe them in the ES team, add them to both
        archives. Returns their ids, the frames used and the period's diagnostics (``moiim.diagnostics``)."""
        es_id = registry.add(self.es_theta, self.cls, "es", generation, [[self.es_parent]])
        ddpg_parents = [[self.last_ddpg_id]] if self.last_ddpg_id >= 0 else [[]]
        ddpg_theta = self.ddpg.actor_vector()
        ddpg_id = registry.add(ddpg_theta, self.cls, "ddpg", generation, ddpg_parents)
        self.last_ddpg_id = int(ddpg_id[0])
        ids = np.concatenate([es_id, ddpg_id])
        played = evaluator.evaluate(*self._es_teams(registry.vectors(ids)), record=True).rollout
        next_obs, actions, utility, frames = self._in_es_team(played)
        self.observe(ids, next_obs, actions)
        heads_to_ore, saturation = toward_ore(ddpg_theta, self.buffer.recent_states(ORE_PROBE_STATES))
        diagnostics = {**self._diagnose(int(es_id[0]), generation), "ddpg_product": int(ddpg_id[0]),
                       "utility_es": float(utility[0]), "utility_ddpg": float(utility[1]),
                       "ddpg_toward_ore": heads_to_ore, "ddpg_saturation": saturation}
        for pid in ids:
            self._teams[int(pid)] = self.es_team
        self.elite.add(ids, self.describe)
        self.novelty.add(ids, self.describe)
        return ids, frames, diagnostics

    def _diagnose(self, es_id: int, generation: int) -> dict[str, Any]:
        """How the ES product ``es_id`` differs from its parent, before it enters ``A^N`` (``moiim.diagnostics``).

        The parent's descriptor is that of its latest mainland play, normally in the ES team itself (elite teams
        come first in the population). Its novelty is measured against ``A^N`` without itself."""
        parent = self.es_parent
        descriptors = self.describe(np.array([parent, es_id])).double()
        others = torch.from_numpy(self.novelty.descriptors_without(parent))
        novelty = knn_novelty(descriptors, others, self.config.es.k).tolist() if len(others) else [np.nan] * 2
        _, team, slots = self.es_team
        parent_theta = team[int(slots[0])]  # its weights may be released by now; its team keeps them
        # One mainland mutation of the parent, from a stream of its own, so that the run's streams are untouched.
        mutant = mutate(parent_theta, np.random.default_rng([self.config.seed, generation, self.cls]),
                        self.config.mutation_fraction, self.config.mutation_std_scale)
        change = action_change(torch.stack([self.es_theta, mutant]), parent_theta,
                               self.buffer.recent_states(PROBE_STATES))
        return {"generation": generation, "class": CLASS_NAMES[self.cls], "es_parent": parent, "es_product": es_id,
                "es_latent_distance": float((descriptors[1] - descriptors[0]).norm()),
                "es_action_change": float(change[0]), "mutation_action_change": float(change[1]),
                "novelty_parent": novelty[0], "novelty_es": novelty[1]}

    def archive_elites(self, registry: PolicyRegistry, elites: Teams, phi: np.ndarray, on_front: np.ndarray) -> None:
        """Alg. 3, line 13: the elite archive becomes this class's policies of the mainland's elite teams; each
        member's team is the first elite team it plays in."""
        self.elite.refresh(elites, phi, on_front, self.describe)
        self._teams = {}
        for team_ids, classes in zip(elites.ids, elites.classes):
            fresh = [int(i) for i in np.unique(team_ids[classes == self.cls]) if int(i) not in self._teams]
            if fresh:
                vectors = registry.vectors(team_ids)
                for pid in fresh:
                    self._teams[pid] = (classes, vectors, np.flatnonzero(team_ids == pid))

    # -- checkpoints -------------------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        team_ids = sorted(self._teams)
        rows = sorted(self._summary_rows, key=self._summary_rows.get)
        return {
            "buffer": self.buffer.state_dict(), "autoencoder": self.autoencoder.state_dict(),
            "ddpg": self.ddpg.state_dict(), "elite": self.elite.state_dict(), "novelty": self.novelty.state_dict(),
            "summary_ids": torch.tensor(rows, dtype=torch.int64), "summaries": self._summaries[:len(rows)].clone(),
            "uncatalogued": torch.tensor(self._uncatalogued, dtype=torch.int64),
            "team_ids": torch.tensor(team_ids, dtype=torch.int64),
            "teams": [_team_state(self._teams[i]) for i in team_ids],
            "es_theta": self.es_theta, "es_parent": self.es_parent,
            "es_team": None if self.es_team is None else _team_state(self.es_team),
            "last_ddpg_id": self.last_ddpg_id, "stats": dict(self.stats),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.buffer.load_state_dict(state["buffer"])
        self.autoencoder.load_state_dict(state["autoencoder"])
        self.ddpg.load_state_dict(state["ddpg"])
        self.elite = EliteArchive.from_state_dict(state["elite"])
        self.novelty = NoveltyArchive.from_state_dict(state["novelty"])
        self._summary_rows = {int(i): row for row, i in enumerate(state["summary_ids"].tolist())}
        self._summaries = state["summaries"].to(self.buffer.device)
        self._uncatalogued = state["uncatalogued"].tolist()
        self._teams = {int(i): _team_from_state(t) for i, t in zip(state["team_ids"].tolist(), state["teams"])}
        self.es_theta, self.es_parent = state["es_theta"], int(state["es_parent"])
        self.es_team = None if state["es_team"] is None else _team_from_state(state["es_team"])
        self.last_ddpg_id, self.stats = int(state["last_ddpg_id"]), dict(state["stats"])


def _team_state(team: tuple[np.ndarray, torch.Tensor, np.ndarray]) -> dict[str, Any]:
    classes, vectors, slots = team
    return {"classes": torch.from_numpy(np.array(classes)), "vectors": vectors,
            "slots": torch.from_numpy(np.array(slots))}


def _team_from_state(state: dict[str, Any]) -> tuple[np.ndarray, torch.Tensor, np.ndarray]:
    return state["classes"].numpy().copy(), state["vectors"], state["slots"].numpy().copy()
