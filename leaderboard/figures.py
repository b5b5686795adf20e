"""Figures, written as PNG next to the data they are drawn from (a run's own ``training.png`` is
``moiim.run.plot.plot_run``'s).

``plot_seeds`` draws, for each group of runs, the mean and 95 % bootstrap interval of their curves, as the paper's
figures 3 and 4 do.
``paper_figures(results_dir)`` draws the paper's figures 3 to 6 from the stored results (``leaderboard.score``),
without any run directory (``python -m leaderboard figures``, ``make figures``).
"""

from __future__ import annotations

import itertools
import os
import re
from pathlib import Path
from typing import Mapping, Sequence

import matplotlib

matplotlib.use("Agg")  # figures are files; no display is needed or wanted
import matplotlib.pyplot as plt  # noqa: E402
import moocore  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from leaderboard.metrics import bootstrap_ci  # noqa: E402
from moiim.run.plot import save_figure  # noqa: E402


def plot_seeds(groups: Mapping[str, Sequence[str | os.PathLike]], out: str | os.PathLike, title: str = "",
               references: pd.DataFrame | None = None) -> Path:
    """One curve per group (label -> run directories): :func:`plot_curves` of their ``metrics.csv`` files, read
    as ``leaderboard.score`` reads a run (``read_curve``), for run directories that are not in the stored results;
    ``references`` (``learner``, ``best_refined_end``, one row per layout) as horizontal lines."""
    from leaderboard.score import read_curve

    curves = pd.concat([read_curve(run, {"learner": label, "seed": seed})
                        for label, runs in groups.items() for seed, run in enumerate(runs)], ignore_index=True)
    if references is None:
        references = pd.DataFrame(columns=["learner", "best_refined_end"])
    return plot_curves(curves, references, title, Path(out))


# -- the paper's figures, from the stored results (``leaderboard.score``) ---------------------------------------
PAPER_PRESETS = {"c3": "fig3", "c4": "fig4", "c3-wholemap": "fig3", "c4-wholemap": "fig4"}
"""The presets of the paper's figures 3 and 4, in both task families."""
_CAPTIONS = {
    "fig3_{}_refined.png": "Fig. 3 (left): {}, ores refined by the best team against frames, mean and 95 % band",
    "fig3_{}_fronts.png": "Fig. 3 (right): {}, median Pareto fronts over seeds; every seed's points faded",
    "fig4_{}_refined.png": "Fig. 4 (A): {}, MOI-IM's four sampling strategies and the baselines, ores refined",
    "fig4_{}_fronts.png": "Fig. 4 (B): {}, median Pareto fronts over seeds; every seed's points faded",
    "fig6_{}_lineage.png": "Fig. 6: {}, one island's NS-ES lineage (node size: descendants; colour: scalarised "
                           "fitness)",
}
PAPER_FIGURES = {
    **{name.format(preset): caption.format(preset) for preset, fig in PAPER_PRESETS.items()
       for name, caption in _CAPTIONS.items() if name.startswith(fig) or name.startswith("fig6")},
    "fig5_composition.png": "Fig. 5: final team composition mu by sampling strategy and preset, mean over seeds",
}
"""File name -> caption of the paper's figures :func:`paper_figures` writes."""


def figure_caption(name: str) -> str:
    """The caption of a figure :func:`paper_figures` writes (``<preset>_refined.png`` for other presets); any
    other file is captioned by its name."""
    longer = re.fullmatch(r"(?P<preset>[\w.-]+)_longer_runs_refined\.png", name)
    other_preset = re.fullmatch(r"(?P<preset>[\w.-]+)_refined\.png", name)
    if name in PAPER_FIGURES:
        return PAPER_FIGURES[name]
    if longer:
        return f"{longer['preset']}: the runs that go on past the main budget, refined fraction against frames"
    if other_preset:
        return f"{other_preset['preset']}: ores refined by the best team against frames, mean and 95 % band"
    return name


def _label(learner: str, seeds: int) -> str:
    return f"{learner} ({seeds} seed{'s' if seeds != 1 else ''})"


def plot_curves(curves: pd.DataFrame, references: pd.DataFrame, title: str, path: Path) -> Path:
    """Mean and 95 % bootstrap band over seeds of each learner's running-best refined fraction, on the frames
    every seed reached; reference rows (``runs.csv``'s planner and greedy-reactive) as horizontal lines."""
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for i, (learner, group) in enumerate(curves.groupby("learner", sort=True)):
        table = group.pivot_table(index="frames", columns="seed", values="best_refined").dropna()
        mean, low, high = bootstrap_ci(table.to_numpy().T)
        ax.plot(table.index, 100 * mean, color=f"C{i}", label=_label(learner, table.shape[1]))
        ax.fill_between(table.index, 100 * low, 100 * high, color=f"C{i}", alpha=0.2)
    styles = itertools.cycle(("--", ":", "-."))  # cycled: a reference beyond the styles is drawn, not dropped
    for style, (learner, group) in zip(styles, references.groupby("learner", sort=True)):
        ax.axhline(100 * group["best_refined_end"].mean(), color="k", linestyle=style,
                   label=f"{learner}, mean of {len(group)} layouts")
    ax.set_xlabel("frames (environment steps)")
    ax.set_ylabel("ores refined by the best team (%)")
    ax.set_ylim(-2, 102)  # below 0, so that a learner which refines nothing draws a line above the axis
    ax.set_title(title, fontsize="medium")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="x-small", loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return save_figure(fig, path)


def median_front(fronts: pd.DataFrame) -> np.ndarray:
    """The 50 % empirical attainment surface (moocore's EAF) of the seeds' fronts of normalised ``Phi``: the
    points attained by at least half of the seeds, sorted by the first objective."""
    points = fronts[["phi0_norm", "phi1_norm"]].to_numpy(dtype=np.float64)
    sets = pd.factorize(fronts["seed"])[0] + 1
    surface = -moocore.eaf(-points, sets, percentiles=[50])[:, :2]  # moocore minimises
    return surface[np.argsort(surface[:, 0], kind="stable")]


def one_point_learners(fronts: pd.DataFrame) -> list[str]:
    """The learners whose final front is one point on every seed: their median front is that point, and their
    hypervolume scores one team, not a trade-off."""
    sizes = fronts.groupby(["learner", "seed"]).size()
    return sorted(learner for learner, per_seed in sizes.groupby(level="learner") if (per_seed == 1).all())


def plot_fronts(fronts: pd.DataFrame, title: str, path: Path) -> Path | None:
    """The median front of every learner with a front of more than one point on some seed; the others are
    named on the figure. ``None`` (no figure) where every learner's front is one point on every seed."""
    single = one_point_learners(fronts)
    if set(single) == set(fronts["learner"]):
        return None
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for i, (learner, group) in enumerate(fronts[~fronts["learner"].isin(single)].groupby("learner", sort=True)):
        ax.scatter(group["phi0_norm"], group["phi1_norm"], s=10, color=f"C{i}", alpha=0.2, linewidths=0)
        surface = median_front(group)
        ax.step(surface[:, 0], surface[:, 1], where="post", color=f"C{i}",
                label=_label(learner, group["seed"].nunique()))
        ax.scatter(surface[:, 0], surface[:, 1], s=16, color=f"C{i}")
    ax.set_xlabel(r"iron objective $\phi_0$ (normalised)")
    ax.set_ylabel(r"calcite objective $\phi_1$ (normalised)")
    ax.set_xlim(-0.02, 1.02)
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(title, fontsize="medium")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="x-small", loc="upper left", bbox_to_anchor=(1.01, 1.0))
    if single:
        ax.text(0.0, -0.22, f"one point on every seed, not drawn: {', '.join(single)}", transform=ax.transAxes,
                fontsize="x-small", va="top")
    return save_figure(fig, path)


def plot_composition(curves: pd.DataFrame, path: Path) -> Path:
    """Stacked bars of the final ``mu`` (rover, excavator, refiner) per preset and learner, mean over seeds."""
    columns = ["mu_rover", "mu_excavator", "mu_refiner"]
    final = curves.dropna(subset=columns).sort_values("frames").groupby(["preset", "learner", "seed"]).last()
    mean = final.groupby(["preset", "learner"])[columns].mean()
    seeds = final.groupby(["preset", "learner"]).size()
    fig, ax = plt.subplots(figsize=(1.2 * len(mean) + 2.5, 4))
    bottom = np.zeros(len(mean))
    for column, colour in zip(columns, ("C0", "C1", "C2")):
        ax.bar(range(len(mean)), mean[column], bottom=bottom, color=colour, label=column.removeprefix("mu_"))
        bottom += mean[column].to_numpy()
    ax.set_xticks(range(len(mean)), [f"{p}\n{l}\n({seeds[(p, l)]} seeds)" for p, l in mean.index],
                  fontsize="x-small")
    ax.set_ylabel(r"final team composition $\mu$")
    ax.set_ylim(0, 1)
    ax.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return save_figure(fig, path)


def plot_lineage(lineage: pd.DataFrame, path: Path) -> Path:
    """The tree of one island's ES products (``leaderboard.score.lineage_rows``): generation on the x axis,
    each root's subtree in its own band of rows, node area ~ descendants, colour = scalarised fitness."""
    children: dict[int, list[int]] = {}
    for node, parent in zip(lineage["id"], lineage["parent"]):
        children.setdefault(int(parent), []).append(int(node))
    # Leaves take the next row in depth-first order, a parent sits at its children's mean: a post-order walk with
    # a stack (chains of ES products grown from ES products run hundreds deep in long runs).
    rows: dict[int, float] = {}
    leaves = 0
    stack = [(root, False) for root in reversed(children.get(-1, []))]
    while stack:
        node, expanded = stack.pop()
        kids = children.get(node, [])
        if not kids:
            rows[node], leaves = float(leaves), leaves + 1
        elif expanded:
            rows[node] = float(np.mean([rows[k] for k in kids]))
        else:
            stack += [(node, True), *((k, False) for k in reversed(kids))]
    table = lineage.set_index("id")
    fig, ax = plt.subplots(figsize=(8, 5))
    for node, parent in zip(lineage["id"], lineage["parent"]):
        if parent >= 0:
            ax.plot([table.at[parent, "generation"], table.at[node, "generation"]], [rows[parent], rows[node]],
                    color="0.7", linewidth=0.6, zorder=1)
    nodes = table.loc[list(rows)]
    fitness = nodes["fitness"].to_numpy(dtype=np.float64)
    played = np.isfinite(fitness)
    size = 8 + 4 * nodes["descendants"].to_numpy()
    y = np.array(list(rows.values()))
    ax.scatter(nodes["generation"][~played], y[~played], s=size[~played], color="0.75", zorder=2,
               label="never played in a team")
    points = ax.scatter(nodes["generation"][played], y[played], s=size[played], c=fitness[played], cmap="viridis",
                        vmin=0, vmax=max(1e-9, fitness[played].max(initial=0.0)), zorder=2)
    fig.colorbar(points, ax=ax, label="mean scalarised fitness of its teams")
    key = lineage.iloc[0]
    ax.set_title(f"{key['preset']} {key['learner']} seed {int(key['seed'])}: island {int(key['island'])}'s NS-ES "
                 f"lineage ({(lineage['origin'] == 'es').sum()} products)", fontsize="medium")
    ax.set_xlabel("generation")
    ax.set_yticks([])
    ax.legend(fontsize="x-small", loc="lower right")
    return save_figure(fig, path)


def layouts_played(references: pd.DataFrame, curves: pd.DataFrame) -> pd.DataFrame:
    """The reference rows of the layouts (seeds) that ``curves`` played: a figure of runs on two seeds draws the
    reactive team's mean over those two layouts, not over all five."""
    return references[references["seed"].isin(curves["seed"].unique())]


def paper_figures(results_dir: str | os.PathLike) -> list[Path]:
    """Figures 3 to 6 from the stored results (``runs.csv``, ``curves.csv``, ``fronts.csv``, ``lineage.csv`` of
    ``results_dir``) into ``results_dir/figures``, for each preset of :data:`PAPER_PRESETS` stored (both task
    families), and the curves of any other preset stored (``<preset>_refined.png``); a figure whose data is not
    stored yet is skipped, and so is a fronts figure whose every learner's front is one point on every seed (the
    page says so instead). A figure of these names left from earlier results is removed."""
    from leaderboard.score import past_budget

    results_dir = Path(results_dir)
    out = results_dir / "figures"
    runs = pd.read_csv(results_dir / "runs.csv")
    curves = pd.read_csv(results_dir / "curves.csv")
    fronts = pd.read_csv(results_dir / "fronts.csv")
    lineage_path = results_dir / "lineage.csv"
    lineage = pd.read_csv(lineage_path) if lineage_path.exists() else pd.DataFrame(columns=["preset", "learner"])
    references = runs[runs["source"] == "reference"]
    written = []
    longer = past_budget(curves["learner"])  # a figure of their own
    for preset in sorted(set(curves["preset"])):
        figure = f"{PAPER_PRESETS[preset]}_{preset}" if preset in PAPER_PRESETS else preset
        for part, name in ((~longer, f"{figure}_refined.png"), (longer, f"{preset}_longer_runs_refined.png")):
            shown = curves[part & (curves["preset"] == preset)]
            if len(shown):
                written.append(plot_curves(shown, layouts_played(references[references["preset"] == preset], shown),
                                           f"{preset}: best team's refined fraction", out / name))
        main_fronts = fronts[(fronts["preset"] == preset) & ~past_budget(fronts["learner"])]
        if preset in PAPER_PRESETS and len(main_fronts):
            drawn = plot_fronts(main_fronts, f"{preset}: final fronts", out / f"{figure}_fronts.png")
            written += [drawn] if drawn is not None else []
        trees = lineage[(lineage["preset"] == preset) & (lineage["learner"] == "moiim")]
        if preset in PAPER_PRESETS and len(trees):
            first = trees[trees["seed"] == trees["seed"].min()]
            written.append(plot_lineage(first, out / f"fig6_{preset}_lineage.png"))
    moiim = curves[curves["learner"].str.startswith("moiim")]
    if "mu_rover" in curves and len(moiim.dropna(subset=["mu_rover"])):
        written.append(plot_composition(moiim, out / "fig5_composition.png"))
    for stale in sorted(out.glob("*.png")):  # a figure of these names that the stored results no longer give
        if stale not in written and figure_caption(stale.name) != stale.name:
            stale.unlink()
    return written
