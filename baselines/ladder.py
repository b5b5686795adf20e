"""The ladder of tasks with known ceilings: each rung's planner, reactive and random-search refined fractions.

    python -m baselines.ladder                                # the full table: docs/ladder.csv and docs/ladder.png
    python -m baselines.ladder --rungs c1 --seeds 0 --frames 2e4 --ceiling-layouts 2 --out /tmp/ladder.csv

The rungs are presets of :data:`mining_env.config.PRESETS` that differ only in coupling, team and ore counts
(spec 1.7a): ``c1`` and ``c2`` below the paper's ``c3`` and ``c4``. Per rung and layout seed (the layouts the
learners train on, ``layout_seed = seed``):

* ``planner`` -- :mod:`baselines.planner`, the ceiling; also its mean over ``--ceiling-layouts`` layouts;
* ``reactive`` -- :mod:`baselines.reactive`, the 20 sensors with no learning;
* ``reactive, best headings`` -- the same policy with its explore heading (one per convoy the team affords: two
  at coupling 1, one otherwise) and settle density chosen for the layout among 48 headings and 3 densities
  (:func:`baselines.reactive.best_heading_search`): what a memoryless policy of the sensors reaches there when
  told which way to go, a reference between the sensors without learning and the planner;
* ``random-search`` -- :mod:`baselines.random_search`, seeded by the layout seed, in five variants: one actor per
  agent or per class (``shared``), at the actor's own init (``x1``, what ``paper-*`` starts from) or scaled by 10
  (``x10``, what ``shared-*`` starts from, actors that move), and one per class scaled by 3 (``x3``, actors that
  move at about half speed, where MOI-IM's ``init_scale=3`` starts); the best so far after each of ``--frames``
  (read from one run of the largest budget, at its last whole batch within each budget).

Each cell is cached as a small JSON file under ``--cache``, so that an interrupted run resumes where it stopped.
The printed table and ``--out`` give, per rung and row, the mean, minimum and maximum over the seeds, and the
per-seed values; the rows of rungs not measured this time are kept from the ``--out`` already there, so that the
table grows rung by rung. A bar chart of the largest budget lands beside it (``.png``), one panel per task family.
"""

from __future__ import annotations

import argparse
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from baselines.planner import planner_score
from baselines.random_search import RandomSearchConfig, random_search
from baselines.reactive import best_heading_search, convoys_affordable, reactive_score
from mining_env import ENV_IDS
from mining_env.config import RUNGS, WHOLE_MAP_SUFFIX, layout_for_seed, make_config


@dataclass(frozen=True)
class SearchVariant:
    name: str
    shared_class_policy: bool
    init_scale: float


SEARCH_VARIANTS = (
    SearchVariant("random-search per-agent x1", False, 1.0),
    SearchVariant("random-search per-agent x10", False, 10.0),
    SearchVariant("random-search shared x1", True, 1.0),
    SearchVariant("random-search shared x3", True, 3.0),
    SearchVariant("random-search shared x10", True, 10.0),
)


def _cached(cache: Path, key: str, compute):
    """``compute()``'s JSON-able result, stored once as ``cache/key.json``."""
    path = cache / f"{key}.json"
    if path.exists():
        return json.loads(path.read_text())
    value = compute()
    cache.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(value))
    os.replace(tmp, path)
    return value


def _best_within(curve: pd.DataFrame, budgets: list[int]) -> list[float]:
    """The best refined fraction after the last whole batch within each budget."""
    return [float(curve.best_refined_fraction[curve.frames <= b].max()) if (curve.frames <= b).any() else 0.0
            for b in budgets]


def measure(rungs: list[str], seeds: list[int], budgets: list[int], ceiling_layouts: int, cache: Path
            ) -> pd.DataFrame:
    """One row per rung, method, budget (0 for the planner and reactive rows) and layout seed."""
    rows = []
    for rung in rungs:
        def add(method: str, frames: int, seed: int, value: float) -> None:
            rows.append(dict(rung=rung, method=method, frames=frames, layout_seed=seed, refined_fraction=value))

        for seed in range(ceiling_layouts):
            config = make_config(rung, layout_seed=seed)
            value = _cached(cache, f"{rung}-planner-{seed}", lambda: planner_score(config, layout_for_seed(config)))
            add(f"planner, layouts 0-{ceiling_layouts - 1}", 0, seed, value)
        for seed in seeds:
            config = make_config(rung, layout_seed=seed)
            layout = layout_for_seed(config)
            add("planner", 0, seed, _cached(cache, f"{rung}-planner-{seed}", lambda: planner_score(config, layout)))
            add("reactive", 0, seed, _cached(cache, f"{rung}-reactive-{seed}", lambda: reactive_score(config, layout)))
            add("reactive, best headings", 0, seed, _cached(
                cache, f"{rung}-reactive-best-headings-{seed}",
                lambda: best_heading_search(config, layout, convoys_affordable(config)).refined_fraction))
            for variant in SEARCH_VARIANTS:
                search = RandomSearchConfig(frames=max(budgets), seed=seed, init_scale=variant.init_scale,
                                            shared_class_policy=variant.shared_class_policy)
                key = f"{rung}-{variant.name.replace(' ', '-')}-{seed}-{search.frames}"
                best = _cached(cache, key, lambda: _best_within(random_search(config, layout, search).curve, budgets))
                for frames, value in zip(budgets, best):
                    add(variant.name, frames, seed, value)
    return pd.DataFrame(rows)


def summarise(results: pd.DataFrame) -> pd.DataFrame:
    """Per rung, method and budget: the rung's rules, then mean, min, max and the per-seed values."""
    out = []
    for (rung, method, frames), group in results.groupby(["rung", "method", "frames"], sort=False):
        config = make_config(rung)
        values = group.refined_fraction.to_numpy()
        out.append(dict(rung=rung, env_id=ENV_IDS[rung], coupling=config.coupling,
                        composition="/".join(map(str, config.composition)), ores=f"{config.n_iron}+{config.n_calcite}",
                        method=method, frames=frames, mean=values.mean(), min=values.min(), max=values.max(),
                        per_seed=" ".join(f"{v:.4f}" for v in values),
                        layout_seeds=" ".join(map(str, group.layout_seed))))
    return pd.DataFrame(out)


def keep_other_rungs(summary: pd.DataFrame, path: Path) -> pd.DataFrame:
    """``summary`` and the rows of the table at ``path`` (if there is one) of the rungs ``summary`` has none of,
    rungs in :data:`mining_env.PRESETS` order."""
    if not path.exists():
        return summary
    stored = pd.read_csv(path, dtype={"per_seed": str, "layout_seeds": str})
    both = pd.concat([stored[~stored["rung"].isin(summary["rung"])], summary], ignore_index=True)
    order = {rung: i for i, rung in enumerate(ENV_IDS)}
    return both.sort_values("rung", key=lambda rungs: rungs.map(order), kind="stable", ignore_index=True)


def print_table(summary: pd.DataFrame) -> None:
    for rung, group in summary.groupby("rung", sort=False):
        first = group.iloc[0]
        print(f"\n{rung} ({first.env_id}): coupling {first.coupling}, agents {first.composition}, ores {first.ores}")
        for row in group.itertuples():
            budget = f"{row.frames / 1e6:.2g} M frames" if row.frames else ""
            print(f"  {row.method:<32} {budget:>13}  {100 * row.mean:5.1f} %  "
                  f"[{100 * row.min:5.1f}, {100 * row.max:5.1f}]  per seed: {row.per_seed}")


def plot(summary: pd.DataFrame, path: Path) -> None:
    """Bars per rung: the planner, the reactive rows and every random search at the largest budget, with the
    range over seeds; a panel per task family."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    largest = summary.frames.max()
    shown = summary[(summary.frames == 0) | (summary.frames == largest)]
    shown = shown[~shown.method.str.startswith("planner,")]
    methods = list(dict.fromkeys(shown.method))
    families = [(name, [r for r in dict.fromkeys(shown.rung) if r.endswith(WHOLE_MAP_SUFFIX) == whole_map])
                for name, whole_map in (("observation radius 10-14", False), ("whole-map sensing", True))]
    families = [(name, rungs) for name, rungs in families if rungs]
    width = 0.8 / len(methods)
    fig, axes = plt.subplots(1, len(families), figsize=(6 * len(families) + 3, 4.5), squeeze=False, sharey=True)
    for ax, (family, rungs) in zip(axes[0], families):
        for i, method in enumerate(methods):
            part = shown[shown.method == method].set_index("rung").reindex(rungs)
            x = np.arange(len(rungs)) + (i - (len(methods) - 1) / 2) * width
            err = np.vstack([part["mean"] - part["min"], part["max"] - part["mean"]]) * 100
            label = method if (part["frames"].fillna(0) == 0).all() else f"{method} ({largest / 1e6:.2g} M frames)"
            ax.bar(x, part["mean"] * 100, width, yerr=err, capsize=2, label=label)
        ax.set_xticks(np.arange(len(rungs)), rungs)
        ax.set_ylim(0, 105)
        ax.set_title(family)
    axes[0][0].set_ylabel("ores refined (%), mean and range over layout seeds")
    fig.suptitle("The ladder: ceiling (planner), sensors without learning (reactive), random search")
    axes[0][-1].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    tmp = path.with_name(path.stem + ".tmp.png")
    fig.savefig(tmp, dpi=120)
    plt.close(fig)
    os.replace(tmp, path)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rungs", nargs="+", default=list(RUNGS), choices=list(ENV_IDS),
                        help="default: the 10-14 radius family, c1 to c4")
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4], help="layout seeds")
    parser.add_argument("--frames", nargs="+", type=float, default=[5e5, 1.5e6],
                        help="random-search budgets, in frames")
    parser.add_argument("--ceiling-layouts", type=int, default=20,
                        help="also the planner's mean over layout seeds 0..N-1")
    parser.add_argument("--out", type=Path, default=Path("docs/ladder.csv"))
    parser.add_argument("--cache", type=Path, default=Path("runs/ladder/cells"), help="one JSON file per measured cell")
    args = parser.parse_args(argv)
    budgets = sorted(int(f) for f in args.frames)
    if budgets[0] < 1 or args.ceiling_layouts < 0:
        parser.error("--frames must be >= 1 and --ceiling-layouts >= 0")
    torch.set_num_threads(1)
    summary = summarise(measure(args.rungs, args.seeds, budgets, args.ceiling_layouts, args.cache))
    print_table(summary)
    summary = keep_other_rungs(summary, args.out)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_suffix(".tmp")
    summary.to_csv(tmp, index=False, float_format="%.4f")
    os.replace(tmp, args.out)
    plot(summary, args.out.with_suffix(".png"))
    print(f"\nwrote {args.out} and {args.out.with_suffix('.png')}")


if __name__ == "__main__":
    main()
