"""The one configuration of a MOI-IM run, and its presets.

Every field has a docstring; values the paper gives (section 4.2) are marked with their source, the others are
this package's choices [A]. ``TrainConfig`` is validated at construction and round-trips through a dict (the
run directory's ``config.json``).

How the paper's ``N = 1000`` is read. The paper runs the mainland and the islands "in parallel" for ``N``
generations and ``N`` gradient steps (alg. 2, lines 9 to 11) between two migrations. Read literally, one such
iteration of ``N = 1000`` mainland generations alone costs ``1000 * M * T`` frames, which is already more than the
1.5 M frames in which the paper's figure 3 passes 70 % refined: no island policy would reach the mainland in
time. This package runs the two in lock step, the sequential form of "in parallel": every mainland generation
is followed by ``es_steps_per_generation`` ES steps and ``ddpg_steps_per_generation`` DDPG updates on each
island, and every ``migration_period`` generations the islands hand their policies to the archives, ``mu`` is
updated and the population migrates. ``N`` then counts the generations of a run (``paper-c3``: 1.5 M frames).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from moiim.autoencoder import AutoencoderConfig
from moiim.ddpg import DDPGConfig
from moiim.mainland import MainlandSettings
from moiim.novelty_es import ESConfig
from moiim.run.config import RunConfig, check_number, is_number
from moiim.sampling import STRATEGIES as SAMPLING_STRATEGIES
from moiim.validation import check, is_int

NESTED_CONFIGS = {"autoencoder": AutoencoderConfig, "es": ESConfig, "ddpg": DDPGConfig}
"""The fields of ``TrainConfig`` that are configs of their own."""
COMPOSITIONS = ("sampled", "preset")
"""``TrainConfig.composition``: slots' classes drawn from ``mu`` (the paper), or the env preset's."""


@dataclass(frozen=True)
class TrainConfig(MainlandSettings, RunConfig):
    """Everything a MOI-IM run depends on: the run's fields (``moiim.run.config.RunConfig``), the mainland's
    (``moiim.mainland.MainlandSettings``: alg. 3) and the islands', composition's and migration's below. Two runs
    with equal configs produce equal files.

    A generation is about 2,200 frames on ``paper-c3``. A checkpoint holds the buffers and every behaviour summary
    of the novelty archive: about 240 MB at 1.5 M frames on ``paper-c3``."""

    NESTED_CONFIGS = NESTED_CONFIGS

    shared_class_policy: bool = False
    """How a team is drawn from the pools (alg. 2, lines 6 and 13): ``False`` draws a policy for every slot (spec
    3.2); ``True`` draws one policy per class per team, played by every agent of that class in the team. The
    mainland's operators act on policies, so a shared team's children stay shared. [A]"""
    progress_bonus: float = 0.0
    """The mainland selects on ``Phi`` plus this times each team's stage progress: the ore value its classes
    advanced (``class_credits``: discovered, excavated, refined) over three times the layout's ore value, in
    ``[0, 1]``. Below the smallest step of ``Phi`` (``phi_1``'s last ore, about 0.025 on ``c3``), each objective
    still orders teams by ``Phi`` first, and among equal ``Phi`` puts first the team that brought more ores
    further; the refined fraction, the fronts and the archives read ``Phi`` alone. ``0``: the paper's selection on
    ``Phi``. [A]"""
    immigrants: int = 0
    """Teams of fresh random policies (drawn as the initial ones: ``init_scale``, classes from ``mu``) that take
    the place of the last of each generation's new teams, as random immigrants (Grefenstette 1992) keep a
    genetic algorithm sampling where its population has not been. ``0``: the paper's mainland. [A]"""

    # -- initial populations (alg. 2, line 2) ----------------------------------------------------------------
    initial_pool_size: int = 0
    """Random policies per class in the initial populations ``pop_i``; ``0``: enough to fill every slot of every
    team, ``ceil(M * S / 3)``. A small pool puts copies of one policy in several slots of a team, which is how a
    random team can meet the coupling ``c``. [A] (the paper gives no size)"""
    init_scale: float = 1.0
    """Factor on the initial policies' weights and biases (``moiim.policy.random_vectors``; ``1.0``: PyTorch's
    default ``nn.Linear`` init, whose random actors barely move). [A]"""

    # -- islands (alg. 4) ------------------------------------------------------------------------------------
    migration_period: int = 10
    """Mainland generations between two migrations (alg. 2's outer iteration). [A] (see the module docstring)"""
    sampling: str = "biased"
    """``chi``, how an island draws the policy its ES starts from (section 3.2.2): ``"uniform"`` (eq. 1),
    ``"uniform_pf"`` (eq. 2), ``"biased"`` (eqs. 3, 4), ``"chebyshev"`` (eq. 5)."""
    target_tradeoff: tuple[float, float] = (0.5, 0.5)
    """``Z`` for Chebyshev sampling, in normalised objectives. [A]"""
    buffer_capacity: int = 2000
    """Trajectories per class kept in the cyclic replay buffer ``R_i``. [A]"""
    autoencoder: AutoencoderConfig = AutoencoderConfig()
    """The behaviour-space autoencoder (``moiim.autoencoder``; latent dimension 2 [A])."""
    ae_train_steps: int = 200
    """Autoencoder gradient steps at each retrain (once per migration period). [A]"""
    es: ESConfig = ESConfig(population=8)
    """NS-ES (``moiim.novelty_es``): ``Z`` perturbations (each costs one team episode), ``sigma``, step size,
    ``k = 10`` nearest neighbours (paper section 2), ``raw`` (the paper's alg. 1) or ``ranked`` update."""
    es_steps_per_generation: int = 1
    """NS-ES steps each island takes per mainland generation (``N`` over a run). [A]"""
    ddpg: DDPGConfig = DDPGConfig()
    """The islands' DDPG (``moiim.ddpg``)."""
    ddpg_steps_per_generation: int = 10
    """DDPG gradient steps each island takes per mainland generation. [A]"""

    # -- team composition (alg. 2, line 12) ------------------------------------------------------------------
    mu_learning_rate: float = 1e-5
    """``alpha`` (paper 4.2.2)."""
    mu_entropy: float = 0.01
    """``nu``, entropy regularisation of ``mu`` (paper 4.2.2)."""
    composition: str = "sampled"
    """How a new team's slots get their classes: ``"sampled"``, each slot from ``Categorical(mu)`` (alg. 2, lines
    6 and 13); ``"preset"``, the env preset's classes in every team (c1: two of each), as the baselines play it,
    so that every team has the agents to split into ``n / c`` convoys; ``mu`` still learns and is reported, and
    nothing draws from it. [A]"""

    def __post_init__(self) -> None:
        super().__post_init__()
        owner = type(self).__name__
        for name, low in (("migration_period", 1), ("buffer_capacity", 1), ("initial_pool_size", 0),
                          ("ae_train_steps", 0), ("es_steps_per_generation", 0), ("ddpg_steps_per_generation", 0),
                          ("immigrants", 0)):
            value = getattr(self, name)
            check(owner, name, value, is_int(value) and value >= low, f"expected an integer >= {low}")
        check(owner, "immigrants", self.immigrants, self.immigrants <= self.population_size - self.n_elites,
              "expected at most population_size - n_elites = "
              f"{self.population_size - self.n_elites}, the new teams of a generation")
        check(owner, "init_scale", self.init_scale, is_number(self.init_scale) and 0 < self.init_scale < math.inf,
              "expected a finite number > 0")
        for name in ("mu_learning_rate", "mu_entropy", "progress_bonus"):
            check_number(owner, name, getattr(self, name), 0.0, strict=False)
        check(owner, "composition", self.composition, self.composition in COMPOSITIONS,
              f"expected one of {COMPOSITIONS}")
        check(owner, "shared_class_policy", self.shared_class_policy, isinstance(self.shared_class_policy, bool),
              "expected True or False")
        check(owner, "sampling", self.sampling, self.sampling in SAMPLING_STRATEGIES,
              f"expected one of {SAMPLING_STRATEGIES}")
        try:
            target = tuple(float(z) for z in self.target_tradeoff)
        except (TypeError, ValueError):
            target = ()
        check(owner, "target_tradeoff", self.target_tradeoff, len(target) == 2 and all(0 <= z <= 1 for z in target),
              "expected two normalised objectives in [0, 1]")
        object.__setattr__(self, "target_tradeoff", target)


_SHARED = dict(shared_class_policy=True, crossover="team", init_scale=10.0)
_LEARNING = dict(immigrants=5, progress_bonus=0.01, ddpg=DDPGConfig(action_l2=1.0))
"""What ``tuned-*`` adds to its base, three options each of which lifted the best team of a 5-seed ablation on
``c1``: random immigrants and the progress bonus give the mainland something to select on before any team refines
an ore (without them 2 of the 5 layouts refine nothing in 0.5 M frames; with them the best team's refined fraction
at 0.5 M goes from 25.0 to 37.5 %), and DDPG's action penalty keeps its actor off the corners of its ``tanh``,
where the critic's gradient vanishes (47.5 against 40.0 % at 1.5 M frames)."""
_TUNED_BASE = {"c1": "paper"}
"""``tuned-*``'s base where it is not ``shared-*``: on ``c1`` two convoys of a class need two headings, which
one policy per class cannot play, and ``paper-c1`` with the options beats ``shared-c1``."""
_TUNED_SHARED = dict(init_scale=3.0)
"""What ``tuned-*`` changes of a ``shared-*`` base: initial actors scaled by 3, not 10, so that they move at about
half speed instead of saturating, and an NS-ES step's absolute ``sigma`` changes their actions at least as much
as one mainland mutation does in most periods, on every class and seed of ``c2`` to ``c4``
(``moiim.diagnostics.operator_checks``; at 10, in 14 of the 45 class-seed pairs)."""


def _presets() -> dict[str, TrainConfig]:
    from mining_env.config import PRESETS as ENV_PRESETS
    from mining_env.config import rung_of

    presets = {}
    for env in ENV_PRESETS:  # every rung of the ladder, c1 to c4, in both sensing families
        presets[f"paper-{env}"] = TrainConfig(env_preset=env, total_frames=1_500_000)
        presets[f"shared-{env}"] = TrainConfig(env_preset=env, total_frames=1_500_000, **_SHARED)
    for env in ENV_PRESETS:
        base = _TUNED_BASE.get(rung_of(env), "shared")
        presets[f"tuned-{env}"] = presets[f"{base}-{env}"].replace(**_LEARNING,
                                                                 **(_TUNED_SHARED if base == "shared" else {}))
    presets["demo"] = TrainConfig(env_preset="c3", total_frames=250_000, checkpoint_every=10)
    return presets


PRESETS: dict[str, TrainConfig] = _presets()
"""Three presets per environment preset (``c1`` to ``c4``, the ladder of ``mining_env.config``, and ``c1-wholemap``
to ``c4-wholemap``, the same rungs with whole-map sensing: ``tuned-c3-wholemap``):

``paper-*``: the paper's section 4.2 values where it gives them, and this package's choices [A] elsewhere.
``shared-*``: the same, with three [A] choices that let a team meet the coupling: one policy per class per team
(``shared_class_policy``), a crossover that hands the elite's policies on whole (``crossover="team"``), and initial
actors that move (``init_scale=10``).
``tuned-*``: the best learner measured here, our choices on top of the paper's method: ``shared-*`` with its
initial actors at ``init_scale=3`` (``paper-c1`` on ``c1``), with random immigrants (``immigrants=5``), a selection
bonus for the ore value brought through the stages (``progress_bonus=0.01``) and DDPG's actor kept off saturation
(``ddpg.action_l2=1``). Every field stays the paper's otherwise.
``demo``: ``paper-c3`` for 250 k frames, about a minute on one core (``make demo``), checkpointed every 10
generations so that a killed demo resumes."""


def preset_config(preset: str, **overrides: Any) -> TrainConfig:
    """The ``TrainConfig`` of a preset of :data:`PRESETS`, with some fields changed."""
    if preset not in PRESETS:
        raise ValueError(f"preset={preset!r} is unknown; allowed: {sorted(PRESETS)}")
    return PRESETS[preset].replace(**overrides)
