"""MOI-IM's training loop (paper alg. 2), on the batched engine, with checkpoints and resume.

Read :func:`train` top to bottom: it is alg. 2. One run is:

    generation 0      alg. 2 lines 1-7: random pools, teams from mu, one mainland generation fills the buffers;
                      its elites enter the archives (alg. 3 line 13) and every island begins a period (alg. 4 l. 2-3)
    every generation  alg. 2 lines 10-11: a mainland generation (alg. 3) and, in lock step, each island's
                      NS-ES and DDPG steps (alg. 4 lines 4-6); the islands draw their noise and minibatches
                      first, so that the first ES step's episodes play in the mainland's engine call
    every period end  alg. 3 line 13 and alg. 4 line 7: elites and island products enter the archives;
                      alg. 2 line 12: the mu update; lines 13-14: migration; then each island begins its next period

Every environment step anywhere (mainland episodes, ES rollouts, the episodes that describe island products) is
counted as a frame. Randomness: one ``numpy.random.Generator`` for the bookkeeping (mainland, sampling, teams)
and one ``torch.Generator`` for ES noise and minibatches, both seeded by ``TrainConfig.seed`` and checkpointed,
so that a resumed run continues exactly as if it had never stopped.

:class:`MOIIM` is a learner of the run layer (``moiim.run.loop.Learner``): ``moiim.run.loop.train(MOIIM, config,
out)`` runs it into the run directory of ``moiim.run.directory`` (``pareto_front.csv`` and ``pareto_teams.pt`` hold
the last evaluated population's non-dominated teams), to which it adds ``lineage.csv`` (every policy and its
parents), ``islands.csv`` and ``best_teams.csv`` (``moiim.diagnostics``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np
import pandas as pd
import torch

from mining_env.config import CLASS_NAMES, N_CLASSES, layout_for_seed
from moiim.composition import softmax, update_weights
from moiim.config import TrainConfig
from moiim.diagnostics import BEST_TEAM_COLUMNS, ISLAND_COLUMNS, slot_shares, team_origins
from moiim.evaluation import Evaluation, TeamEvaluator
from moiim.island import Island, IslandPlan
from moiim.mainland import next_generation, progress_shaped
from moiim.migration import migrate
from moiim.policy import n_parameters, random_vectors
from moiim.registry import PolicyRegistry
from moiim.run.directory import front_outputs, mu_columns, read_config
from moiim.run.fronts import front_indices, team_metrics
from moiim.run.storage import write_csv_atomic
from moiim.teams import Teams, sample_teams


class MOIIM:
    """The state of a MOI-IM run and the steps of alg. 2 that change it: a ``moiim.run.loop.Learner``."""

    ALGORITHM = "moiim"
    CHECKPOINT_FORMAT = 5
    """Bumped whenever a checkpoint's content changes meaning (2: the islands record every slot a policy plays;
    3: the diagnostics of ``islands.csv`` and ``best_teams.csv``; 4: the islands' Adam states are one flat tensor
    per network, ``moiim.flat_parameters``; 5: the run layer's checkpoint, the learner's state under ``learner``)."""

    def __init__(self, config: TrainConfig):
        self.config = config
        self.env_config = config.env_config()
        self.layout = layout_for_seed(self.env_config)
        device = torch.device(config.device)
        self.evaluator = TeamEvaluator(self.env_config, self.layout, device)
        self.rng = np.random.default_rng(config.seed)
        self.generator = torch.Generator().manual_seed(config.seed)
        self.registry = PolicyRegistry(n_parameters())
        self.islands = [Island(c, config, self.env_config, device) for c in range(N_CLASSES)]
        self.target = np.asarray(config.target_tradeoff)  # Z, in normalised Phi like the archives' records
        self.w = np.zeros(N_CLASSES)  # mu = softmax(w): uniform at the start
        self.generation = 0
        self.frames = 0
        self.period_credits = np.zeros(N_CLASSES)
        self.island_rows: list[dict[str, Any]] = []  # islands.csv: a row per island per period end
        self.best_team_rows: list[dict[str, Any]] = []  # best_teams.csv: a row per new best team
        self.teams: Teams | None = None
        self.evaluated_teams: Teams | None = None
        self.last: Evaluation | None = None

    # -- alg. 2, lines 1-7 ---------------------------------------------------------------------------------------
    def start(self) -> None:
        """Random pools per class, teams drawn with ``mu``, one mainland generation, then archives and islands."""
        self.teams = self._random_teams(self.config.population_size, self.config.initial_pool_size)
        self._release_unused()
        generation = self.mainland_generation()
        for island in self.islands:
            island.retrain(self.generator)
        self.archive_elites(generation)
        for island in self.islands:
            island.draw_parent(self.registry, self.target, self.rng)

    def step(self) -> None:
        """One generation of alg. 2's loop (lines 10-14)."""
        plans = self.plan_island_steps()                         # the islands' draws, made first
        generation = self.mainland_generation(plans)             # alg. 2 line 10, alg. 3
        self.island_steps(plans)                                 # alg. 2 line 11, alg. 4 lines 4-6
        if (self.generation - 1) % self.config.migration_period == 0:  # generation 1 was alg. 2 line 7
            self.end_period(generation)                          # alg. 2 lines 12-14

    def _random_teams(self, n_teams: int, pool_size: int = 0) -> Teams:
        """``n_teams`` teams drawn with ``mu`` from fresh random pools of ``pool_size`` policies per class (``0``:
        enough to fill every slot [A]), registered as ``init`` policies of this generation."""
        pool = pool_size or -(-n_teams * self.layout.n_agents // N_CLASSES)
        pools = [self.registry.add(random_vectors(pool, self.generator, scale=self.config.init_scale), c, "init",
                                   self.generation) for c in range(N_CLASSES)]
        return sample_teams(n_teams, self.layout.n_agents, softmax(self.w), pools, self.rng,
                            self.config.shared_class_policy, self._fixed_classes())

    def _fixed_classes(self) -> np.ndarray | None:
        """The preset's class of every slot where ``composition="preset"``; ``None`` where ``mu`` draws them."""
        return np.asarray(self.layout.agent_classes) if self.config.composition == "preset" else None

    # -- alg. 3 ----------------------------------------------------------------------------------------------------
    def mainland_generation(self, plans: Sequence[IslandPlan] = ()):
        """Evaluate every team on one episode, feed the buffers, and evolve the population (alg. 3, l. 2-12).

        The first ES step of each of ``plans`` (:meth:`plan_island_steps`) plays in the same engine call: one
        rollout of many teams costs about as much as one of few."""
        teams = self.teams
        with_es = [(island, plan) for island, plan in zip(self.islands, plans) if plan.es_noise]
        evaluation, *es_evaluations = self.evaluator.evaluate_together(
            [(teams.classes, self.registry.vectors(teams.ids.reshape(-1)))]
            + [island.first_es_teams(plan) for island, plan in with_es], record=True)
        for (_, plan), es_evaluation in zip(with_es, es_evaluations):
            plan.first_es_rollout = es_evaluation.rollout
        self.frames += evaluation.frames
        self.last = evaluation
        self._record_best_team(teams, evaluation)
        self.registry.record_evaluations(teams, evaluation.phi_normalised)
        self.period_credits += evaluation.class_credits.sum(axis=0)
        self._feed_islands(teams, evaluation)
        generation = next_generation(teams, self._selection_fitness(evaluation), self.registry, self.rng,
                                     self.generation, self.config.n_elites, self.config.mutation_prob,
                                     self.config.mutation_fraction, self.config.mutation_std_scale,
                                     self.config.crossover)
        self.evaluated_teams, self.teams = teams, generation.teams
        if self.config.immigrants:
            kept = len(generation.teams) - self.config.immigrants
            self.teams = Teams.concatenate([generation.teams[:kept], self._random_teams(self.config.immigrants)])
        self.generation += 1
        self._release_unused()
        return generation

    def _selection_fitness(self, evaluation: Evaluation) -> np.ndarray:
        """What the mainland selects on: ``Phi``, or with ``TrainConfig.progress_bonus`` the shaped ``Phi``."""
        if not self.config.progress_bonus:
            return evaluation.phi
        return progress_shaped(evaluation.phi, evaluation.class_credits, float(self.layout.ore_values.sum()),
                               self.config.progress_bonus)

    def _record_best_team(self, teams: Teams, evaluation: Evaluation) -> None:
        """A row of ``best_teams.csv`` when a team refines more than every team before it."""
        best = int(np.argmax(evaluation.refined_fraction))
        record = max([row["refined_fraction"] for row in self.best_team_rows], default=0.0)
        if evaluation.refined_fraction[best] > record:
            self.best_team_rows.append({
                "generation": self.generation, "frames": self.frames,
                "refined_fraction": float(evaluation.refined_fraction[best]),
                "phi0_norm": float(evaluation.phi_normalised[best, 0]),
                "phi1_norm": float(evaluation.phi_normalised[best, 1]),
                **team_origins(self.registry, teams.ids[best])})

    def _feed_islands(self, teams: Teams, evaluation: Evaluation) -> None:
        """Every mainland transition to its class's buffer; every policy's behaviour to its island."""
        r = evaluation.rollout
        classes = torch.tensor(teams.classes)
        for island in self.islands:
            island.buffer.add_rollout(r.obs, r.actions, r.next_obs, r.utility, classes, island.cls)
            team, slot = np.nonzero(teams.classes == island.cls)
            ids, first = np.unique(teams.ids[team, slot], return_index=True)
            island.observe(ids, r.next_obs[team[first], :, slot[first]], r.actions[team[first], :, slot[first]])
            island.catalogue()

    def archive_elites(self, generation) -> None:
        """Alg. 3, line 13: the elite teams' policies become the elite archives (with normalised Phi)."""
        elites = generation.elites
        for island in self.islands:
            island.archive_elites(self.registry, self.evaluated_teams[elites],
                                  self.last.phi_normalised[elites], generation.rank[elites] == 0)

    # -- alg. 4, lines 4-6, in lock step ------------------------------------------------------------------------
    def plan_island_steps(self) -> list[IslandPlan]:
        """Each island's random draws of this generation, made before the mainland's generation in the order the
        islands step in (ES noise, then DDPG minibatches, island by island)."""
        return [island.plan_steps(self.generator, int((self.teams.classes == island.cls).sum()))
                for island in self.islands]

    def island_steps(self, plans: list[IslandPlan]) -> None:
        for island, plan in zip(self.islands, plans):
            self.frames += island.es_steps(plan, self.evaluator)
            island.ddpg_steps(plan)

    # -- the end of a period ------------------------------------------------------------------------------------
    def end_period(self, generation) -> None:
        """Archives (alg. 3 l. 13, alg. 4 l. 7), the mu update (alg. 2 l. 12), migration (l. 13-14), and each
        island's next period (alg. 4 l. 2-3)."""
        self.archive_elites(generation)
        for island in self.islands:
            _, frames, diagnostics = island.end_period(self.registry, self.evaluator, self.generation)
            self.frames += frames
            self.island_rows.append({"frames": self.frames, **diagnostics})
        self.w = update_weights(self.w, self.period_credits, self.config.mu_learning_rate, self.config.mu_entropy)
        self.period_credits = np.zeros(N_CLASSES)
        self.teams = migrate(self.teams, self.config.n_elites, [island.elite.ids for island in self.islands],
                             softmax(self.w), self.rng, self.config.shared_class_policy, self._fixed_classes())
        self._release_unused()
        for island in self.islands:
            island.retrain(self.generator)
            island.draw_parent(self.registry, self.target, self.rng)

    def _release_unused(self) -> None:
        """Free the weights of policies that are neither in a team nor in an elite archive (the novelty archive
        keeps behaviours, not weights), so that memory stays bounded over millions of frames."""
        live = set(self.teams.ids.reshape(-1).tolist())
        if self.evaluated_teams is not None:  # kept until the next generation, for the Pareto-front output
            live.update(self.evaluated_teams.ids.reshape(-1).tolist())
        for island in self.islands:
            live.update(island.elite.ids.tolist())
        self.registry.release_all_except(live)

    # -- reporting -----------------------------------------------------------------------------------------------
    def metrics_row(self) -> dict[str, Any]:
        ev = self.last
        row: dict[str, Any] = {**team_metrics(ev.phi_normalised, ev.refined_fraction),
                               **slot_shares(self.registry, self.teams[:self.config.n_elites])}
        mu = mu_columns(softmax(self.w))
        for c, name in enumerate(CLASS_NAMES):
            island = self.islands[c]
            row[f"mu_{name}"] = mu[f"mu_{name}"]
            row[f"elite_archive_{name}"] = len(island.elite)
            row[f"novelty_archive_{name}"] = len(island.novelty)
            for key in ("ae_loss", "es_novelty", "critic_loss", "actor_loss"):
                row[f"{key}_{name}"] = island.stats.get(key, float("nan"))
        return row

    def pareto_front(self) -> tuple[pd.DataFrame, dict[str, torch.Tensor]]:
        """The last evaluated population's non-dominated teams: a table, and their classes, ids and weights; and
        its best team."""
        ev, teams = self.last, self.evaluated_teams
        on_front = front_indices(ev.phi_normalised)
        vectors = self.registry.vectors(teams.ids[on_front].reshape(-1)).reshape(len(on_front), teams.team_size, -1)
        best = int(np.argmax(ev.refined_fraction))
        return front_outputs(ev.phi[on_front], ev.phi_normalised[on_front], ev.refined_fraction[on_front],
                             teams.classes[on_front], vectors, (teams.classes[best], self.registry.vectors(teams.ids[best])),
                             teams=on_front, extra={"ids": torch.from_numpy(teams.ids[on_front].copy())})

    def write_files(self, out: Path, final: bool) -> None:
        """MOI-IM's own files: the diagnostics after every generation, the lineage at the end."""
        write_csv_atomic(out / "islands.csv", pd.DataFrame(self.island_rows, columns=ISLAND_COLUMNS))
        write_csv_atomic(out / "best_teams.csv", pd.DataFrame(self.best_team_rows, columns=BEST_TEAM_COLUMNS))
        if final:
            self.registry.write_lineage(out / "lineage.csv")

    # -- checkpoints ---------------------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        return {
            "w": torch.from_numpy(self.w.copy()), "period_credits": torch.from_numpy(self.period_credits.copy()),
            "rng": self.rng.bit_generator.state, "generator": self.generator.get_state(),
            "registry": self.registry.state_dict(),
            "islands": [island.state_dict() for island in self.islands],
            "teams": {"ids": torch.from_numpy(self.teams.ids.copy()),
                      "classes": torch.from_numpy(self.teams.classes.copy())},
            "evaluated_teams": {"ids": torch.from_numpy(self.evaluated_teams.ids.copy()),
                                "classes": torch.from_numpy(self.evaluated_teams.classes.copy())},
            "island_rows": self.island_rows, "best_team_rows": self.best_team_rows,
            "last": {name: torch.from_numpy(np.array(getattr(self.last, name))) for name in _KEPT_EVALUATION},
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.w, self.period_credits = state["w"].numpy().copy(), state["period_credits"].numpy().copy()
        self.rng.bit_generator.state = state["rng"]
        self.generator.set_state(state["generator"])
        self.registry = PolicyRegistry.from_state_dict(state["registry"])
        for island, island_state in zip(self.islands, state["islands"]):
            island.load_state_dict(island_state)
        self.teams = Teams(state["teams"]["ids"].numpy(), state["teams"]["classes"].numpy())
        self.evaluated_teams = Teams(state["evaluated_teams"]["ids"].numpy(),
                                     state["evaluated_teams"]["classes"].numpy())
        self.island_rows, self.best_team_rows = list(state["island_rows"]), list(state["best_team_rows"])
        self.last = Evaluation(**{name: state["last"][name].numpy() for name in _KEPT_EVALUATION},
                               frames=0, rollout=None)


_KEPT_EVALUATION = ("phi", "phi_normalised", "refined_fraction", "class_credits")
"""What a checkpoint keeps of the last evaluation: enough for the metrics and the Pareto-front outputs."""


def load_config(out: str | Path) -> TrainConfig:
    """The config of the MOI-IM run in ``out`` (its ``config.json``)."""
    algorithm, values = read_config(out)
    if algorithm != MOIIM.ALGORITHM:
        raise ValueError(f"{out} holds a run of {algorithm}, not of {MOIIM.ALGORITHM}")
    return TrainConfig.from_dict(values)
