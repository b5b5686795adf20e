"""The learners of ``python -m baselines train ALGO``: each one's learner class, config class and presets.

A learner slots in with one :class:`LearnerSpec` in :data:`LEARNERS`: a class that implements
``baselines.run.Learner`` and a config that extends ``baselines.run.RunConfig``, with presets ``c3`` and ``c4``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import pandas as pd

from baselines.evolution import NSGA2_PRESETS, SPEA2_PRESETS, NSGA2Config, NSGA2Learner, SPEA2Config, SPEA2Learner
from baselines.moaim import MOAIM_PRESETS, MOAIMConfig, MOAIMLearner, write_lineage
from baselines.mrl import MRL_PRESETS, MRLConfig, MRLLearner
from baselines.run import RunConfig, train
from baselines.search import RANDOM_SEARCH_PRESETS, RandomSearchLearner, RandomSearchRunConfig


@dataclass(frozen=True)
class LearnerSpec:
    learner: type
    """Implements ``baselines.run.Learner``."""
    config: type
    """Its config, a ``baselines.run.RunConfig``."""
    presets: dict[str, RunConfig]
    """Named configs; at least ``c3`` and ``c4``."""
    summary: str
    """One line for ``--help``."""
    has_mu: bool = False
    """Whether the learner plays a composition drawn from ``mu`` (``--mu``, ``--mu-from``)."""
    whole_generations: bool = True
    """Whether a run ends at the end of the generation that reaches ``--frames`` (else exactly at it)."""
    finish: Callable[[Path], None] | None = None
    """Writes the learner's own files into the run directory once ``baselines.run.train`` has returned (from the
    final checkpoint), e.g. MO-AIM's ``lineage.csv``."""


LEARNERS: dict[str, LearnerSpec] = {
    "nsga2": LearnerSpec(NSGA2Learner, NSGA2Config, NSGA2_PRESETS,
                         "NSGA-II over whole teams, pymoo ask and tell (SPEC 4.1)", has_mu=True),
    "spea2": LearnerSpec(SPEA2Learner, SPEA2Config, SPEA2_PRESETS,
                         "SPEA2 over whole teams, pymoo ask and tell (SPEC 4.1)", has_mu=True),
    "moaim": LearnerSpec(MOAIMLearner, MOAIMConfig, MOAIM_PRESETS,
                         "MO-AIM: PPO islands on the class utility with a PCA behaviour archive, three NSGA-II "
                         "mainlands, a softmax per island over them (SPEC 4.2)", finish=write_lineage),
    "mrl": LearnerSpec(MRLLearner, MRLConfig, MRL_PRESETS,
                       "MRL: three islands, per-class softmax weights over them, PPO on fitness and utility "
                       "(SPEC 4.3)"),
    "random-search": LearnerSpec(RandomSearchLearner, RandomSearchRunConfig, RANDOM_SEARCH_PRESETS,
                                 "fresh random teams, the best so far: the floor (SPEC 4.4)",
                                 whole_generations=False),
}
ALGORITHMS = ("nsga2", "spea2", "moaim", "mrl", "random-search")
"""Every ``ALGO`` of SPEC 4.0, in its order."""


def learner_spec(algorithm: str) -> LearnerSpec:
    if algorithm not in LEARNERS:
        raise ValueError(f"algorithm={algorithm!r} is unknown; expected one of {', '.join(ALGORITHMS)}")
    return LEARNERS[algorithm]


def train_learner(algorithm: str, config: RunConfig, out: str | Path, resume: bool = False,
                  progress: bool = True) -> pd.DataFrame:
    """``baselines.run.train`` of ``algorithm``'s learner into ``out``, then the learner's own files
    (:attr:`LearnerSpec.finish`): what ``python -m baselines train`` and ``python -m leaderboard sweep`` run."""
    spec = learner_spec(algorithm)
    metrics = train(spec.learner, config, out, resume=resume, progress=progress)
    if spec.finish is not None:
        spec.finish(Path(out))
    return metrics


def make_config(algorithm: str, preset: str = "c3", **overrides: Any) -> RunConfig:
    """The config of ``algorithm``'s ``preset`` with some fields changed. A ``mining_env`` preset that the learner
    has no preset of (e.g. a ladder rung) plays with the learner's defaults on that environment."""
    from mining_env.config import PRESETS as ENV_PRESETS

    spec = learner_spec(algorithm)
    if preset in spec.presets:
        config = spec.presets[preset]
    elif preset in ENV_PRESETS:
        config = spec.config(env_preset=preset)
    else:
        raise ValueError(f"preset={preset!r} is unknown to {algorithm}; allowed: its presets "
                         f"{sorted(spec.presets)} or any mining_env preset {sorted(ENV_PRESETS)}")
    return config.replace(**overrides) if overrides else config
