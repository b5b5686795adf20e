"""MO-AIM (Dixit & Tumer, GECCO 2023; spec 4.2): islands that improve actors by PPO on the class utility, a PCA
behaviour archive per island, three NSGA-II mainlands, a softmax per island over the mainlands, and migration.

One generation (one ``metrics.csv`` row):

1. **Mainlands.** The teams of all ``n_mainlands`` mainlands play one episode each, in one engine batch, on the
   run's layout (``moiim.evaluation.TeamEvaluator``); each mainland then takes one NSGA-II generation
   (``moiim.mainland.next_generation``: rank and crowding, ``n_elites`` elites, crowded tournaments, crossover and
   MOI-IM's Gaussian mutation). Every team has the preset's composition; each slot holds its own policy.
   The class utility (eq. 9) each class earned on each mainland is summed over the period: the ``u`` of the mu
   update.
2. **Islands.** Each island (one per class) takes ``island_iterations`` iterations: draw an actor uniformly from
   its population, perturb it (``moiim.mainland.mutate``: ``N(0, (0.1 |w|)^2)`` on a fraction 0.15 of its weights),
   improve it by SB3's PPO (``baselines.policy_gradient``) on the class utility with ``rollout_episodes``
   episodes of the island (the class's agents of the layout alone, all playing it; one sub-env per agent and
   episode) for ``ppo_rollouts`` rollouts, and add the product to the population; it then plays one episode on
   the island to describe it (``baselines.behaviour.describe``), and its descriptor joins the island's data set.
   The island's PPO keeps its value network from one iteration to the next; the actor, a fresh Adam and the
   exploration noise (``ppo_log_std_init``) are set anew each iteration [A].
3. **Every ``migration_period`` generations** (a period): the policies of every mainland's elite teams go to their
   class's island (each described by an episode there, unless already in it); each island fits a PCA to its data
   set (the last ``dataset_capacity`` descriptors) and rebuilds its population as an unstructured archive in it
   (``baselines.behaviour.unstructured_archive``: the higher-utility actor wins where two overlap; the overlap
   distance is ``archive_threshold`` times the data set's spread in the space, and the archive holds at most
   ``archive_capacity``) [A]; each island's ``mu`` over the mainlands moves by ``moiim.composition.update_weights``
   with the period's utilities; then each mainland keeps its elites and the rest of its teams are drawn from the
   islands by ``mu``: every actor of island ``c`` is allocated to one mainland drawn from ``mu_c``, and a class-``c``
   slot of a new team on mainland ``m`` takes an actor uniformly from those allocated to ``m`` (from the whole
   island when none was) [A].

Frames: every engine step of an episode is one frame, everywhere: the mainlands' episodes, every PPO rollout
step of every episode, and the episodes that describe actors. The reported curve (``best_refined_fraction``,
``hypervolume``, ``pareto_front.csv``) is over the teams of all mainlands at their last evaluation: "the best team
over the three mainlands". ``lineage.csv`` (written at the end of a run) has every policy with its
parents; the islands' products are ``mutation+ppo``.

Randomness: a ``numpy.random.Generator`` seeded by ``seed`` for every draw of the mainlands, islands and
migration, a ``torch.Generator`` for the initial actors, and SB3's draws under ``baselines.policy_gradient.seeded``
keyed by ``(seed, island, iteration)``. A checkpoint holds the registry of policies, the populations, data sets,
mainland teams, weights ``w``, the generator state and each island's PPO weights (its value network), all as
tensors and plain values: a resumed run continues bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import torch

from baselines import allocation
from baselines.behaviour import describe, fit_pca, island_layout, unstructured_archive
from baselines.policy_gradient import AgentVecEnv, PolicyGradientConfig, actor_vector, load_actor_vector, \
    make_ppo, reset_exploration, seeded
from mining_env.config import CLASS_NAMES, N_CLASSES, layout_for_seed
from mining_env.engine import BatchedMiningEngine
from moiim import composition
from moiim.evaluation import TeamEvaluator
from moiim.mainland import MainlandSettings, mutate, next_generation
from moiim.policy import n_parameters, random_vectors
from moiim.registry import PolicyRegistry
from moiim.run.config import check_number
from moiim.run.directory import front_outputs
from moiim.run.fronts import front_indices, team_metrics
from moiim.teams import Teams
from moiim.validation import check, is_int

@dataclass(frozen=True)
class MOAIMConfig(MainlandSettings, PolicyGradientConfig):
    """A MO-AIM run (spec 4.2): the run's and PPO's fields (``baselines.policy_gradient.PolicyGradientConfig``), each
    mainland's (``moiim.mainland.MainlandSettings``, MOI-IM's: its mutation also perturbs the islands' actors) and
    the islands' below. Two runs with equal configs write equal files."""

    n_mainlands: int = 3
    """NSGA-II mainlands (the paper: "three instances ... for the mainlands in MO-AIM")."""
    init_scale: float = 1.0
    """Factor on the initial actors' weights (``moiim.policy.random_vectors``; 1: the actor's own init). [A]"""
    island_population: int = 10
    """Random actors each island starts with. [A: spec 4.2]"""
    island_iterations: int = 1
    """Island iterations (draw, perturb, PPO, describe) per island per generation. [A]"""
    ppo_rollouts: int = 1
    """PPO rollouts (and updates) per island iteration, each ``rollout_episodes`` episodes. [A]"""
    migration_period: int = 10
    """Generations between two migrations. [A: MOI-IM's]"""
    archive_capacity: int = 50
    """Most actors an island's archive (its population after a migration) holds. [A]"""
    archive_threshold: float = 0.05
    """Two actors overlap in the behaviour space within this distance, in units of the data set's spread there
    (its RMS distance to its mean). [A]"""
    dataset_capacity: int = 2000
    """Descriptors an island's PCA is fitted to: the newest ones. [A]"""
    mu_learning_rate: float = 1e-5
    """``alpha`` of each island's update over the mainlands (paper 4.2.2)."""
    mu_entropy: float = 0.01
    """``nu`` of that update (paper 4.2.2)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        owner = type(self).__name__
        for name, low in (("n_mainlands", 1), ("island_population", 1), ("island_iterations", 0), ("ppo_rollouts", 1),
                          ("migration_period", 1), ("archive_capacity", 1), ("dataset_capacity", 2)):
            value = getattr(self, name)
            check(owner, name, value, is_int(value) and value >= low, f"expected an integer >= {low}")
        check_number(owner, "init_scale", self.init_scale, 0.0)
        for name in ("archive_threshold", "mu_learning_rate", "mu_entropy"):
            check_number(owner, name, getattr(self, name), 0.0, strict=False)


class _Island:
    """One class's island: its population (ids, descriptors, utilities), data set, engine and PPO."""

    def __init__(self, cls: int, config: MOAIMConfig, env, layout, key: tuple[int, ...]):
        self.cls, self.env = cls, env
        self.layout = island_layout(layout, cls)
        engine = BatchedMiningEngine(env.replace(allow_unreachable=True), self.layout,
                                     batch_size=config.rollout_episodes, device=config.device)
        self.venv = AgentVecEnv(engine, range(self.layout.n_agents))
        self.model = make_ppo(self.venv, env.max_steps, config.ppo_minibatches, config.ppo_settings(),
                              config.ppo_log_std_init, key)
        self.ids = np.zeros(0, dtype=np.int64)
        self.descriptors = np.zeros((0, 2 * env.max_steps))
        self.utility = np.zeros(0)
        self.dataset = np.zeros((0, 2 * env.max_steps))
        self.iterations = 0
        self.last_product_utility = float("nan")

    def add(self, ids: np.ndarray, behaviour, capacity: int) -> None:
        self.ids = np.concatenate([self.ids, ids])
        self.descriptors = np.vstack([self.descriptors, behaviour.descriptors])
        self.utility = np.concatenate([self.utility, behaviour.utility])
        self.dataset = np.vstack([self.dataset, behaviour.descriptors])[-capacity:]

    def state_dict(self) -> dict[str, Any]:
        return {"ids": torch.from_numpy(self.ids.copy()), "descriptors": torch.from_numpy(self.descriptors.copy()),
                "utility": torch.from_numpy(self.utility.copy()), "dataset": torch.from_numpy(self.dataset.copy()),
                "iterations": self.iterations, "last_product_utility": self.last_product_utility,
                "policy": {k: v.clone() for k, v in self.model.policy.state_dict().items()}}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.ids, self.descriptors = state["ids"].numpy().copy(), state["descriptors"].numpy().copy()
        self.utility, self.dataset = state["utility"].numpy().copy(), state["dataset"].numpy().copy()
        self.iterations, self.last_product_utility = state["iterations"], state["last_product_utility"]
        self.model.policy.load_state_dict(state["policy"])


class MOAIMLearner:
    ALGORITHM = "moaim"
    CHECKPOINT_FORMAT = 1

    def __init__(self, config: MOAIMConfig):
        self.config = config
        self.env = config.env_config()
        self.layout = layout_for_seed(self.env)
        self.classes = np.asarray(self.layout.agent_classes, dtype=np.int64)
        self.evaluator = TeamEvaluator(self.env, self.layout, torch.device(config.device))
        self.rng = np.random.default_rng(config.seed)
        self.registry = PolicyRegistry(n_parameters())
        self.islands = [_Island(c, config, self.env, self.layout, (config.seed, 2, c)) for c in range(N_CLASSES)]
        self.w = np.zeros((N_CLASSES, config.n_mainlands))  # per island, over the mainlands
        self.period_utility = np.zeros((N_CLASSES, config.n_mainlands))
        self.teams: list[Teams] = []
        self.evaluated: list[Teams] = []
        self.elites: list[np.ndarray] = []
        self.last: dict[str, np.ndarray] = {}
        self.generation = 0
        self.frames = 0

    # -- the run ----------------------------------------------------------------------------------------------
    def start(self) -> None:
        """Random island populations, described; mainland teams drawn from them; generation 1."""
        generator = torch.Generator().manual_seed(self.config.seed)
        for island in self.islands:
            vectors = random_vectors(self.config.island_population, generator, scale=self.config.init_scale)
            ids = self.registry.add(vectors, island.cls, "init", 0)
            island.add(ids, self._describe(island, vectors), self.config.dataset_capacity)
        self.teams = [self._draw_teams(self.config.population_size, m) for m in range(self.config.n_mainlands)]
        self.step()

    def step(self) -> None:
        self._mainlands()
        for island in self.islands:
            products = [self._island_iteration(island) for _ in range(self.config.island_iterations)]
            if products:
                ids = np.array(products, dtype=np.int64)
                behaviour = self._describe(island, self.registry.vectors(ids))
                island.add(ids, behaviour, self.config.dataset_capacity)
                island.last_product_utility = float(behaviour.utility[-1])
        self.generation += 1
        if self.generation % self.config.migration_period == 0:
            self._end_period()
        self._release_unused()

    def _mainlands(self) -> None:
        """Every mainland's teams play one episode (one batch), then one NSGA-II generation each."""
        n, size = self.config.n_mainlands, self.config.population_size
        playing = Teams.concatenate(self.teams)
        evaluation = self.evaluator.evaluate(playing.classes, self.registry.vectors(playing.ids.reshape(-1)),
                                             record=True)
        self.frames += evaluation.frames
        self.registry.record_evaluations(playing, evaluation.phi_normalised)
        utility = evaluation.rollout.utility.double().sum(dim=1).cpu().numpy().reshape(n, size, -1)  # (m, team, S)
        for c in range(N_CLASSES):
            self.period_utility[c] += utility[:, :, self.classes == c].sum(axis=(1, 2))
        self.last = {name: getattr(evaluation, name) for name in ("phi", "phi_normalised", "refined_fraction")}
        self.evaluated, self.elites, teams = [], [], []
        for m in range(n):
            rows = slice(m * size, (m + 1) * size)
            generation = next_generation(self.teams[m], evaluation.phi[rows], self.registry, self.rng,
                                         self.generation, self.config.n_elites, self.config.mutation_prob,
                                         self.config.mutation_fraction, self.config.mutation_std_scale,
                                         self.config.crossover)
            self.evaluated.append(self.teams[m])
            self.elites.append(generation.elites)
            teams.append(generation.teams)
        self.teams = teams

    def _island_iteration(self, island: _Island) -> int:
        """Draw, perturb, improve by PPO on the class utility; returns the product's id."""
        cfg = self.config
        parent = int(island.ids[self.rng.integers(len(island.ids))])
        vector = mutate(self.registry.vectors([parent])[0], self.rng, cfg.mutation_fraction, cfg.mutation_std_scale)
        model = island.model
        load_actor_vector(model.policy, vector)
        reset_exploration(model, cfg.ppo_log_std_init)
        frames_before = island.venv.frames
        with seeded(cfg.seed, 1, island.cls, island.iterations):
            model.learn(total_timesteps=cfg.ppo_rollouts * model.n_steps * island.venv.num_envs)
        self.frames += island.venv.frames - frames_before
        island.iterations += 1
        return int(self.registry.add(actor_vector(model.policy), island.cls, "mutation+ppo", self.generation,
                                     [[parent]])[0])

    def _describe(self, island: _Island, vectors: torch.Tensor):
        behaviour = describe(self.env, island.layout, vectors, self.config.device)
        self.frames += behaviour.frames
        return behaviour

    def _end_period(self) -> None:
        """Elites to the islands, each island's archive, the mu updates, and migration to the mainlands."""
        cfg = self.config
        for island in self.islands:
            migrants = []
            for teams, elites in zip(self.evaluated, self.elites):
                elite = teams[elites]
                migrants += elite.ids[elite.classes == island.cls].tolist()
            new = np.array([i for i in dict.fromkeys(migrants) if i not in set(island.ids.tolist())], dtype=np.int64)
            if len(new):
                island.add(new, self._describe(island, self.registry.vectors(new)), cfg.dataset_capacity)
            pca = fit_pca(island.dataset)
            kept = unstructured_archive(pca.project(island.descriptors), island.utility,
                                        cfg.archive_threshold * pca.spread, cfg.archive_capacity)
            island.ids, island.descriptors, island.utility = \
                island.ids[kept], island.descriptors[kept], island.utility[kept]
        for c in range(N_CLASSES):
            self.w[c] = composition.update_weights(self.w[c], self.period_utility[c], cfg.mu_learning_rate, cfg.mu_entropy)
        self.period_utility[:] = 0.0
        allocated = [allocation.allocate(composition.softmax(self.w[c]), len(self.islands[c].ids), self.rng)
                     for c in range(N_CLASSES)]
        self.teams = [Teams.concatenate([teams[:cfg.n_elites],
                                         self._draw_teams(cfg.population_size - cfg.n_elites, m, allocated)])
                      for m, teams in enumerate(self.teams)]

    def _draw_teams(self, n: int, mainland: int, allocated: list[np.ndarray] | None = None) -> Teams:
        """``n`` teams of the preset's composition for ``mainland``: each class-``c`` slot an actor of island ``c``
        drawn uniformly from those allocated to this mainland (all of the island's, if none or no allocation)."""
        ids = np.empty((n, len(self.classes)), dtype=np.int64)
        for c, island in enumerate(self.islands):
            pool = island.ids
            if allocated is not None and (allocated[c] == mainland).any():
                pool = island.ids[allocated[c] == mainland]
            slots = np.flatnonzero(self.classes == c)
            ids[:, slots] = pool[self.rng.integers(len(pool), size=(n, len(slots)))]
        return Teams(ids, np.tile(self.classes, (n, 1)))

    def _release_unused(self) -> None:
        """Free the weights of policies that are in no team, no last-evaluated team and no island population."""
        live = {int(i) for teams in self.teams + self.evaluated for i in teams.ids.reshape(-1)}
        for island in self.islands:
            live.update(island.ids.tolist())
        self.registry.release_all_except(live)

    # -- reporting --------------------------------------------------------------------------------------------
    def metrics_row(self) -> dict[str, Any]:
        row = team_metrics(self.last["phi_normalised"], self.last["refined_fraction"])
        size = self.config.population_size
        for m in range(self.config.n_mainlands):
            row[f"best_refined_fraction_mainland{m}"] = float(self.last["refined_fraction"][m * size:(m + 1) * size]
                                                              .max())
        for c, name in enumerate(CLASS_NAMES):
            for m, p in enumerate(composition.softmax(self.w[c])):
                row[f"mu_{name}_mainland{m}"] = float(p)
            row[f"island_population_{name}"] = len(self.islands[c].ids)
            row[f"island_utility_{name}"] = self.islands[c].last_product_utility
        return row

    def pareto_front(self) -> tuple[pd.DataFrame, dict]:
        """The non-dominated teams of every mainland's last evaluation (one per distinct point), and its best team."""
        teams = Teams.concatenate(self.evaluated)
        on_front = front_indices(self.last["phi_normalised"])
        vectors = self.registry.vectors(teams.ids[on_front].reshape(-1)).reshape(len(on_front), teams.team_size, -1)
        best = int(np.argmax(self.last["refined_fraction"]))
        return front_outputs(self.last["phi"][on_front], self.last["phi_normalised"][on_front],
                             self.last["refined_fraction"][on_front], teams.classes[on_front], vectors,
                             (teams.classes[best], self.registry.vectors(teams.ids[best])), teams=on_front)

    def write_files(self, out: Path, final: bool) -> None:
        """MO-AIM's own file: ``lineage.csv`` at the end of a run."""
        if final:
            self.registry.write_lineage(out / "lineage.csv")

    # -- checkpoints ------------------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        def teams(items):
            return [{"ids": torch.from_numpy(t.ids.copy()), "classes": torch.from_numpy(t.classes.copy())}
                    for t in items]

        return {"registry": self.registry.state_dict(),
                "rng": self.rng.bit_generator.state, "w": torch.from_numpy(self.w.copy()),
                "period_utility": torch.from_numpy(self.period_utility.copy()),
                "teams": teams(self.teams), "evaluated": teams(self.evaluated),
                "elites": [torch.from_numpy(np.asarray(e, dtype=np.int64).copy()) for e in self.elites],
                "last": {k: torch.from_numpy(np.array(v)) for k, v in self.last.items()},
                "islands": [island.state_dict() for island in self.islands]}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.registry = PolicyRegistry.from_state_dict(state["registry"])
        self.rng.bit_generator.state = state["rng"]
        self.w, self.period_utility = state["w"].numpy().copy(), state["period_utility"].numpy().copy()
        self.teams = [Teams(t["ids"].numpy(), t["classes"].numpy()) for t in state["teams"]]
        self.evaluated = [Teams(t["ids"].numpy(), t["classes"].numpy()) for t in state["evaluated"]]
        self.elites = [e.numpy().copy() for e in state["elites"]]
        self.last = {k: v.numpy().copy() for k, v in state["last"].items()}
        for island, island_state in zip(self.islands, state["islands"]):
            island.load_state_dict(island_state)
