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

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Mapping

from moiim.autoencoder import AutoencoderConfig
from moiim.ddpg import DDPGConfig
from moiim.mainland import CROSSOVERS
from moiim.novelty_es import ESConfig
from moiim.sampling import STRATEGIES as SAMPLING_STRATEGIES

NESTED_CONFIGS = {"autoencoder": AutoencoderConfig, "es": ESConfig, "ddpg": DDPGConfig}
"""The fields of ``TrainConfig`` that are configs of their own."""
COMPOSITIONS = ("sampled", "preset")
"""``TrainConfig.composition``: slots' classes drawn from ``mu`` (the paper), or the env preset's."""


def _fail(name: str, value: Any, allowed: str) -> None:
    raise ValueError(f"TrainConfig.{name}={value!r} is invalid: {allowed}")


@dataclass(frozen=True)
class TrainConfig:
    """Everything a MOI-IM run depends on. Two runs with equal configs produce equal files."""

    # -- run -----------------------------------------------------------------------------------------------
    env_preset: str = "c3"
    """Cooperative-mining preset (``mining_env.config.PRESETS``): ``"c3"`` or ``"c4"``."""
    env_overrides: tuple[tuple[str, Any], ...] = ()
    """``MiningConfig`` fields to override, as ``(name, value)`` pairs, e.g. ``(("presence_only", True),)``."""
    seed: int = 0
    """Seeds the layout draw (``layout_seed``), every policy initialisation and every random choice of the run."""
    total_frames: int = 1_500_000
    """Stop after this many environment steps (frames), counted everywhere: mainland and ES rollouts."""
    device: str = "cpu"
    """Torch device of the engine and the learners."""
    checkpoint_every: int = 50
    """Write a checkpoint every this many generations (and at the end). A generation is about 2,200 frames on
    ``paper-c3``. A checkpoint holds the buffers and every behaviour summary of the novelty archive: about 240 MB
    at 1.5 M frames on ``paper-c3``."""
    checkpoint_minutes: float = 5.0
    """Also write a checkpoint at the end of the first generation that ends this many minutes of wall time after
    the last checkpoint, so that a killed run loses at most that much work whatever its speed (``0``: off)."""

    # -- mainland (alg. 3) -----------------------------------------------------------------------------------
    population_size: int = 20
    """``M``, teams on the mainland. [A] (not given in the paper)"""
    n_elites: int = 5
    """``e``, elite teams kept each generation and at migration. [A]"""
    mutation_prob: float = 0.3
    """``m_p``: probability that a policy of a new team is mutated (paper 4.2.2)."""
    mutation_fraction: float = 0.15
    """``m_f``: fraction of a mutated policy's weights perturbed (paper 4.2.2)."""
    mutation_std_scale: float = 0.1
    """Std of the Gaussian noise on a perturbed weight, relative to ``|w|`` (as MERL). [A]"""
    crossover: str = "policy"
    """The mainland's single-point crossover (``moiim.mainland``): ``"policy"``, one-point on the flat vectors of
    two same-class policies (SPEC 3); ``"team"``, one-point over the team's list of policies, which hands the
    elite's policies to the child whole. [A]"""
    shared_class_policy: bool = False
    """How a team is drawn from the pools (alg. 2, lines 6 and 13): ``False`` draws a policy for every slot (SPEC
    3); ``True`` draws one policy per class per team, played by every agent of that class in the team. The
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
        from mining_env.config import PRESETS, MiningConfig

        if self.env_preset not in PRESETS:
            _fail("env_preset", self.env_preset, f"expected one of {sorted(PRESETS)}")
        overrides = tuple((str(k), v) for k, v in dict(self.env_overrides).items())
        object.__setattr__(self, "env_overrides", overrides)
        fields = {f.name for f in dataclasses.fields(MiningConfig)}
        for name, _ in overrides:
            if name not in fields:
                _fail("env_overrides", name, f"expected MiningConfig fields: {sorted(fields)}")
            if name in ("layout_seed", "randomize_layout"):
                _fail("env_overrides", name, "MOI-IM plays one fixed layout, drawn from TrainConfig.seed")
        env = self.env_config()  # validates the overridden values, naming the field
        # Keep them as MiningConfig normalised them (tuples), so that a config read back from JSON is equal.
        object.__setattr__(self, "env_overrides", tuple((k, getattr(env, k)) for k, _ in overrides))

        positive_ints = ("total_frames", "checkpoint_every", "population_size", "n_elites", "migration_period",
                         "buffer_capacity")
        non_negative_ints = ("seed", "initial_pool_size", "ae_train_steps", "es_steps_per_generation",
                             "ddpg_steps_per_generation", "immigrants")
        for name in positive_ints + non_negative_ints:
            value = getattr(self, name)
            low = 1 if name in positive_ints else 0
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                _fail(name, value, f"expected an integer >= {low}")
        if self.n_elites >= self.population_size:
            _fail("n_elites", self.n_elites, f"expected fewer than population_size={self.population_size}")
        if self.immigrants > self.population_size - self.n_elites:
            _fail("immigrants", self.immigrants, "expected at most population_size - n_elites = "
                  f"{self.population_size - self.n_elites}, the new teams of a generation")
        for name in ("mutation_prob", "mutation_fraction"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                _fail(name, getattr(self, name), "expected a probability in [0, 1]")
        if isinstance(self.checkpoint_minutes, bool) or not isinstance(self.checkpoint_minutes, (int, float)) \
                or not 0 <= self.checkpoint_minutes < math.inf:
            _fail("checkpoint_minutes", self.checkpoint_minutes, "expected a finite number >= 0 (0: off)")
        if isinstance(self.init_scale, bool) or not isinstance(self.init_scale, (int, float)) \
                or not 0 < self.init_scale < math.inf:
            _fail("init_scale", self.init_scale, "expected a finite number > 0")
        for name in ("mutation_std_scale", "mu_learning_rate", "mu_entropy", "progress_bonus"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                    or value < 0:
                _fail(name, value, "expected a finite number >= 0")
        if self.crossover not in CROSSOVERS:
            _fail("crossover", self.crossover, f"expected one of {CROSSOVERS}")
        if self.composition not in COMPOSITIONS:
            _fail("composition", self.composition, f"expected one of {COMPOSITIONS}")
        if not isinstance(self.shared_class_policy, bool):
            _fail("shared_class_policy", self.shared_class_policy, "expected True or False")
        if self.sampling not in SAMPLING_STRATEGIES:
            _fail("sampling", self.sampling, f"expected one of {SAMPLING_STRATEGIES}")
        for name, kind in NESTED_CONFIGS.items():
            if not isinstance(getattr(self, name), kind):
                _fail(name, getattr(self, name), f"expected a {kind.__name__}")
        try:
            target = tuple(float(z) for z in self.target_tradeoff)
        except (TypeError, ValueError):
            target = ()
        if len(target) != 2 or not all(0.0 <= z <= 1.0 for z in target):
            _fail("target_tradeoff", self.target_tradeoff, "expected two normalised objectives in [0, 1]")
        object.__setattr__(self, "target_tradeoff", target)
        if not str(self.device):
            _fail("device", self.device, "expected a torch device string such as 'cpu' or 'cuda'")

    def env_config(self):
        """The ``MiningConfig`` of the run: the preset, the overrides, and ``layout_seed = seed``."""
        from mining_env.config import make_config

        return make_config(self.env_preset, layout_seed=self.seed, **dict(self.env_overrides))

    def replace(self, **changes: Any) -> "TrainConfig":
        return dataclasses.replace(self, **changes)

    def resumable_as(self, other: "TrainConfig") -> bool:
        """Whether a run of this config may be continued under ``other``: equal but for the fields that steer
        the run without changing what it computes (:data:`RUN_CONTROL_FIELDS`)."""
        return self.replace(**{name: getattr(other, name) for name in RUN_CONTROL_FIELDS}) == other

    def to_dict(self) -> dict[str, Any]:
        values = dataclasses.asdict(self)
        values["env_overrides"] = dict(self.env_overrides)
        return values

    def learner_fields(self) -> dict[str, Any]:
        """:meth:`to_dict` without the seed, the device and :data:`RUN_CONTROL_FIELDS`: what makes two runs
        runs of one learner (a preset's, or an ablation's variant), whatever layout and budget they played."""
        values = self.to_dict()
        for name in ("seed", "device", *RUN_CONTROL_FIELDS):
            del values[name]
        return values

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> "TrainConfig":
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(values) - names
        if unknown:
            raise ValueError(f"TrainConfig has no field(s) {sorted(unknown)}; allowed: {sorted(names)}")
        values = dict(values)
        if "env_overrides" in values:
            values["env_overrides"] = tuple(dict(values["env_overrides"]).items())
        for name, kind in NESTED_CONFIGS.items():
            if isinstance(values.get(name), Mapping):
                values[name] = kind(**values[name])
        return cls(**values)


RUN_CONTROL_FIELDS = ("total_frames", "checkpoint_every", "checkpoint_minutes")
"""What ``--resume`` may change: how long the run goes on and how often it checkpoints. A resumed run computes
the same generations whatever these are."""

_SHARED = dict(shared_class_policy=True, crossover="team", init_scale=10.0)
_LEARNING = dict(immigrants=5, progress_bonus=0.01, ddpg=DDPGConfig(action_l2=1.0))
"""What ``tuned-*`` adds to its base: the three options that lifted the best team found in the 5-seed ablation
of ``docs/ablation.csv`` (README, "Where the mainland stalls" and "What DDPG learns from")."""
_TUNED_BASE = {"c1": "paper"}
"""``tuned-*``'s base where it is not ``shared-*``: on ``c1`` two convoys of a class need two headings, which
one policy per class cannot play, and ``paper-c1`` with the options beats ``shared-c1``."""
_TUNED_SHARED = dict(init_scale=3.0)
"""What ``tuned-*`` changes of a ``shared-*`` base: initial actors scaled by 3, not 10, so that they move at about
half speed instead of saturating, and an NS-ES step's absolute ``sigma`` changes their actions at least as much
as one mainland mutation does in most periods, on every class and seed of ``c2`` to ``c4``
(``moiim.diagnostics.operator_checks``; at 10, in 14 of the 45 class-seed pairs). README, "Initial actors at half
speed"."""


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

``paper-*``: the paper's section 4.2 values where it gives them, and SPEC's choices elsewhere.
``shared-*``: the same, with three [A] choices that let a team meet the coupling: one policy per class per team
(``shared_class_policy``), a crossover that hands the elite's policies on whole (``crossover="team"``), and initial
actors that move (``init_scale=10``).
``tuned-*``: the best learner measured here, our choices on top of the paper's method: ``shared-*`` with its
initial actors at ``init_scale=3`` (``paper-c1`` on ``c1``), with random immigrants (``immigrants=5``), a selection
bonus for the ore value brought through the stages (``progress_bonus=0.01``) and DDPG's actor kept off saturation
(``ddpg.action_l2=1``). Every field stays the paper's otherwise. The README's ladder table gives what each preset
measured against random search.
``demo``: ``paper-c3`` for 250 k frames, about a minute on one core (``make demo``), checkpointed every 10
generations so that a killed demo resumes."""


def make_train_config(preset: str, **overrides: Any) -> TrainConfig:
    if preset not in PRESETS:
        raise ValueError(f"preset={preset!r} is unknown; allowed: {sorted(PRESETS)}")
    return PRESETS[preset].replace(**overrides)
