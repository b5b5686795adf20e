"""NSGA-II and SPEA2 over whole teams (spec 4.1): pymoo's algorithms, ask and tell, on the batched engine.

The genome is a team: the concatenated flat vectors (``moiim.policy``) of its ``S`` actors, slot by slot, so a
``c3`` genome has ``16 * D`` real variables (``D = moiim.policy.n_parameters()``, 157,744 in all), bounded by
``[-variable_bound, variable_bound]`` [A]. Every slot's class is fixed for the run: the preset's composition by
default, or drawn once per run from ``mu`` (``--mu p0,p1,p2``, or ``--mu-from RUN_DIR``, the final ``mu`` of
e.g. a MOI-IM run, as the paper does) [A]. The initial genomes are the actor's own initialisation
(``moiim.policy.random_vectors``), passed to pymoo as its ``sampling`` [A]; after that pymoo's default operators
for real variables and their defaults do the rest: simulated binary crossover (``eta = 15``, probability 0.9,
each variable with probability 0.5) and polynomial mutation (``eta = 20``, each variable with probability
``1 / n_var``), binary tournaments, and NSGA-II's rank and crowding or SPEA2's strength-and-density survival.

One generation is one ``ask``, one batch of the asked teams on the engine (``moiim.evaluation.TeamEvaluator``:
every team one episode on the run's fixed layout, ``F = -Phi`` because pymoo minimises), one ``tell``. Frames:
``T`` per evaluated team; the first generation evaluates the initial population, every later one the
offspring (``population_size`` teams unless pymoo's duplicate elimination could not make that many).

Randomness: pymoo draws everything from ``algorithm.random_state``, a ``numpy.random.Generator`` seeded by
``setup(problem, seed=seed)``; the initial actors come from a ``torch.Generator`` seeded by ``seed`` (as MOI-IM's
pools); a drawn composition from ``numpy.random.default_rng((seed, 1))``. A checkpoint holds the population (its
genomes, objectives and the per-team values pymoo's survival left on it: rank and crowding, or SPEA2's fitness),
pymoo's generator state and SPEA2's normalisation bounds, and a resumed run rebuilds the algorithm from them, so
that it continues bit for bit (checked by the tests against an uninterrupted run). Nothing is pickled.

pymoo's ``SPEA2`` (and ``NSGA2``) take their operators as default arguments, one object shared by every
instance; ``SPEA2Survival`` keeps normalisation bounds across generations, so two runs in one process would
share them. Every run here builds fresh operators.

Metrics (``metrics.csv``): every row is over the population after the generation's survival, i.e. what the
algorithm keeps of every team it has seen; for NSGA-II its ``population_size`` best by rank and crowding, for
SPEA2 its archive. The hypervolume is that population's, the "front found so far" of spec 4.0.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
import torch
from pymoo.algorithms.moo.nsga2 import NSGA2, RankAndCrowding, binary_tournament
from pymoo.algorithms.moo.nsga3 import HyperplaneNormalization
from pymoo.algorithms.moo.spea2 import SPEA2, SPEA2Survival, spea_binary_tournament
from pymoo.core.evaluator import Evaluator
from pymoo.core.population import Population
from pymoo.core.problem import Problem
from pymoo.core.termination import NoTermination
from pymoo.operators.crossover.sbx import SBX
from pymoo.operators.mutation.pm import PM
from pymoo.operators.selection.tournament import TournamentSelection
from pymoo.problems.static import StaticProblem

from mining_env.config import N_CLASSES, layout_for_seed
from moiim.evaluation import Evaluation, TeamEvaluator
from moiim.policy import layer_sizes, n_parameters, random_vectors
from moiim.run.config import RunConfig, check_number
from moiim.run.directory import front_outputs, mu_columns
from moiim.run.fronts import front_indices, team_metrics
from moiim.validation import check, is_int

_log = logging.getLogger("baselines")


def draw_composition(mu, team_size: int, rng: np.random.Generator) -> np.ndarray:
    """``(team_size,)`` slot classes drawn from ``Categorical(mu)``, sorted (rovers, excavators, refiners: the
    engines' agent order)."""
    mu = np.asarray(mu, dtype=np.float64)
    return np.sort(rng.choice(N_CLASSES, size=team_size, p=mu / mu.sum()))


@dataclass(frozen=True)
class EvolutionConfig(RunConfig):
    """A run of NSGA-II or SPEA2 over whole teams (spec 4.1). Two runs with equal configs write equal files."""

    population_size: int = 20
    """Teams in the population, and offspring per generation. [A: MOI-IM's mainland size; the paper gives none]"""
    variable_bound: float = 5.0
    """Every weight of the genome lies in ``[-variable_bound, variable_bound]`` (pymoo's ``xl``, ``xu``; SBX and
    polynomial mutation scale their steps by the range). [A]"""
    init_scale: float = 1.0
    """Factor on the initial actors' weights and biases (``moiim.policy.random_vectors``; ``1.0``: PyTorch's
    default ``nn.Linear`` init, the actor's own). [A]"""
    mu: tuple[float, float, float] | None = None
    """Team composition: ``None`` plays the preset's; a distribution ``(rover, excavator, refiner)`` draws each
    slot's class from it once per run (``--mu``, ``--mu-from``). [A: the draw; the paper uses MOI-IM's learnt mu]"""
    mu_from: str = ""
    """Where ``mu`` was read (``--mu-from RUN_DIR``), for the record only: a resumed run keeps the ``mu`` above."""

    def __post_init__(self) -> None:
        super().__post_init__()
        owner = type(self).__name__
        check(owner, "population_size", self.population_size, is_int(self.population_size)
              and self.population_size >= 2, "expected an integer >= 2 (pymoo's mating needs two parents)")
        check_number(owner, "variable_bound", self.variable_bound, 0.0)
        check_number(owner, "init_scale", self.init_scale, 0.0)
        if self.mu is not None:
            try:
                mu = tuple(float(p) for p in self.mu)
            except (TypeError, ValueError):
                mu = ()
            check(owner, "mu", self.mu, len(mu) == N_CLASSES and all(math.isfinite(p) and p >= 0 for p in mu)
                  and abs(sum(mu) - 1) <= 1e-6, f"expected None or {N_CLASSES} probabilities (rover, excavator, "
                  "refiner) that sum to 1")
            object.__setattr__(self, "mu", mu)
        check(owner, "mu_from", self.mu_from, isinstance(self.mu_from, str), "expected a path string ('' for none)")
        check(owner, "mu_from", self.mu_from, not self.mu_from or self.mu is not None,
              "expected '' when mu is None: it records where mu was read")
        bound = self.init_scale / math.sqrt(min(layer_sizes()[:-1]))  # the widest initial weights' bound
        check(owner, "variable_bound", self.variable_bound, bound < self.variable_bound,
              f"expected a bound above the initial weights' ({bound:.3g} at init_scale={self.init_scale})")


@dataclass(frozen=True)
class NSGA2Config(EvolutionConfig):
    """NSGA-II over whole teams: pymoo's ``NSGA2`` with its default operators (spec 4.1)."""


@dataclass(frozen=True)
class SPEA2Config(EvolutionConfig):
    """SPEA2 over whole teams: pymoo's ``SPEA2`` with its default operators and a fresh ``SPEA2Survival``
    (normalised, pymoo's default) per run (spec 4.1)."""


_INDIVIDUAL_VALUES = ("phi", "phi_normalised", "refined_fraction")
"""What each team of the population carries besides its genome: its episode's outcome."""


class Evolution:
    """A pymoo genetic algorithm over teams, driven by ask and tell; ``NSGA2Learner`` and ``SPEA2Learner``."""

    ALGORITHM = ""
    CHECKPOINT_FORMAT = 1
    SURVIVAL_VALUES: tuple[str, ...] = ()
    """What the algorithm's survival leaves on each team and its selection reads: kept in checkpoints."""

    def __init__(self, config: EvolutionConfig):
        self.config = config
        env = config.env_config()
        self.layout = layout_for_seed(env)
        self.evaluator = TeamEvaluator(env, self.layout, torch.device(config.device))
        self.team_size = self.layout.n_agents
        if config.mu is None:
            self.classes = np.asarray(self.layout.agent_classes, dtype=np.int64)
        else:
            self.classes = draw_composition(config.mu, self.team_size, np.random.default_rng((config.seed, 1)))
        composition = np.bincount(self.classes, minlength=N_CLASSES)
        if composition.min() < env.coupling:
            _log.warning("%s: the team composition %s drawn from mu=%s has a class short of coupling=%d; no team "
                         "of this run can refine an ore", self.ALGORITHM, tuple(composition.tolist()), config.mu,
                         env.coupling)
        self.n_var = self.team_size * n_parameters()
        self.problem = Problem(n_var=self.n_var, n_obj=2, xl=-config.variable_bound, xu=config.variable_bound)
        self.algorithm = None
        self.generation = 0
        self.frames = 0

    # -- pymoo --------------------------------------------------------------------------------------------------
    def _algorithm(self, sampling: np.ndarray):
        raise NotImplementedError

    def _setup(self, sampling: np.ndarray) -> None:
        self.algorithm = self._algorithm(sampling)
        self.algorithm.setup(self.problem, seed=self.config.seed, termination=NoTermination())

    def _evaluate(self, pop: Population) -> None:
        """Play the asked teams, one episode each, and hand pymoo ``F = -Phi``."""
        genomes = pop.get("X")
        vectors = torch.from_numpy(genomes).reshape(len(pop) * self.team_size, -1).to(torch.float32)
        evaluation: Evaluation = self.evaluator.evaluate(np.tile(self.classes, (len(pop), 1)), vectors)
        self.frames += evaluation.frames
        for name in _INDIVIDUAL_VALUES:
            pop.set(name, getattr(evaluation, name))
        Evaluator().eval(StaticProblem(self.problem, F=-evaluation.phi), pop)

    def start(self) -> None:
        """Generation 1: the initial population, from the actor's own initialisation, evaluated and told."""
        generator = torch.Generator().manual_seed(self.config.seed)
        initial = random_vectors(self.config.population_size * self.team_size, generator,
                                 scale=self.config.init_scale)
        self._setup(initial.reshape(self.config.population_size, self.n_var).double().numpy())
        self.step()

    def step(self) -> None:
        pop = self.algorithm.ask()
        self._evaluate(pop)
        self.algorithm.tell(infills=pop)
        self.generation += 1

    # -- reporting ----------------------------------------------------------------------------------------------
    def _population(self) -> dict[str, np.ndarray]:
        pop = self.algorithm.pop
        return {name: np.asarray(pop.get(name), dtype=np.float64) for name in _INDIVIDUAL_VALUES}

    def metrics_row(self) -> dict[str, Any]:
        values = self._population()
        row = team_metrics(values["phi_normalised"], values["refined_fraction"])
        if self.config.mu is not None:
            row.update(mu_columns(self.config.mu))
        return row

    def pareto_front(self) -> tuple[pd.DataFrame, dict]:
        """The population's non-dominated teams (one per distinct point), their classes and weights; and its best
        team."""
        values = self._population()
        on_front = front_indices(values["phi_normalised"])
        genomes = torch.from_numpy(self.algorithm.pop.get("X"))
        best = int(np.argmax(values["refined_fraction"]))
        return front_outputs(values["phi"][on_front], values["phi_normalised"][on_front],
                             values["refined_fraction"][on_front], np.tile(self.classes, (len(on_front), 1)),
                             genomes[on_front].reshape(len(on_front), self.team_size, -1),
                             (self.classes, genomes[best].reshape(self.team_size, -1)), teams=on_front)

    # -- checkpoints --------------------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        pop = self.algorithm.pop
        values = {name: torch.from_numpy(np.array(pop.get(name))) for name in _INDIVIDUAL_VALUES + self.SURVIVAL_VALUES}
        return {"X": torch.from_numpy(pop.get("X").copy()), "F": torch.from_numpy(pop.get("F").copy()),
                "values": values, "random_state": self.algorithm.random_state.bit_generator.state,
                "n_iter": self.algorithm.n_iter, "survival": self._survival_state()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Rebuild pymoo's algorithm at the generation ``state`` was taken: its population with every value its
        operators read, its generator, and the survival's own state."""
        genomes = state["X"].numpy().copy()
        self._setup(genomes)
        pop = Population.new(X=genomes)
        Evaluator().eval(StaticProblem(self.problem, F=state["F"].numpy().copy()), pop)
        for name, value in state["values"].items():
            pop.set(name, value.numpy().copy())
        algorithm = self.algorithm
        algorithm.pop, algorithm.is_initialized, algorithm.n_iter = pop, True, state["n_iter"]
        algorithm.random_state.bit_generator.state = state["random_state"]
        algorithm._set_optimum()
        self._load_survival_state(state["survival"])

    def _survival_state(self) -> dict[str, Any]:
        return {}

    def _load_survival_state(self, state: dict[str, Any]) -> None:
        pass


def _fresh_operators() -> dict[str, Any]:
    """pymoo's default crossover and mutation for real variables, with the defaults of ``NSGA2`` and ``SPEA2``
    (identical in both), as new objects."""
    return {"crossover": SBX(eta=15, prob=0.9), "mutation": PM(eta=20)}


class NSGA2Learner(Evolution):
    ALGORITHM = "nsga2"
    SURVIVAL_VALUES = ("rank", "crowding")

    def _algorithm(self, sampling: np.ndarray):
        return NSGA2(pop_size=self.config.population_size, sampling=sampling,
                     selection=TournamentSelection(func_comp=binary_tournament), survival=RankAndCrowding(),
                     **_fresh_operators())


_NORM_FIELDS = ("ideal_point", "worst_point", "nadir_point", "extreme_points")


class SPEA2Learner(Evolution):
    ALGORITHM = "spea2"
    SURVIVAL_VALUES = ("SPEA_F", "SPEA_R", "SPEA_D")

    def _algorithm(self, sampling: np.ndarray):
        return SPEA2(pop_size=self.config.population_size, sampling=sampling,
                     selection=TournamentSelection(spea_binary_tournament), survival=SPEA2Survival(normalize=True),
                     **_fresh_operators())

    def step(self) -> None:
        # With every team at Phi = 0 (most of the start of a run) SPEA2's normalised distances are 0 / 0: pymoo
        # then truncates by NaN distances, deterministically; the warnings say nothing new.
        with np.errstate(invalid="ignore", divide="ignore"):
            super().step()

    def _survival_state(self) -> dict[str, Any]:
        norm = self.algorithm.survival.norm
        if norm is None:
            return {}
        return {name: torch.from_numpy(np.array(getattr(norm, name), dtype=np.float64))
                for name in _NORM_FIELDS if getattr(norm, name) is not None}

    def _load_survival_state(self, state: dict[str, Any]) -> None:
        if state:
            norm = HyperplaneNormalization(2)
            for name, value in state.items():
                setattr(norm, name, value.numpy().copy())
            self.algorithm.survival.norm = norm
