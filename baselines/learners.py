"""The learner registry: every learner of the package, MOI-IM's presets included, by the name the leaderboard
shows.

A learner is one :class:`LearnerSpec` in :data:`LEARNERS`: a learner class (``moiim.run.loop.Learner``; its
``ALGORITHM`` is what ``config.json`` records), its config class (a ``moiim.run.config.RunConfig``), its config for
every environment preset, and a line for ``--help``. ``python -m baselines train``, ``python -m leaderboard
sweep``, ``score``, ``validate`` and ``submit`` read it; a new learner slots in with one entry. Several entries
may share an algorithm: MOI-IM's ``moiim`` (``paper-<preset>``), its sampling strategies and ``moiim-tuned``
(``tuned-<preset>``) are one learner class under five configs.

It lives here, above ``moiim`` and every baseline, because it names them all; the run layer they share
(``moiim.run``) lies below them and names none.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

import pandas as pd

from baselines.evolution import NSGA2Config, NSGA2Learner, SPEA2Config, SPEA2Learner
from baselines.marl import IPPOLearner, MAPPOLearner, MARLConfig
from baselines.moaim import MOAIMConfig, MOAIMLearner
from baselines.mrl import MRLConfig, MRLLearner
from baselines.search import RandomSearchLearner, RandomSearchRunConfig
from mining_env.config import PRESETS as ENV_PRESETS
from mining_env.config import RUNGS
from moiim.config import PRESETS as MOIIM_PRESETS
from moiim.config import TrainConfig
from moiim.run.config import RunConfig
from moiim.run.loop import train
from moiim.train import MOIIM


@dataclass(frozen=True)
class LearnerSpec:
    learner: type
    """Implements ``moiim.run.loop.Learner``."""
    config: type
    """Its config, a ``moiim.run.config.RunConfig``."""
    env_config: Callable[[str], RunConfig]
    """The learner's config on an environment preset (``mining_env.config.PRESETS``), before seed and budget."""
    summary: str
    """One line for ``--help``."""
    has_mu: bool = False
    """Whether the learner plays a composition drawn once per run from ``mu`` (``--mu``, ``--mu-from``)."""
    whole_generations: bool = True
    """Whether a run ends at the end of the generation that reaches ``--frames`` (else exactly at it)."""
    starts_from: Mapping[str, tuple[str, str]] | None = None
    """Rung -> ``(learner, rung)``: a run of this learner on a rung starts from that learner's run of the same seed
    on that rung of the same task family (``MARLConfig.init_from``; ``leaderboard.sweep`` finds it under its root);
    it runs on these rungs only. ``None``: from scratch, on every rung."""

    @property
    def algorithm(self) -> str:
        return self.learner.ALGORITHM

    def preset(self, env_preset: str, **changes: Any) -> RunConfig:
        """The learner's config on ``env_preset``, with some fields changed (``seed``, ``total_frames``, ...)."""
        if env_preset not in ENV_PRESETS:
            raise ValueError(f"preset={env_preset!r} is unknown; allowed: {sorted(ENV_PRESETS)}")
        config = self.env_config(env_preset)
        return config.replace(**changes) if changes else config

    def train(self, config: RunConfig, out: str | Path, resume: bool = False, progress: bool = True
              ) -> pd.DataFrame:
        """``moiim.run.loop.train`` of this learner into ``out``."""
        return train(self.learner, config, out, resume=resume, progress=progress)


def _moiim(family: str, sampling: str) -> Callable[[str], TrainConfig]:
    return lambda env_preset: MOIIM_PRESETS[f"{family}-{env_preset}"].replace(sampling=sampling)


def _defaults(config: type, **changes: Any) -> Callable[[str], RunConfig]:
    return lambda env_preset: config(env_preset=env_preset, **changes)


FROM_IPPO_ON_C1 = {rung: ("ippo", "c1") for rung in RUNGS[1:]}
"""The curricula's start: every rung above ``c1`` from ``ippo``'s run on ``c1``."""


def _climbing(learner: str) -> dict[str, tuple[str, str]]:
    """The ladder climbed a rung at a time: ``c2`` from ``ippo``'s ``c1`` run, each rung above from ``learner``'s
    run on the rung below."""
    return {rung: ("ippo" if below == "c1" else learner, below) for below, rung in zip(RUNGS, RUNGS[1:])}


_MOIIM_SAMPLING = "sampling its NS-ES parents {} (paper 3.2.2)"
LEARNERS: dict[str, LearnerSpec] = {
    "moiim": LearnerSpec(MOIIM, TrainConfig, _moiim("paper", "biased"),
                         "MOI-IM (moiim.config's paper-<preset>), " + _MOIIM_SAMPLING.format("biased by utility")),
    "moiim-uniform": LearnerSpec(MOIIM, TrainConfig, _moiim("paper", "uniform"),
                                 "MOI-IM, " + _MOIIM_SAMPLING.format("uniformly from the elite archive")),
    "moiim-uniform-pf": LearnerSpec(MOIIM, TrainConfig, _moiim("paper", "uniform_pf"),
                                    "MOI-IM, " + _MOIIM_SAMPLING.format("uniformly from Pareto-front teams")),
    "moiim-chebyshev": LearnerSpec(MOIIM, TrainConfig, _moiim("paper", "chebyshev"),
                                   "MOI-IM, " + _MOIIM_SAMPLING.format("toward a Chebyshev trade-off")),
    "moiim-tuned": LearnerSpec(MOIIM, TrainConfig, _moiim("tuned", "biased"),
                               "MOI-IM with this package's options (moiim.config's tuned-<preset>)"),
    "nsga2": LearnerSpec(NSGA2Learner, NSGA2Config, _defaults(NSGA2Config),
                         "NSGA-II over whole teams, pymoo ask and tell (spec 4.1)", has_mu=True),
    "spea2": LearnerSpec(SPEA2Learner, SPEA2Config, _defaults(SPEA2Config),
                         "SPEA2 over whole teams, pymoo ask and tell (spec 4.1)", has_mu=True),
    "moaim": LearnerSpec(MOAIMLearner, MOAIMConfig, _defaults(MOAIMConfig),
                         "MO-AIM: PPO islands on the class utility with a PCA behaviour archive, three NSGA-II "
                         "mainlands, a softmax per island over them (spec 4.2)"),
    "mrl": LearnerSpec(MRLLearner, MRLConfig, _defaults(MRLConfig),
                       "MRL: three islands, per-class softmax weights over them, PPO on fitness and utility "
                       "(spec 4.3)"),
    "ippo": LearnerSpec(IPPOLearner, MARLConfig, _defaults(MARLConfig),
                        "IPPO from BenchMARL (the marl extra): one policy and one critic per class, an experiment per "
                        "weight over the objectives (spec 4.5)"),
    "ippo-curriculum": LearnerSpec(IPPOLearner, MARLConfig, _defaults(MARLConfig),
                                   "IPPO, the ladder as a curriculum: started from ippo's networks of the same seed on "
                                   "c1 of the same family, its frames counted (spec 4.5)", starts_from=FROM_IPPO_ON_C1),
    "ippo-curriculum-entropy0": LearnerSpec(
        IPPOLearner, MARLConfig, _defaults(MARLConfig, entropy_coef=0.0),
        "ippo-curriculum without the entropy bonus on the upper rung: the networks it starts from already explore, "
        "and the bonus flattens a weight's policies once its episodes stop refining; without it nothing bounds a "
        "policy's mean before tanh, whose updates can then overflow (they are redone with PPO's ratio capped; "
        "docs/findings.md) (spec 4.5)",
        starts_from=FROM_IPPO_ON_C1),
    "ippo-curriculum-entropy1e-4": LearnerSpec(
        IPPOLearner, MARLConfig, _defaults(MARLConfig, entropy_coef=1e-4),
        "ippo-curriculum with a tenth of the entropy bonus on the upper rung: between the curriculum, whose bonus "
        "flattens weights once they stop refining, and the no-bonus row (spec 4.5)",
        starts_from=FROM_IPPO_ON_C1),
    "ippo-ladder-entropy1e-4": LearnerSpec(
        IPPOLearner, MARLConfig, _defaults(MARLConfig, entropy_coef=1e-4),
        "IPPO climbing the ladder a rung at a time, c1 -> c2 -> c3 -> c4: on each rung started from the rung "
        "below (ippo's run on c1, this row's above it), frames counted with every earlier rung's; the entropy "
        "bonus of ippo-curriculum-entropy1e-4 (spec 4.5)",
        starts_from=_climbing("ippo-ladder-entropy1e-4")),
    "mappo": LearnerSpec(MAPPOLearner, MARLConfig, _defaults(MARLConfig),
                         "MAPPO from BenchMARL (the marl extra): as ippo, each class's critic on the global state "
                         "(spec 4.5)"),
    "random-search": LearnerSpec(RandomSearchLearner, RandomSearchRunConfig, _defaults(RandomSearchRunConfig),
                                 "fresh random teams, the best so far: the floor (spec 4.4)",
                                 whole_generations=False),
}
ALGORITHMS: tuple[str, ...] = tuple(dict.fromkeys(spec.algorithm for spec in LEARNERS.values()))
"""The algorithms ``config.json`` may name, each one learner class and config class."""


def learner_spec(name: str) -> LearnerSpec:
    if name not in LEARNERS:
        raise ValueError(f"learner={name!r} is unknown; expected one of {', '.join(LEARNERS)}")
    return LEARNERS[name]


def config_class(algorithm: str) -> type:
    """The config class of the runs whose ``config.json`` names ``algorithm``."""
    for spec in LEARNERS.values():
        if spec.algorithm == algorithm:
            return spec.config
    raise ValueError(f"algorithm={algorithm!r} is unknown; expected one of {', '.join(ALGORITHMS)}")
