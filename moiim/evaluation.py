"""Team evaluation: every team plays one episode on the batched engine, all teams in one batch (alg. 3, line 3).

Batches of teams that are ready at the same time can share one engine call
(:meth:`TeamEvaluator.evaluate_together`): a rollout's cost is mostly per step, whatever the batch, and episodes
never interact, so each batch's outcome is the one it would have alone (bit for bit on the CPU).

A team's agents play the run's fixed layout: the ores, the start positions and the observation radii of its
slots come from the layout, the classes from the team (compositions differ between teams, spec 3). Every agent
has its own weights: the ``B * S`` flat vectors of a batch of teams become one ``GroupedPolicyStack``, which runs
an actor that plays several slots once per step for all of them.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from mining_env.config import Layout, MiningConfig, fitness_bounds, normalise_fitness
from mining_env.engine import BatchedMiningEngine, Rollout, rollout
from moiim.policy import GroupedPolicyStack


@dataclasses.dataclass(frozen=True)
class Evaluation:
    """The outcome of one episode per team, in numpy (trajectories stay tensors, for the buffers)."""

    phi: np.ndarray
    """``(B, 2)`` team fitness ``Phi``."""
    phi_normalised: np.ndarray
    """``(B, 2)`` ``Phi`` over the layout's bounds (spec 1.6), in ``[0, 1]``."""
    refined_fraction: np.ndarray
    """``(B,)`` fraction of the ores the team refined."""
    class_credits: np.ndarray
    """``(B, 3)`` ore value credited to each class (the ``f_i`` of the ``mu`` update)."""
    frames: int
    """Environment steps taken (``B * T``)."""
    rollout: Rollout | None
    """The engine's rollout, with the per-agent trajectories when recorded (``None`` once restored from a
    checkpoint, which keeps only the numbers above)."""

    def teams(self, part: slice) -> "Evaluation":
        """The outcome of the teams ``part`` alone (views, not copies)."""
        n = len(range(*part.indices(len(self.phi))))
        frames = self.frames // len(self.phi) * n
        episodes = {field.name: getattr(self.rollout, field.name)[part] for field in dataclasses.fields(Rollout)
                    if isinstance(getattr(self.rollout, field.name), torch.Tensor)}
        return Evaluation(phi=self.phi[part], phi_normalised=self.phi_normalised[part],
                          refined_fraction=self.refined_fraction[part], class_credits=self.class_credits[part],
                          frames=frames, rollout=dataclasses.replace(self.rollout, frames=frames, **episodes))


class TeamEvaluator:
    """Plays batches of teams on one fixed layout; engines are kept per batch size and re-laid per call."""

    def __init__(self, config: MiningConfig, layout: Layout, device: str | torch.device = "cpu",
                 dtype: torch.dtype = torch.float32):
        # Teams are drawn slot by slot from mu (spec 3), so a team may have a class short of the coupling: it
        # plays and scores 0, which the composition update learns from.
        config = config.replace(allow_unreachable=True)
        self.config, self.layout, self.device, self.dtype = config, layout, torch.device(device), dtype
        self.bounds = fitness_bounds(layout, config)
        self._engines: dict[int, BatchedMiningEngine] = {}

    def _layouts(self, classes: np.ndarray) -> list[Layout]:
        if classes.ndim != 2 or classes.shape[1] != self.layout.n_agents:
            raise ValueError(f"classes has shape {classes.shape}; expected (B, {self.layout.n_agents}), one class "
                             "per slot of the layout")
        return [dataclasses.replace(self.layout, agent_classes=row) for row in classes]

    def evaluate(self, classes: np.ndarray, vectors: torch.Tensor, record: bool = False,
                 segments: np.ndarray | None = None) -> Evaluation:
        """Play ``B`` teams: ``classes (B, S)`` the class of each slot, ``vectors (B * S, D)`` the flat weights of
        each slot's policy, team-major (team 0's slots first). ``segments (B,)``: teams of different segments do
        not share the products of a repeated actor (``moiim.policy.GroupedPolicyStack``), so that each segment
        plays as it would alone."""
        classes = np.asarray(classes, dtype=np.int64)
        layouts = self._layouts(classes)
        batch = len(layouts)
        if vectors.shape[0] != batch * self.layout.n_agents:
            raise ValueError(f"vectors has {vectors.shape[0]} rows; expected B * S = {batch * self.layout.n_agents}")
        engine = self._engines.get(batch)
        if engine is None:
            engine = self._engines[batch] = BatchedMiningEngine(self.config, layouts, device=self.device,
                                                                dtype=self.dtype)
        else:
            engine.set_layouts(layouts)
        rows_segment = None if segments is None else np.repeat(segments, self.layout.n_agents)
        stack = GroupedPolicyStack(vectors.to(self.device, self.dtype), segments=rows_segment)
        result = rollout(engine, stack.act_teams, record=record)
        phi = result.team_fitness.double().cpu().numpy()
        return Evaluation(phi=phi, phi_normalised=normalise_fitness(phi, self.bounds),
                          refined_fraction=result.refined_fraction.double().cpu().numpy(),
                          class_credits=result.class_credits.double().cpu().numpy(),
                          frames=result.frames, rollout=result)

    def evaluate_together(self, batches: list[tuple[np.ndarray, torch.Tensor]],
                          record: bool = False) -> list[Evaluation]:
        """:meth:`evaluate` each ``(classes, vectors)`` of ``batches`` in one engine call: one :class:`Evaluation`
        per batch, the one it would have alone."""
        segments = np.concatenate([np.full(len(classes), i) for i, (classes, _) in enumerate(batches)])
        together = self.evaluate(np.concatenate([np.asarray(classes) for classes, _ in batches]),
                                 torch.cat([vectors for _, vectors in batches]), record=record, segments=segments)
        ends = np.cumsum([len(classes) for classes, _ in batches]).tolist()
        return [together.teams(slice(start, end)) for start, end in zip([0] + ends[:-1], ends)]
