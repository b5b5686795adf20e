"""A run's ``training.png``: its best team's refined fraction against frames and its final Pareto front, and for a
run with island diagnostics (MOI-IM's ``islands.csv``) a second row of panels.

``save_figure`` writes every PNG of the package: atomically, at one resolution.
"""

from __future__ import annotations

import io
import os
from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")  # figures are files; no display is needed or wanted
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

from moiim.run import directory  # noqa: E402
from moiim.run.storage import write_bytes_atomic  # noqa: E402


def save_figure(fig: plt.Figure, path: Path) -> Path:
    """Write ``fig`` to ``path`` as PNG, atomically, and close it."""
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
    islands' policies hold, how far ES products move from their parents, and whether the DDPG products head for
    the ore they sense (where the run measured it)."""
    run_dir = Path(run_dir)
    metrics = pd.read_csv(run_dir / directory.METRICS)
    islands_path = run_dir / "islands.csv"
    islands = pd.read_csv(islands_path) if islands_path.exists() else pd.DataFrame()
    layout = [["curve"] * 3 + ["front"] * 3]
    if len(islands):
        layout.append(["share"] * 2 + ["change"] * 2 + ["toward"] * 2)
    fig, axes = plt.subplot_mosaic(layout, figsize=(14, 4.5 * len(layout)), layout="constrained")
    curve, front_ax = axes["curve"], axes["front"]
    curve.plot(metrics["frames"], 100 * metrics["best_refined_fraction"], color="C0")
    curve.set_xlabel("frames (environment steps)")
    curve.set_ylabel("ores refined by the best team (%)")
    curve.set_ylim(0, 100)
    curve.grid(alpha=0.3)
    front_path = run_dir / directory.FRONT
    if front_path.exists():
        _front_axes(front_ax, pd.read_csv(front_path), color="C1")
    front_ax.set_title(f"Pareto front (hypervolume {metrics['hypervolume'].iloc[-1]:.3f})")
    front_ax.grid(alpha=0.3)
    if len(islands):
        _island_axes((axes["share"], axes["change"], axes["toward"]), metrics, islands)
    fig.suptitle(title or run_dir.name)
    return save_figure(fig, run_dir / directory.PLOT)


def _island_axes(axes: Sequence[plt.Axes], metrics: pd.DataFrame, islands: pd.DataFrame) -> None:
    share, change, toward = axes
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
    if "ddpg_toward_ore" in islands:  # runs from before it was measured have no such column
        for i, (name, rows) in enumerate(islands.groupby("class", sort=False)):
            toward.plot(rows["frames"], rows["ddpg_toward_ore"], color=f"C{i}", label=name)
        toward.axhline(0.25, color="grey", ls=":", label="a constant heading")
        toward.legend(fontsize="x-small")
    else:
        toward.text(0.5, 0.5, "not measured in this run", ha="center", transform=toward.transAxes)
    toward.set_xlabel("frames (environment steps)")
    toward.set_ylabel("DDPG product: heads for sensed ore")
    toward.set_ylim(0, 1.02)
    toward.grid(alpha=0.3)
