"""Can NS-ES climb novelty here? How a policy's novelty changes under the ES's own perturbations.

    python docs/analysis/es_landscape.py RUN_DIR [RUN_DIR ...] [--draws 3] [--pairs 32]
        [--sigmas 1e-6 1e-5 1e-4 1e-3 5e-3 0.02 0.08] [--climb-steps 10] [--populations 8 64 256]
        [--out docs/findings/es_landscape.csv]

An NS-ES step (``moiim.novelty_es``, alg. 1) estimates the gradient of the Gaussian-smoothed novelty from ``Z``
perturbations ``theta +- sigma eps``; the estimate carries information only where the novelty is close to linear
over the cloud of perturbations. For each run (its checkpoint, whose frames the table records), each class and
``--draws`` ES parents drawn as the run draws them (its sampling strategy ``chi``; parent ``d`` from
``numpy.random.default_rng(d)``), the parent and ``--pairs`` mirrored pairs of perturbations play one episode each
in the parent's ES team, as an ES step plays them, for each ``sigma`` of ``--sigmas`` (in the run's
``ESConfig.noise_scale`` units). Per parent and ``sigma``:

* ``latent_move``: mean distance in the island's latent space (standardised: 1 is one standard deviation of the
  buffer's behaviours) from the parent's descriptor to a perturbation's: how much behaviour moves;
* ``diverged``: the share of perturbations whose trajectory (first slot, sensors) leaves the parent's by more than
  ``1e-3`` anywhere in the episode;
* ``refined_up`` / ``refined_down``: the share of perturbations whose team refines more / less than the parent's;
* ``mirrored_corr``: the correlation over the pairs of ``eta(theta + sigma eps) - eta(theta)`` with
  ``eta(theta - sigma eps) - eta(theta)`` (novelty ``eta`` against ``A^N`` without the parent): ``-1`` where the
  novelty is linear over the cloud (each pair's difference then measures the gradient), ``0`` where the two sides
  of a pair are unrelated (what a linear model misses dominates: an estimate from ``Z`` pairs is mostly noise, and
  an ES step mostly a random walk), ``+1`` at a peak or a trough.

A row ``perturbation="mutation"`` gives the first four for ``2 * pairs`` mainland mutations of the same parent
(``moiim.mainland.mutate`` with the run's ``mutation_fraction`` and ``mutation_std_scale``), for comparison.

``--climb-steps N`` (0: skip) then runs N ES steps from the same parents with the run's ``ESConfig`` and each
``Z`` of ``--populations`` (``lr`` scaled by ``sqrt(Z / Z_run)``, so that the random part of a step keeps its size),
describing the updated ``theta`` after each step, and reports the share of searches that end more novel than
their parent and the share of steps that raise the novelty (a random walk: 0.5). A step costs ``Z`` episodes.
A control at the run's own ``Z`` (``shuffled``) takes steps of the same size that ignore the novelties: each step
hands them to the perturbations in a random order. Where the ES climbs no better than its control, its gradient
estimate carries no information, and what it does to novelty is the random walk's.

Writes ``--out`` (a row per run, class, parent and perturbation), the climb table beside it
(``<out stem>_climb.csv``) and ``<out stem>.png`` (latent move and mirrored correlation against ``sigma``, a line
per run, the run's own ``sigma`` marked).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import torch  # noqa: E402

from mining_env.config import CLASS_NAMES  # noqa: E402
from moiim.island import Island  # noqa: E402
from moiim.mainland import mutate  # noqa: E402
from moiim.novelty_es import ESConfig, draw_noise, es_step, knn_novelty, perturbed  # noqa: E402
from moiim.run.storage import load_checkpoint, write_csv_atomic  # noqa: E402
from moiim.run.directory import CHECKPOINT  # noqa: E402
from moiim.train import MOIIM, load_config  # noqa: E402

DIVERGED = 1e-3
"""A perturbation's trajectory has left its parent's once a sensor differs by more than this."""


def play(run: MOIIM, island: Island, vectors: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, np.ndarray]:
    """``vectors`` played in the island's ES team: their latent descriptors, first-slot sensor trajectories and
    the team's refined fractions."""
    evaluation = run.evaluator.evaluate(*island._es_teams(vectors), record=True)
    next_obs, actions, _, _ = island._in_es_team(evaluation.rollout)
    return island.autoencoder.encode(next_obs, actions), next_obs, evaluation.refined_fraction


def moved(descriptors: torch.Tensor, next_obs: torch.Tensor, refined: np.ndarray) -> dict[str, float]:
    """How rows ``1:`` differ from row 0 (the parent): in latent behaviour, in trajectory and in the team's score."""
    return {"latent_move": float((descriptors[1:] - descriptors[0]).norm(dim=1).mean()),
            "diverged": float(((next_obs[1:] - next_obs[0]).abs().amax(dim=(1, 2)) > DIVERGED).float().mean()),
            "refined_up": float((refined[1:] > refined[0]).mean()),
            "refined_down": float((refined[1:] < refined[0]).mean())}


def archive_without_parent(island: Island) -> torch.Tensor:
    """The descriptors of ``A^N`` but the ES parent's, against which every novelty here is measured."""
    return torch.from_numpy(island.novelty.descriptors_without(island.es_parent)).double()


def novelty_without_parent(island: Island, descriptors: torch.Tensor, k: int) -> torch.Tensor:
    return knn_novelty(descriptors.double(), archive_without_parent(island), k)


def landscape(run: MOIIM, island: Island, es: ESConfig, sigma: float, pairs: int, seed: int) -> dict[str, float]:
    config = dataclasses.replace(es, population=2 * pairs, sigma=sigma, update="ranked")  # ranked: mirrored
    theta = island.es_theta
    eps = draw_noise(theta, torch.Generator().manual_seed(seed), config)
    descriptors, next_obs, refined = play(run, island, torch.cat([theta[None], perturbed(theta, eps, config)]))
    eta = novelty_without_parent(island, descriptors, es.k).numpy()
    up, down = eta[1:1 + pairs] - eta[0], eta[1 + pairs:] - eta[0]
    linear = up.std() > 0 and down.std() > 0
    return {**moved(descriptors, next_obs, refined),
            "mirrored_corr": float(np.corrcoef(up, down)[0, 1]) if linear else float("nan")}


def mutations(run: MOIIM, island: Island, n: int, seed: int) -> dict[str, float]:
    """The same measures for ``n`` mainland mutations of the parent (``moiim.mainland.mutate``, the run's settings)."""
    theta, rng, config = island.es_theta, np.random.default_rng(seed), run.config
    children = [mutate(theta, rng, config.mutation_fraction, config.mutation_std_scale) for _ in range(n)]
    return moved(*play(run, island, torch.stack([theta, *children])))


def climb(run: MOIIM, island: Island, es: ESConfig, population: int, steps: int, seed: int,
          shuffled: bool = False) -> list[float]:
    """The novelty of the ES vector after each of ``steps`` steps (index 0: the parent). ``shuffled``: each step's
    novelties are handed to the perturbations in a random order, a step of the same size that ignores them."""
    config = dataclasses.replace(es, population=population, lr=es.lr * math.sqrt(population / es.population))
    theta, generator = island.es_theta, torch.Generator().manual_seed(seed)
    archive = archive_without_parent(island).float()
    order = np.random.default_rng(seed)

    def describe(vectors: torch.Tensor) -> tuple[torch.Tensor, int]:
        descriptors = play(run, island, vectors)[0]
        return (descriptors[torch.from_numpy(order.permutation(len(descriptors)))] if shuffled else descriptors), 0

    path = [float(novelty_without_parent(island, describe(theta[None])[0], es.k)[0])]
    for _ in range(steps):
        theta, _ = es_step(theta, describe, archive, draw_noise(theta, generator, config), config)
        path.append(float(novelty_without_parent(island, describe(theta[None])[0], es.k)[0]))
    return path


def plot(table: pd.DataFrame, own_sigma: dict[str, float], path: Path) -> None:
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    for (run, rung), rows in table[table.perturbation == "es"].groupby(["run", "rung"], sort=False):
        mean = rows.groupby("sigma")[["latent_move", "mirrored_corr"]].mean()
        for ax, column in zip(axes, mean.columns):
            line, = ax.plot(mean.index, mean[column], marker="o", label=f"{rung} ({run.rsplit('/', 1)[-1]})")
            ax.axvline(own_sigma[run], color=line.get_color(), linestyle=":", linewidth=1)
    axes[0].set(xscale="log", xlabel="sigma (the run's noise units; dotted: the run's own)",
                ylabel="latent move (standard deviations)", title="How far a perturbation moves behaviour")
    axes[1].axhline(-1, color="grey", linewidth=0.8)
    axes[1].axhline(0, color="grey", linewidth=0.8)
    axes[1].set(xscale="log", xlabel="sigma", ylim=(-1.05, 1.05), ylabel="corr of mirrored novelty changes",
                title="Is novelty linear over the cloud? (-1 yes, 0 noise)")
    axes[0].legend(fontsize=7)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--draws", type=int, default=3)
    parser.add_argument("--pairs", type=int, default=32)
    parser.add_argument("--sigmas", type=float, nargs="+", default=[1e-6, 1e-5, 1e-4, 1e-3, 5e-3, 0.02, 0.08])
    parser.add_argument("--climb-steps", type=int, default=10)
    parser.add_argument("--populations", type=int, nargs="+", default=[8, 64, 256])
    parser.add_argument("--out", type=Path, default=Path("docs/findings/es_landscape.csv"))
    args = parser.parse_args()
    torch.set_num_threads(1)
    rows, climbs, own_sigma = [], [], {}
    for run_dir in args.runs:
        state = load_checkpoint(run_dir / CHECKPOINT)
        run = MOIIM(load_config(run_dir))
        run.load_state_dict(state["learner"])
        run.generation, run.frames = state["generation"], state["frames"]
        es, name = run.config.es, f"{run_dir.parent.name}/{run_dir.name}"
        own_sigma[name] = es.sigma
        for island in run.islands:
            for draw in range(args.draws):
                island.draw_parent(run.registry, run.target, np.random.default_rng(draw))
                key = {"run": name, "frames": run.frames, "rung": run.config.env_preset,
                       "class": CLASS_NAMES[island.cls], "parent": island.es_parent}
                for sigma in args.sigmas:
                    rows.append({**key, "perturbation": "es", "sigma": sigma,
                                 **landscape(run, island, es, sigma, args.pairs, draw)})
                rows.append({**key, "perturbation": "mutation", **mutations(run, island, 2 * args.pairs, draw)})
                searches = [(z, False) for z in args.populations] + [(es.population, True)]
                for population, shuffled in searches if args.climb_steps else ():
                    path = climb(run, island, es, population, args.climb_steps, draw, shuffled)
                    climbs.append({**key, "population": population, "shuffled": shuffled, "novelty_start": path[0],
                                   "novelty_end": path[-1], "steps_up": float(np.mean(np.diff(path) > 0))})
        print(f"{name}: done", flush=True)
    table = pd.DataFrame(rows)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_csv_atomic(args.out, table)
    plot(table, own_sigma, args.out.with_suffix(".png"))
    pd.set_option("display.width", 200)
    pd.set_option("display.max_columns", None)
    measures = ["latent_move", "diverged", "refined_up", "refined_down", "mirrored_corr"]
    print(table.fillna({"sigma": 0}).groupby(["rung", "perturbation", "sigma"])[measures].mean().round(3))
    if climbs:
        climbed = pd.DataFrame(climbs)
        write_csv_atomic(args.out.with_name(args.out.stem + "_climb.csv"), climbed)
        climbed["ends_higher"] = climbed.novelty_end > climbed.novelty_start
        print(climbed.groupby(["rung", "shuffled", "population"])[["novelty_start", "novelty_end", "ends_higher",
                                                        "steps_up"]].mean().round(3))


if __name__ == "__main__":
    main()
