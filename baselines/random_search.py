"""The floor any learner must beat: random search over fresh random teams (spec 4.4).

Batches of teams with the layout's composition, each agent a freshly initialised actor
(:func:`moiim.policy.random_vectors`, the actor's own init times ``init_scale``), play one episode each on the
batched engine; the best found so far is recorded against frames. Frames are counted as MOI-IM counts them: one
environment step of one team is one frame, so a batch of ``B`` teams costs ``B * T``.

``shared_class_policy=True`` draws one actor per class per team, played by every agent of that class in the team
(as ``moiim.teams.sample_teams(shared=True)``); the engine then runs three stacked actors per team instead of
``S``.

    result = random_search(config, layout, RandomSearchConfig(frames=500_000, seed=0))
    result.curve    # one row per batch: frames, teams, best refined fraction, best normalised Phi, hypervolume
    result.front    # the non-dominated teams found: normalised and raw Phi
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
import torch

from mining_env.config import ACT_DIM, N_CLASSES, Layout, MiningConfig, fitness_bounds, normalise_fitness
from mining_env.engine import BatchedMiningEngine, Policy, rollout
from moiim.policy import PolicyStack, random_vectors
from moiim.run.fronts import hypervolume, pareto_front
from moiim.validation import check, is_int


@dataclass(frozen=True)
class RandomSearchConfig:
    """One random-search run. Validated at construction: a bad value raises ``ValueError`` naming the field."""

    frames: int = 1_500_000
    """Budget in frames (team env steps). Every batch is whole episodes; the last batch is cut to the teams that
    fit, so the run uses ``floor(frames / T) * T`` frames exactly."""
    seed: int = 0
    """Seeds every actor's weights."""
    batch_size: int = 64
    """Teams per batch (one engine call of ``batch_size`` episodes)."""
    shared_class_policy: bool = False
    """One actor per class per team, played by all agents of that class, instead of one actor per agent."""
    init_scale: float = 1.0
    """Factor on the actor init's bounds (``moiim.policy.random_vectors``; 1.0 is PyTorch's init exactly)."""
    device: str = "cpu"
    """Torch device of the engine and the actors (float32)."""

    def __post_init__(self) -> None:
        owner = type(self).__name__
        for name, low in (("frames", 1), ("seed", 0), ("batch_size", 1)):
            value = getattr(self, name)
            check(owner, name, value, is_int(value) and value >= low, f"expected an integer >= {low}")
        check(owner, "shared_class_policy", self.shared_class_policy, isinstance(self.shared_class_policy, bool),
              "expected True or False")
        scale = self.init_scale
        check(owner, "init_scale", scale, isinstance(scale, (int, float)) and not isinstance(scale, bool)
              and 0 < scale < math.inf, "expected a finite number > 0")
        check(owner, "device", self.device, isinstance(self.device, str) and bool(self.device),
              "expected a torch device string such as 'cpu' or 'cuda'")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class RandomSearchResult:
    curve: pd.DataFrame
    """One row per batch: ``frames`` (cumulative), ``teams`` (cumulative), ``best_refined_fraction``,
    ``best_phi0_normalised``, ``best_phi1_normalised`` (each the best of any team so far) and ``hypervolume``
    of the normalised Phi of every team so far."""
    front: pd.DataFrame
    """The non-dominated teams found: ``phi0_normalised``, ``phi1_normalised``, ``phi0``, ``phi1``."""


def _class_shared(vectors: torch.Tensor, agent_classes: np.ndarray) -> Policy:
    """``obs (B, S, 20) -> actions (B, S, 3)``: ``vectors (B * 3, D)``, team-major and class-minor, are each
    team's actor per class, and every slot of a class plays its team's actor of that class."""
    per_class = vectors.reshape(-1, N_CLASSES, vectors.shape[1])
    plays = [(torch.as_tensor(np.flatnonzero(agent_classes == c), device=vectors.device),
              PolicyStack.from_vectors(per_class[:, c])) for c in range(N_CLASSES) if (agent_classes == c).any()]

    def act(obs: torch.Tensor) -> torch.Tensor:
        actions = torch.empty(*obs.shape[:2], ACT_DIM, device=obs.device, dtype=vectors.dtype)
        for slots, stack in plays:
            actions[:, slots] = stack(obs[:, slots].to(vectors.dtype))
        return actions

    return act


def random_search(config: MiningConfig, layout: Layout, search: RandomSearchConfig) -> RandomSearchResult:
    """Play fresh random teams on ``layout`` until ``search.frames`` are spent; return the best-so-far curve."""
    if not isinstance(search, RandomSearchConfig):
        raise ValueError(f"search={search!r} is invalid: expected a RandomSearchConfig")
    config = layout.config_for(config)
    steps, n_agents = config.max_steps, layout.n_agents
    total_teams = search.frames // steps
    if total_teams < 1:
        raise ValueError(f"RandomSearchConfig.frames={search.frames} is invalid: expected at least one episode "
                         f"of max_steps={steps} frames")
    generator = torch.Generator().manual_seed(search.seed)
    bounds = fitness_bounds(layout, config)
    engines: dict[int, BatchedMiningEngine] = {}
    rows, phi_all, phi_norm_all, best = [], np.empty((0, 2)), np.empty((0, 2)), np.zeros(3)
    teams_done = 0
    while teams_done < total_teams:
        batch = min(search.batch_size, total_teams - teams_done)
        if batch not in engines:
            engines[batch] = BatchedMiningEngine(config, layout, batch_size=batch, device=search.device)
        per_team = N_CLASSES if search.shared_class_policy else n_agents
        vectors = random_vectors(batch * per_team, generator, scale=search.init_scale).to(search.device)
        if search.shared_class_policy:
            policy = _class_shared(vectors, np.asarray(layout.agent_classes))
        else:
            policy = PolicyStack.from_vectors(vectors).act_teams
        result = rollout(engines[batch], policy)
        phi = result.team_fitness.double().cpu().numpy()
        phi_norm = normalise_fitness(phi, bounds)
        front_index = _front_rows(np.vstack([phi_norm_all, phi_norm]))
        phi_all, phi_norm_all = np.vstack([phi_all, phi])[front_index], np.vstack([phi_norm_all, phi_norm])[front_index]
        best = np.maximum(best, [float(result.refined_fraction.max()), *phi_norm.max(axis=0)])
        teams_done += batch
        rows.append(dict(frames=teams_done * steps, teams=teams_done, best_refined_fraction=best[0],
                         best_phi0_normalised=best[1], best_phi1_normalised=best[2],
                         hypervolume=hypervolume(phi_norm_all)))
    front = pd.DataFrame(np.hstack([phi_norm_all, phi_all]),
                         columns=["phi0_normalised", "phi1_normalised", "phi0", "phi1"])
    return RandomSearchResult(pd.DataFrame(rows), front.sort_values("phi0_normalised", ignore_index=True))


def _front_rows(points: np.ndarray) -> np.ndarray:
    """Indices of one row per distinct non-dominated point of ``points`` (maximisation)."""
    front = pareto_front(points)
    return np.array([int(np.flatnonzero((points == p).all(axis=1))[0]) for p in front], dtype=np.int64)
