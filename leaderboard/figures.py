"""Figures, written as PNG next to the data they are drawn from.

``plot_run(run_dir)`` draws one run (its ``metrics.csv`` and ``pareto_front.csv``): the best team's refined
fraction against frames, and the final Pareto front of normalised team fitness. ``plot_seeds`` draws, for each
group of runs, the mean and 95 % bootstrap interval of their curves, as the paper's figures 3 and 4 do.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Mapping, Sequence

import matplotlib

matplotlib.use("Agg")  # figures are files; no display is needed or wanted
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from leaderboard.metrics import bootstrap_ci  # noqa: E402
from moiim.storage import write_bytes_atomic  # noqa: E402


def _save(fig: plt.Figure, path: Path) -> Path:
    import io

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=120, bbox_inches="tight")
    plt.close(fig)
    write_bytes_atomic(path, buffer.getvalue())
    return path


def _front_axes(ax: plt.Axes, front: pd.DataFrame, label: str | None = None, **style) -> None:
    front = front.sort_values("phi0_norm")
    ax.step(front["phi0_norm"], front["phi1_norm"], where="post", **style)
    ax.scatter(front["phi0_norm"], front["phi1_norm"], s=18, label=label, **style)
    ax.set_xlabel(r"iron objective $\phi_0$ (normalised)")
    ax.set_ylabel(r"calcite objective $\phi_1$ (normalised)")
    ax.set_xlim(0, 1.02)
    ax.set_ylim(0, 1.02)


def plot_run(run_dir: str | os.PathLike, title: str | None = None) -> Path:
    """Write ``run_dir/training.png`` from ``metrics.csv`` (and ``pareto_front.csv`` where it exists); a run with
    island diagnostics (``islands.csv``, ``moiim.diagnostics``) gets a second row: the share of elite slots the
    islands' policies hold, and how far ES products move from their parents."""
    run_dir = Path(run_dir)
    metrics = pd.read_csv(run_dir / "metrics.csv")
    islands_path = run_dir / "islands.csv"
    islands = pd.read_csv(islands_path) if islands_path.exists() else pd.DataFrame()
    rows = 2 if len(islands) else 1
    fig, axes = plt.subplots(rows, 2, figsize=(10, 4 * rows), squeeze=False)
    (curve, front_ax) = axes[0]
    curve.plot(metrics["frames"], 100 * metrics["best_refined_fraction"], color="C0")
    curve.set_xlabel("frames (environment steps)")
    curve.set_ylabel("ores refined by the best team (%)")
    curve.set_ylim(0, 100)
    curve.grid(alpha=0.3)
    front_path = run_dir / "pareto_front.csv"
    if front_path.exists():
        _front_axes(front_ax, pd.read_csv(front_path), color="C1")
    front_ax.set_title(f"Pareto front (hypervolume {metrics['hypervolume'].iloc[-1]:.3f})")
    front_ax.grid(alpha=0.3)
    if len(islands):
        _island_axes(axes[1], metrics, islands)
    fig.suptitle(title or run_dir.name)
    return _save(fig, run_dir / "training.png")


def _island_axes(axes: Sequence[plt.Axes], metrics: pd.DataFrame, islands: pd.DataFrame) -> None:
    share, change = axes
    for column, label in (("elite_slots_island", "island products"),
                          ("elite_slots_island_lineage", "island products and descendants")):
        if column in metrics:
            share.plot(metrics["frames"], 100 * metrics[column], label=label)
    share.set_xlabel("frames (environment steps)")
    share.set_ylabel("elite teams' slots (%)")
    share.set_ylim(0, 100)
    share.legend(fontsize="small")
    share.grid(alpha=0.3)
    for i, (name, rows) in enumerate(islands.groupby("class", sort=False)):
        change.plot(rows["frames"], rows["es_action_change"], color=f"C{i}", label=f"{name}: ES product")
        change.plot(rows["frames"], rows["mutation_action_change"], color=f"C{i}", ls=":",
                    label=f"{name}: one mutation")
    change.set_yscale("log")
    change.set_xlabel("frames (environment steps)")
    change.set_ylabel("mean |action change| from the parent")
    change.legend(fontsize="x-small", ncol=2)
    change.grid(alpha=0.3)


def running_best(metrics: pd.DataFrame, frames: np.ndarray) -> np.ndarray:
    """The best refined fraction seen up to each of ``frames`` (0 before the first generation) of one run's
    ``metrics.csv``: the curve the paper's figures 3 and 4 plot, held constant between generations."""
    best = np.maximum.accumulate(metrics["best_refined_fraction"].to_numpy())
    idx = np.searchsorted(metrics["frames"].to_numpy(), frames, side="right") - 1
    return np.where(idx >= 0, best[np.clip(idx, 0, None)], 0.0)


def plot_seeds(groups: Mapping[str, Sequence[str | os.PathLike]], out: str | os.PathLike,
               n_points: int = 100) -> Path:
    """One curve per group (label -> run directories): the mean and 95 % bootstrap interval over its seeds of
    :func:`running_best`, on a common grid of frames up to the shortest run."""
    curves = {label: [pd.read_csv(Path(d) / "metrics.csv") for d in dirs] for label, dirs in groups.items()}
    end = min(c["frames"].iloc[-1] for runs in curves.values() for c in runs)
    grid = np.linspace(0, end, n_points)
    fig, ax = plt.subplots(figsize=(5.5, 4))
    for label, runs in curves.items():
        mean, low, high = bootstrap_ci(np.array([running_best(c, grid) for c in runs]))
        ax.plot(grid, 100 * mean, label=f"{label} ({len(runs)} seeds)")
        ax.fill_between(grid, 100 * low, 100 * high, alpha=0.25)
    ax.set_xlabel("frames (environment steps)")
    ax.set_ylabel("ores refined by the best team (%)")
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small")
    return _save(fig, Path(out))
