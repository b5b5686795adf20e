"""``python -m baselines train random-search``: :mod:`baselines.random_search` (spec 4.4) as a resumable run.

``baselines.random_search.random_search`` plays a whole budget in one call and returns its curve. A run of the
protocol (spec 4.0) needs a metrics row per batch, checkpoints and ``--resume``, so this adapter plays the same
search one batch per generation: the same ``torch.Generator`` seeded by ``seed``, the same draws in the same
order (``random_vectors(batch * S, ...)`` per batch of ``batch_size`` teams, one actor per agent; or one per
class and team with ``shared_class_policy``), the last batch cut to the teams that fit, so that a run uses
``floor(total_frames / T) * T`` frames exactly. Its rows equal ``random_search``'s curve (a test checks it).

The search's state is the generator, the counters, the best values so far, the best team so far and the front of
every team played so far (their Phi and weights): a checkpoint holds all of it. Extending a finished run (``--resume`` with more
``--frames``) continues the generator where it stopped; its batches then split differently from a run given the
larger budget at the start, so the two are different (equally random) searches.

Metrics: ``best_refined_fraction``, ``best_phi0_normalised``, ``best_phi1_normalised`` and ``hypervolume`` are
over every team played so far (the floor is "the best so far against frames"); ``mean_refined_fraction`` is the
batch's own mean.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
import torch

from baselines.random_search import RandomSearchConfig
from mining_env.config import N_CLASSES, layout_for_seed
from moiim.evaluation import TeamEvaluator
from moiim.policy import n_parameters, random_vectors
from moiim.run.config import RunConfig, check_number
from moiim.run.fronts import RunningFront
from moiim.validation import check, is_int


@dataclass(frozen=True)
class RandomSearchRunConfig(RunConfig):
    """A random-search run (spec 4.4): fresh random teams, the best so far against frames."""

    batch_size: int = 64
    """Teams per batch: one engine call and one row of ``metrics.csv``. [A]"""
    shared_class_policy: bool = False
    """One actor per class per team, played by every agent of that class, instead of one actor per agent. [A]"""
    init_scale: float = 1.0
    """Factor on the actor init's bounds (``moiim.policy.random_vectors``; ``1.0`` is PyTorch's init exactly). [A]"""

    def __post_init__(self) -> None:
        super().__post_init__()
        owner = type(self).__name__
        check(owner, "batch_size", self.batch_size, is_int(self.batch_size) and self.batch_size >= 1,
              "expected an integer >= 1")
        check(owner, "shared_class_policy", self.shared_class_policy, isinstance(self.shared_class_policy, bool),
              "expected True or False")
        check_number(owner, "init_scale", self.init_scale, 0.0)
        steps = self.env_config().max_steps
        check(owner, "total_frames", self.total_frames, self.total_frames >= steps,
              f"expected at least one episode of max_steps={steps} frames")

    def search_config(self) -> RandomSearchConfig:
        """The same search as one ``baselines.random_search.random_search`` call."""
        return RandomSearchConfig(frames=self.total_frames, seed=self.seed, batch_size=self.batch_size,
                                  shared_class_policy=self.shared_class_policy, init_scale=self.init_scale,
                                  device=self.device)


class RandomSearchLearner:
    ALGORITHM = "random-search"
    CHECKPOINT_FORMAT = 2
    """2: the best team's weights."""

    def __init__(self, config: RandomSearchRunConfig):
        self.config = config
        env = config.env_config()
        self.layout = layout_for_seed(env)
        self.steps = env.max_steps
        self.classes = np.array(self.layout.agent_classes, dtype=np.int64)
        self.evaluator = TeamEvaluator(env, self.layout, torch.device(config.device))
        self.generator = torch.Generator().manual_seed(config.seed)
        self.generation = 0
        self.frames = 0
        self.batch_mean = 0.0
        self.front = RunningFront(self.layout.n_agents, n_parameters())

    def start(self) -> None:
        self.step()

    def finished(self) -> bool:
        """No whole episode is left in the budget."""
        return self.front.played >= self.config.total_frames // self.steps

    def step(self) -> None:
        batch = min(self.config.batch_size, self.config.total_frames // self.steps - self.front.played)
        if batch < 1:
            raise RuntimeError("random search: no whole episode fits in the budget left")  # train() never asks
        per_team = N_CLASSES if self.config.shared_class_policy else self.layout.n_agents
        vectors = random_vectors(batch * per_team, self.generator, scale=self.config.init_scale)
        if self.config.shared_class_policy:  # every slot plays its team's actor of its class
            vectors = vectors.reshape(batch, N_CLASSES, -1)[:, self.classes].reshape(batch * self.layout.n_agents, -1)
        evaluation = self.evaluator.evaluate(np.tile(self.classes, (batch, 1)), vectors)
        self.frames += evaluation.frames
        self.generation += 1
        self.batch_mean = float(evaluation.refined_fraction.mean())
        self.front.add(evaluation.phi, evaluation.phi_normalised, evaluation.refined_fraction,
                       vectors.reshape(batch, self.layout.n_agents, -1))

    def metrics_row(self) -> dict[str, Any]:
        return self.front.team_metrics(self.batch_mean)

    def pareto_front(self) -> tuple[pd.DataFrame, dict]:
        """The non-dominated teams of every team played (one per distinct point), by the first objective."""
        return self.front.outputs(self.classes)

    def state_dict(self) -> dict[str, Any]:
        return {"generator": self.generator.get_state(), "batch_mean": self.batch_mean,
                "front": self.front.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.generator.set_state(state["generator"])
        self.batch_mean = state["batch_mean"]
        self.front.load_state_dict(state["front"])
