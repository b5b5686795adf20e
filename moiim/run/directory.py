"""The run directory every learner writes (spec 4.0), so that one reader serves every run.

    config.json        ``{"algorithm": ALGO, "env_version": mining_env.ENV_VERSION, **config.to_dict()}``
    metrics.csv        one row per generation: :data:`METRIC_COLUMNS` first, then the learner's own columns
                       (``mu_rover, mu_excavator, mu_refiner`` where it has a team composition distribution)
    pareto_front.csv   the non-dominated teams the learner holds at the end: :data:`FRONT_COLUMNS`
    pareto_teams.pt    their weights, ``{"classes": (n, S) int64, "vectors": (n, S, D) float32}``, and the team
                       behind the last row's ``best_refined_fraction``, ``"best_classes": (S,)``,
                       ``"best_vectors": (S, D)`` (it need not be on the front), so that a reader can replay
                       both (MOI-IM's file also has the registry ``ids`` of its front's policies)
    checkpoint.pt      everything a resumed run needs, loadable with ``torch.load(weights_only=True)``
    training.png       ``moiim.run.plot.plot_run``, once the run has spent its frames

and the learner's own files (MOI-IM's and MO-AIM's ``lineage.csv``, MOI-IM's ``islands.csv`` and
``best_teams.csv``). Every file is written atomically (``moiim.run.storage``).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import torch

from mining_env import ENV_VERSION
from mining_env.config import CLASS_NAMES

CONFIG = "config.json"
METRICS = "metrics.csv"
FRONT = "pareto_front.csv"
FRONT_TEAMS = "pareto_teams.pt"
CHECKPOINT = "checkpoint.pt"
PLOT = "training.png"

METRIC_COLUMNS = ("generation", "frames", "wall_seconds", "best_refined_fraction", "mean_refined_fraction",
                  "hypervolume", "best_phi0_normalised", "best_phi1_normalised", "front_size")
"""The columns of ``metrics.csv`` that every learner writes, in this order: the loop's three, then the learner's
``moiim.run.fronts.team_metrics``."""
FRONT_COLUMNS = ("team", "phi0", "phi1", "phi0_norm", "phi1_norm", "refined_fraction",
                 *(f"n_{name}" for name in CLASS_NAMES))
"""The columns of ``pareto_front.csv``."""
MU_COLUMNS = tuple(f"mu_{name}" for name in CLASS_NAMES)
"""``metrics.csv``'s team composition ``mu``, where the learner has one."""


def mu_columns(mu) -> dict[str, float]:
    """A metrics row's :data:`MU_COLUMNS`."""
    return {column: float(p) for column, p in zip(MU_COLUMNS, mu)}


def config_json(algorithm: str, config) -> dict[str, Any]:
    """What ``config.json`` holds: the learner, the environment version it played, and the config's fields."""
    return {"algorithm": algorithm, "env_version": ENV_VERSION, **config.to_dict()}


def read_config(out: str | Path) -> tuple[str, dict[str, Any]]:
    """``(algorithm, config fields)`` of the run in ``out`` (its ``config.json``); the ``env_version`` is dropped:
    ``leaderboard.validate`` is what checks it."""
    values = json.loads((Path(out) / CONFIG).read_text())
    if not isinstance(values, dict) or "algorithm" not in values:
        raise ValueError(f"{out}/{CONFIG} has no 'algorithm': it is not a run directory of this package")
    algorithm = values.pop("algorithm")
    values.pop("env_version", None)
    return algorithm, values


def front_outputs(phi: np.ndarray, phi_normalised: np.ndarray, refined_fraction: np.ndarray, classes: np.ndarray,
                  vectors: torch.Tensor, best: tuple[np.ndarray, torch.Tensor], teams: np.ndarray | None = None,
                  extra: dict[str, torch.Tensor] | None = None) -> tuple[pd.DataFrame, dict]:
    """``pareto_front.csv`` and ``pareto_teams.pt`` of teams that are already on their front: ``phi (n, 2)``,
    ``classes (n, S)``, ``vectors (n, S, D)``; ``best`` the classes ``(S,)`` and weights ``(S, D)`` of the team
    behind the last metrics row's ``best_refined_fraction``; ``teams`` the front's indices in the learner's
    population (default ``0..n-1``); ``extra`` more tensors for ``pareto_teams.pt`` (MOI-IM's policy ids)."""
    classes = np.asarray(classes, dtype=np.int64)
    table = pd.DataFrame({
        "team": np.arange(len(phi)) if teams is None else teams,
        "phi0": phi[:, 0], "phi1": phi[:, 1], "phi0_norm": phi_normalised[:, 0], "phi1_norm": phi_normalised[:, 1],
        "refined_fraction": refined_fraction,
        **{f"n_{name}": (classes == c).sum(axis=1) for c, name in enumerate(CLASS_NAMES)},
    }, columns=list(FRONT_COLUMNS))
    best_classes, best_vectors = best
    weights = {"classes": torch.from_numpy(classes.copy()), **(extra or {}),
               "vectors": vectors.detach().to(torch.float32).clone(),
               "best_classes": torch.from_numpy(np.array(best_classes, dtype=np.int64)),
               "best_vectors": best_vectors.detach().to(torch.float32).clone()}
    return table, weights


def read_final_mu(run_dir: str | Path) -> tuple[float, float, float]:
    """The last ``mu`` of a run (its ``metrics.csv``'s final :data:`MU_COLUMNS`): what ``--mu-from RUN_DIR``
    reads, e.g. from a MOI-IM run."""
    path = Path(run_dir) / METRICS
    if not path.is_file():
        raise ValueError(f"--mu-from {run_dir}: {path} does not exist; expected a run directory with a {METRICS}")
    metrics = pd.read_csv(path)
    missing = [c for c in MU_COLUMNS if c not in metrics.columns]
    if missing or not len(metrics):
        raise ValueError(f"--mu-from {run_dir}: {path} has no {', '.join(missing) or 'rows'}; expected the columns "
                         f"{', '.join(MU_COLUMNS)} of a learner with a team composition (e.g. MOI-IM)")
    mu = tuple(float(metrics[c].iloc[-1]) for c in MU_COLUMNS)
    if not all(math.isfinite(p) and p >= 0 for p in mu) or sum(mu) <= 0:
        raise ValueError(f"--mu-from {run_dir}: its final mu {mu} is not a probability vector")
    return mu  # type: ignore[return-value]
