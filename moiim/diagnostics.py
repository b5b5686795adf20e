"""Where a MOI-IM run learns, and which operator stops it: measurements taken in every run.

They go to the run directory beside ``metrics.csv``, so that a reader sees, run by run, whether the islands
contribute:

* ``islands.csv``, a row per island per period end (:meth:`moiim.island.Island.end_period`): how the period's
  NS-ES product differs from its parent -- the distance between their behaviour descriptors in the current
  latent space, the mean change of their actions on a fixed state set beside the change one mainland mutation of
  the same parent makes, their novelty against ``A^N`` -- and the class utility (eq. 9) that the ES and DDPG
  products earn per agent-step in the ES team;
* ``metrics.csv`` columns ``elite_slots_island`` and ``elite_slots_island_lineage``: the share of the elite teams'
  slots held by island products, and by island products or their descendants;
* ``best_teams.csv``, a row per new best team (a refined fraction above every earlier team's): how many of its
  slots hold policies of each origin, and how many descend from the islands.

Nothing here draws from the run's random streams or counts frames: the measurements do not change the run.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import pandas as pd
import torch

from mining_env.config import QUADRANT_HEADINGS, ore_density
from moiim.policy import PolicyStack
from moiim.registry import ISLAND_ORIGINS, ORIGINS, PolicyRegistry
from moiim.teams import Teams

ISLAND_COLUMNS = ("frames", "generation", "class", "es_parent", "es_product", "ddpg_product", "es_latent_distance",
                  "es_action_change", "mutation_action_change", "novelty_parent", "novelty_es", "utility_es",
                  "utility_ddpg", "ddpg_toward_ore", "ddpg_saturation")
"""The columns of ``islands.csv`` (so that a run with no period end yet still writes its header)."""
BEST_TEAM_COLUMNS = ("generation", "frames", "refined_fraction", "phi0_norm", "phi1_norm",
                     *(f"slots_{origin}" for origin in ORIGINS), "slots_island_lineage")
"""The columns of ``best_teams.csv``."""

PROBE_STATES = 1000
"""States of the island's newest buffer trajectories on which actions are compared."""
ORE_PROBE_STATES = 5000
"""States of the newest trajectories among which :func:`toward_ore` looks for those that sense ore."""
MIN_QUADRANT_STATES = 10
"""States that :func:`toward_ore` needs in a quadrant to score it."""
SATURATED = 0.99
"""An action component beyond this in absolute value is saturated (the actor's ``tanh`` is flat there)."""


def action_change(vectors: torch.Tensor, reference: torch.Tensor, states: torch.Tensor) -> np.ndarray:
    """``(n,)`` mean absolute difference, over ``states (N, 20)`` and the 3 action dimensions, between the
    actions of each of ``vectors (n, D)`` and those of ``reference (D,)``."""
    stack = PolicyStack.from_vectors(torch.cat([reference.unsqueeze(0), vectors]).to(states.dtype))
    actions = stack(states.unsqueeze(0).expand(len(stack), -1, -1))
    return (actions[1:] - actions[:1]).abs().mean(dim=(1, 2)).cpu().double().numpy()


def toward_ore(vector: torch.Tensor, states: torch.Tensor) -> tuple[float, float]:
    """Whether the actor ``vector (D,)`` goes to the ore it senses, and how saturated its actions are.

    Of ``states (N, 20)``, those that sense ore are grouped by the quadrant of the densest ore (iron and calcite
    summed); in each quadrant with at least :data:`MIN_QUADRANT_STATES` of them, the share where the actor's move
    heads into that quadrant (the signs of ``dx`` and ``dy`` both right). Returns the mean of those shares, NaN
    if no quadrant has enough states, and the share of all action components on ``states`` beyond
    :data:`SATURATED`. The scripted go-to-ore policy scores 1; an actor that ignores its sensors (a constant
    heading) scores 1 / q on states sensing q quadrants, or 0: 0.25 where all four are sensed."""
    actions = PolicyStack.from_vectors(vector.unsqueeze(0).to(states.dtype))(states.unsqueeze(0))[0]
    saturation = float((actions.abs() > SATURATED).double().mean())
    ore = ore_density(states)
    sensed = (ore > 0).any(dim=1)
    quadrant = ore[sensed].argmax(dim=1)
    headings = torch.tensor(QUADRANT_HEADINGS, dtype=states.dtype, device=states.device)[quadrant]
    right = (torch.sign(actions[sensed, :2]) == headings).all(dim=1).double()
    shares = [right[quadrant == q].mean() for q in range(4) if (quadrant == q).sum() >= MIN_QUADRANT_STATES]
    return (float(torch.stack(shares).mean()) if shares else math.nan), saturation


def slot_shares(registry: PolicyRegistry, teams: Teams) -> dict[str, float]:
    """The share of ``teams``' slots held by island products, and by island products or their descendants."""
    ids = teams.ids.reshape(-1)
    from_island = np.isin(registry.origins(ids), ISLAND_ORIGINS)
    return {"elite_slots_island": float(from_island.mean()),
            "elite_slots_island_lineage": float(registry.island_lineage(ids).mean())}


def team_origins(registry: PolicyRegistry, ids: np.ndarray) -> dict[str, Any]:
    """Slot counts of one team ``ids (S,)`` per origin of the policy in the slot, and from the islands' lineage."""
    origins = registry.origins(ids)
    counts: dict[str, Any] = {f"slots_{origin}": int((origins == origin).sum()) for origin in ORIGINS}
    counts["slots_island_lineage"] = int(registry.island_lineage(ids).sum())
    return counts


def operator_summary(run_dirs: Sequence[str | os.PathLike], frames: float | None = None) -> pd.DataFrame:
    """Per run and class, from ``islands.csv`` and ``metrics.csv``: whether each island operator does its job, over
    the whole run or, with ``frames``, over its generations within that many frames (to compare runs at equal
    frames).

    ``novel``: share of periods whose ES product is more novel against ``A^N`` than its parent;
    ``moves``: share of periods whose ES product changes its parent's actions at least as much as one mainland
    mutation does, and ``action_ratio`` the median of the ratio; ``utility_ddpg`` and ``utility_es``: median
    class utility per agent-step of the products in the ES team; ``toward_ore``: the median of the DDPG
    product's :func:`toward_ore` share (1 for the scripted go-to-ore policy; NaN for runs written before it was
    measured); ``elite_lineage``: the mean share of elite
    slots held by island products or their descendants over the run (the same for every class of a run)."""
    rows = []
    for run_dir in map(Path, run_dirs):
        islands, metrics = pd.read_csv(run_dir / "islands.csv"), pd.read_csv(run_dir / "metrics.csv")
        if frames is not None:
            metrics = metrics[metrics["frames"] <= frames]
            islands = islands[islands["generation"] <= metrics["generation"].max()]
        lineage = metrics["elite_slots_island_lineage"].mean()
        for name, period in islands.groupby("class", sort=False):
            ratio = period["es_action_change"] / period["mutation_action_change"]
            rows.append({"run": f"{run_dir.parent.name}/{run_dir.name}", "class": name, "periods": len(period),
                         "novel": float((period["novelty_es"] > period["novelty_parent"]).mean()),
                         "moves": float((ratio >= 1).mean()), "action_ratio": float(ratio.median()),
                         "utility_es": float(period["utility_es"].median()),
                         "utility_ddpg": float(period["utility_ddpg"].median()),
                         "toward_ore": float(period.get("ddpg_toward_ore", pd.Series(math.nan)).median()),
                         "elite_lineage": float(lineage)})
    return pd.DataFrame(rows)


MOST_PERIODS_CHECKS = {
    "novel": "NS-ES product more novel than its parent",
    "moves": "NS-ES product changes actions at least as much as one mainland mutation",
}
"""The acceptance checks of the islands' NS-ES that ask for "in most periods", by column of :func:`operator_summary`."""


def operator_checks(summary: pd.DataFrame) -> pd.DataFrame:
    """How many class-run pairs of an :func:`operator_summary` pass each of :data:`MOST_PERIODS_CHECKS`: the share
    of periods above one half."""
    return pd.DataFrame([{"check": text, "pairs_passing": int((summary[column] > 0.5).sum()), "pairs": len(summary)}
                         for column, text in MOST_PERIODS_CHECKS.items()])
