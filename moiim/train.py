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

The run directory holds ``config.json`` (:func:`config_json`: the config and the environment version),
``metrics.csv`` (a row per generation), ``pareto_front.csv`` and ``pareto_teams.pt`` (the final population's
non-dominated teams and their weights), ``lineage.csv`` (every policy and its parents), ``checkpoint.pt`` and
``training.png``. All are written atomically.
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import pandas as pd
import torch
from tqdm import tqdm

from leaderboard.metrics import hypervolume, pareto_front
from mining_env import ENV_VERSION
from mining_env.config import CLASS_NAMES, N_CLASSES, layout_for_seed
from moiim.composition import softmax, update_weights
from moiim.config import RUN_CONTROL_FIELDS, TrainConfig
from moiim.diagnostics import BEST_TEAM_COLUMNS, ISLAND_COLUMNS, slot_shares, team_origins
from moiim.evaluation import Evaluation, TeamEvaluator
from moiim.island import Island, IslandPlan
from moiim.mainland import next_generation, progress_shaped
from moiim.migration import migrate
from moiim.policy import n_parameters, random_vectors
from moiim.registry import PolicyRegistry
from moiim.storage import load_checkpoint, save_checkpoint, write_csv_atomic, write_json_atomic
from moiim.teams import Teams, sample_teams

_log = logging.getLogger("moiim")

CHECKPOINT = "checkpoint.pt"
CHECKPOINT_FORMAT = 4
"""Bumped whenever a checkpoint's content changes meaning (2: the islands record every slot a policy plays;
3: the diagnostics of ``islands.csv`` and ``best_teams.csv``; 4: the islands' Adam states are one flat tensor per
network, ``moiim.flat_parameters``)."""


class MOIIM:
    """The state of a MOI-IM run and the steps of alg. 2 that change it."""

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
        self.wall_seconds = 0.0
        self.period_credits = np.zeros(N_CLASSES)
        self.metrics: list[dict[str, Any]] = []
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
        best = int(np.argmax(ev.refined_fraction))
        row: dict[str, Any] = {
            "generation": self.generation, "frames": self.frames, "wall_seconds": round(self.wall_seconds, 3),
            "best_refined_fraction": float(ev.refined_fraction[best]),
            "mean_refined_fraction": float(ev.refined_fraction.mean()),
            "hypervolume": hypervolume(ev.phi_normalised),
            "best_phi0_normalised": float(ev.phi_normalised[:, 0].max()),
            "best_phi1_normalised": float(ev.phi_normalised[:, 1].max()),
            **slot_shares(self.registry, self.teams[:self.config.n_elites]),
        }
        mu = softmax(self.w)
        for c, name in enumerate(CLASS_NAMES):
            island = self.islands[c]
            row[f"mu_{name}"] = float(mu[c])
            row[f"elite_archive_{name}"] = len(island.elite)
            row[f"novelty_archive_{name}"] = len(island.novelty)
            for key in ("ae_loss", "es_novelty", "critic_loss", "actor_loss"):
                row[f"{key}_{name}"] = island.stats.get(key, float("nan"))
        return row

    def pareto_front(self) -> tuple[pd.DataFrame, dict[str, torch.Tensor]]:
        """The last evaluated population's non-dominated teams: a table, and their classes and weights."""
        ev, teams = self.last, self.evaluated_teams
        front = pareto_front(ev.phi_normalised)
        on_front = [int(np.flatnonzero((ev.phi_normalised == point).all(axis=1))[0]) for point in front]
        table = pd.DataFrame({
            "team": on_front, "phi0": ev.phi[on_front, 0], "phi1": ev.phi[on_front, 1],
            "phi0_norm": ev.phi_normalised[on_front, 0], "phi1_norm": ev.phi_normalised[on_front, 1],
            "refined_fraction": ev.refined_fraction[on_front],
            **{f"n_{name}": teams.composition()[on_front, c] for c, name in enumerate(CLASS_NAMES)},
        })
        weights = {"classes": torch.from_numpy(teams.classes[on_front].copy()),
                   "ids": torch.from_numpy(teams.ids[on_front].copy()),
                   "vectors": self.registry.vectors(teams.ids[on_front].reshape(-1)).reshape(
                       len(on_front), teams.team_size, -1)}
        return table, weights

    # -- checkpoints ---------------------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        return {
            "format": CHECKPOINT_FORMAT,
            "config": self.config.to_dict(), "generation": self.generation, "frames": self.frames,
            "wall_seconds": self.wall_seconds, "w": torch.from_numpy(self.w.copy()),
            "period_credits": torch.from_numpy(self.period_credits.copy()),
            "rng": self.rng.bit_generator.state, "generator": self.generator.get_state(),
            "registry": self.registry.state_dict(),
            "islands": [island.state_dict() for island in self.islands],
            "teams": {"ids": torch.from_numpy(self.teams.ids.copy()),
                      "classes": torch.from_numpy(self.teams.classes.copy())},
            "evaluated_teams": {"ids": torch.from_numpy(self.evaluated_teams.ids.copy()),
                                "classes": torch.from_numpy(self.evaluated_teams.classes.copy())},
            "metrics": self.metrics, "island_rows": self.island_rows, "best_team_rows": self.best_team_rows,
            "last": {name: torch.from_numpy(np.array(getattr(self.last, name))) for name in _KEPT_EVALUATION},
        }

    @classmethod
    def from_state_dict(cls, state: dict[str, Any]) -> "MOIIM":
        run = cls(TrainConfig.from_dict(state["config"]))
        run.generation, run.frames, run.wall_seconds = state["generation"], state["frames"], state["wall_seconds"]
        run.w, run.period_credits = state["w"].numpy().copy(), state["period_credits"].numpy().copy()
        run.rng.bit_generator.state = state["rng"]
        run.generator.set_state(state["generator"])
        run.registry = PolicyRegistry.from_state_dict(state["registry"])
        for island, island_state in zip(run.islands, state["islands"]):
            island.load_state_dict(island_state)
        run.teams = Teams(state["teams"]["ids"].numpy(), state["teams"]["classes"].numpy())
        run.evaluated_teams = Teams(state["evaluated_teams"]["ids"].numpy(),
                                    state["evaluated_teams"]["classes"].numpy())
        run.metrics = list(state["metrics"])
        run.island_rows, run.best_team_rows = list(state["island_rows"]), list(state["best_team_rows"])
        run.last = Evaluation(**{name: state["last"][name].numpy() for name in _KEPT_EVALUATION},
                              frames=0, rollout=None)
        return run


_KEPT_EVALUATION = ("phi", "phi_normalised", "refined_fraction", "class_credits")
"""What a checkpoint keeps of the last evaluation: enough for the metrics and the Pareto-front outputs."""


def _write_outputs(run: MOIIM, out: Path, final: bool) -> None:
    write_csv_atomic(out / "metrics.csv", pd.DataFrame(run.metrics))
    write_csv_atomic(out / "islands.csv", pd.DataFrame(run.island_rows, columns=ISLAND_COLUMNS))
    write_csv_atomic(out / "best_teams.csv", pd.DataFrame(run.best_team_rows, columns=BEST_TEAM_COLUMNS))
    if final:
        table, weights = run.pareto_front()
        write_csv_atomic(out / "pareto_front.csv", table)
        save_checkpoint(out / "pareto_teams.pt", weights)
        run.registry.write_lineage(out / "lineage.csv")


def train(config: TrainConfig, out: str | Path, resume: bool = False, progress: bool = True,
          max_generations: int | None = None) -> pd.DataFrame:
    """Run MOI-IM until ``config.total_frames`` frames, writing into ``out``; returns the metrics.

    A run stops at the end of the first generation that reaches ``total_frames``, so it may run a little past it.
    ``resume=True`` continues from ``out/checkpoint.pt``, whose config must equal ``config`` but for the
    run-control fields (``moiim.config.RUN_CONTROL_FIELDS``: a finished run can be extended); without a
    checkpoint it starts afresh. Either way it logs (``logging``, logger ``moiim``) where it starts from.
    ``max_generations`` stops early, as a kill would.
    """
    out = Path(out)
    checkpoint = out / CHECKPOINT
    if resume and not checkpoint.exists():
        _log.info("--resume: no checkpoint in %s yet; starting the run afresh from generation 0", out)
    if resume and checkpoint.exists():
        state = load_checkpoint(checkpoint)
        written = state.get("format", 1)  # checkpoints before formats were numbered are format 1
        if written != CHECKPOINT_FORMAT:
            raise ValueError(f"--resume: {checkpoint} has checkpoint format {written}, this version reads format "
                             f"{CHECKPOINT_FORMAT}; start the run again in a new directory")
        stored = TrainConfig.from_dict(state["config"])
        if not stored.resumable_as(config):
            raise ValueError(f"--resume: {checkpoint} was written by another config; its config.json is the one "
                             f"to resume with (only {', '.join(RUN_CONTROL_FIELDS)} may change)")
        state["config"] = config.to_dict()
        write_json_atomic(out / "config.json", config_json(config))
        run = MOIIM.from_state_dict(state)
        _log.info("--resume: continuing %s from its checkpoint at generation %d, %d frames", out, run.generation,
                  run.frames)
    else:
        if (out / "metrics.csv").exists() and not resume:
            raise FileExistsError(f"{out} already holds a run; pass --resume to continue it or choose another --out")
        out.mkdir(parents=True, exist_ok=True)
        write_json_atomic(out / "config.json", config_json(config))
        run = MOIIM(config)
        started = time.perf_counter()
        run.start()
        run.wall_seconds += time.perf_counter() - started
        run.metrics.append(run.metrics_row())

    bar = tqdm(total=config.total_frames, initial=min(run.frames, config.total_frames), unit="frame",
               unit_scale=True, disable=not progress, dynamic_ncols=True)
    done, last_checkpoint = 0, time.monotonic()
    while run.frames < config.total_frames and (max_generations is None or done < max_generations):
        started, frames_before = time.perf_counter(), run.frames
        plans = run.plan_island_steps()                                 # the islands' draws, made first
        generation = run.mainland_generation(plans)                     # alg. 2 line 10, alg. 3
        run.island_steps(plans)                                         # alg. 2 line 11, alg. 4 lines 4-6
        if (run.generation - 1) % config.migration_period == 0:       # generation 1 was alg. 2 line 7
            run.end_period(generation)                                  # alg. 2 lines 12-14
        run.wall_seconds += time.perf_counter() - started
        run.metrics.append(run.metrics_row())
        done += 1
        row = run.metrics[-1]
        bar.update(min(run.frames, config.total_frames) - min(frames_before, config.total_frames))
        bar.set_postfix(gen=run.generation, best=f"{row['best_refined_fraction']:.2f}",
                        hv=f"{row['hypervolume']:.3f}")
        minutes = (time.monotonic() - last_checkpoint) / 60
        overdue = 0 < config.checkpoint_minutes <= minutes
        if run.generation % config.checkpoint_every == 0 or overdue:
            save_checkpoint(checkpoint, run.state_dict())
            last_checkpoint = time.monotonic()
        _write_outputs(run, out, final=False)
    bar.close()
    save_checkpoint(checkpoint, run.state_dict())
    _write_outputs(run, out, final=True)
    if run.frames >= config.total_frames:
        from leaderboard.figures import plot_run

        plot_run(out)
    return pd.DataFrame(run.metrics)


def config_json(config: TrainConfig) -> dict[str, Any]:
    """What ``config.json`` holds: the config's fields and the environment version the run played."""
    return {"env_version": ENV_VERSION, **config.to_dict()}


def load_config(out: str | Path) -> TrainConfig:
    """The config of the run in ``out``; its ``env_version`` is dropped (a run written before it was recorded has
    none), ``leaderboard.validate`` is what checks it."""
    values = json.loads((Path(out) / "config.json").read_text())
    values.pop("env_version", None)
    return TrainConfig.from_dict(values)
