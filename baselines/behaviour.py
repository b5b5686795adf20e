"""MO-AIM's behaviour space (spec 4.2): descriptors from island rollouts, a PCA fitted to them, and an unstructured
archive in the PCA space where the higher-utility actor wins where two overlap.

* :func:`island_layout`: the run's layout with only one class's agents (their starts and observation radii): the
  island of that class, "a team of that class's agents alone, all playing it".
* :func:`describe`: each actor plays one episode on its island, every agent of the class playing it
  (deterministic, the spec 2 actor), all actors in one engine batch. Its descriptor is, per step, the distance
  from an agent to its closest other agent and to the closest unrefined ore (ore centre), averaged over the
  team's agents, over the ``T`` steps of the episode: ``2 T`` numbers, divided by the map size [A]. Its utility
  is the class utility (eq. 9) summed over the episode, averaged over the agents: the archive's quality.
* :func:`fit_pca` / :meth:`PCA.project`: principal components by numpy's SVD of the centred data set [A: the
  draft cites Cully 2019 (AURORA), whose PCA variant is this; two components, as MOI-IM's latent space]. Signs are
  fixed (each component's largest entry positive) so that a refit on the same data gives the same space.
* :func:`unstructured_archive`: Cully & Demiris' unstructured archive without its exploitation margin [A]: actors
  are taken in descending utility, and one enters if no actor already in is within ``threshold`` of it (so
  where two overlap the higher-utility one stays), up to ``capacity`` actors.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import torch

from mining_env.config import Layout, MiningConfig, REFINED
from mining_env.engine import BatchedMiningEngine
from moiim.policy import PolicyStack


def island_layout(layout: Layout, cls: int) -> Layout:
    """``layout`` with only the agents of class ``cls`` (their slots' starts and observation radii)."""
    slots = np.flatnonzero(layout.agent_classes == cls)
    if not len(slots):
        raise ValueError(f"the layout has no agent of class {cls}")
    return dataclasses.replace(layout, agent_classes=layout.agent_classes[slots],
                               agent_starts=layout.agent_starts[slots], obs_radii=layout.obs_radii[slots])


@dataclass(frozen=True)
class Behaviour:
    descriptors: np.ndarray
    """``(n, 2 T)`` float64: per step ``t``, ``[2 t]`` the mean distance to the closest other agent and
    ``[2 t + 1]`` to the closest unrefined ore, over the map size."""
    utility: np.ndarray
    """``(n,)`` the class utility summed over the episode, mean over the agents."""
    frames: int
    """``n * T``: one episode per actor."""


@torch.no_grad()
def describe(config: MiningConfig, layout: Layout, vectors: torch.Tensor,
             device: str | torch.device = "cpu") -> Behaviour:
    """Play each of ``vectors (n, D)`` for one episode on ``layout`` (every agent playing it) and describe it."""
    n, s = vectors.shape[0], layout.n_agents
    if n == 0:
        return Behaviour(np.zeros((0, 2 * config.max_steps)), np.zeros(0), 0)
    engine = BatchedMiningEngine(config.replace(allow_unreachable=True), layout, batch_size=n, device=device)
    stack = PolicyStack.from_vectors(vectors.to(engine.device, engine.dtype).repeat_interleave(s, dim=0))
    far = config.map_size * 2 ** 0.5  # no other agent, or no unrefined ore left: the largest distance there is
    eye = torch.eye(s, dtype=torch.bool, device=engine.device)
    obs = engine.reset()
    steps = []
    utility = torch.zeros(n, dtype=torch.float64, device=engine.device)
    for _ in range(config.max_steps):
        obs, _, step_utility, _ = engine.step(stack.act_teams(obs))
        positions = engine.positions
        agents = torch.cdist(positions, positions).masked_fill(eye, far).amin(dim=2).clamp(max=far)  # (n, S)
        ores = torch.cdist(positions, engine.ore_positions)
        ores = ores.masked_fill((engine.stages == REFINED)[:, None, :], far).amin(dim=2).clamp(max=far)
        steps.append(torch.stack([agents.mean(dim=1), ores.mean(dim=1)], dim=1))
        utility += step_utility.double().mean(dim=1)
    descriptors = torch.stack(steps, dim=1).reshape(n, -1).double() / config.map_size
    return Behaviour(descriptors.cpu().numpy(), utility.cpu().numpy(), n * config.max_steps)


@dataclass(frozen=True)
class PCA:
    mean: np.ndarray
    """``(d,)`` the data set's mean."""
    components: np.ndarray
    """``(k, d)`` orthonormal rows, by decreasing explained variance (zero rows past the data's rank)."""
    variance: np.ndarray
    """``(k,)`` the data set's variance along each component."""

    def project(self, points: np.ndarray) -> np.ndarray:
        """``(n, d) -> (n, k)`` coordinates in the behaviour space."""
        return (np.asarray(points, dtype=np.float64) - self.mean) @ self.components.T

    @property
    def spread(self) -> float:
        """The data set's root-mean-square distance to its mean within the space."""
        return float(np.sqrt(self.variance.sum()))


def fit_pca(data: np.ndarray, k: int = 2) -> PCA:
    """The first ``k`` principal components of ``data (n, d)`` (numpy SVD of the centred data)."""
    data = np.asarray(data, dtype=np.float64)
    if data.ndim != 2 or len(data) < 1 or not np.all(np.isfinite(data)):
        raise ValueError(f"data has shape {data.shape}; expected finite (n >= 1, d) descriptors")
    mean = data.mean(axis=0)
    _, singular, vt = np.linalg.svd(data - mean, full_matrices=False)
    components = np.zeros((k, data.shape[1]))
    variance = np.zeros(k)
    r = min(k, len(singular))
    components[:r], variance[:r] = vt[:r], singular[:r] ** 2 / len(data)
    flip = np.sign(components[np.arange(k), np.abs(components).argmax(axis=1)])
    components *= np.where(flip == 0, 1.0, flip)[:, None]
    return PCA(mean, components, variance)


def unstructured_archive(points: np.ndarray, quality: np.ndarray, threshold: float, capacity: int) -> np.ndarray:
    """Indices of the actors the archive keeps, best first: in descending ``quality`` (ties: lower index first),
    each enters unless an actor already in lies within ``threshold`` (Euclidean) of it, until ``capacity``."""
    points, quality = np.asarray(points, dtype=np.float64), np.asarray(quality, dtype=np.float64)
    if len(points) != len(quality):
        raise ValueError(f"{len(points)} points but {len(quality)} qualities")
    kept: list[int] = []
    for i in np.lexsort((np.arange(len(quality)), -quality)):
        if len(kept) >= capacity:
            break
        if not kept or np.min(np.linalg.norm(points[kept] - points[i], axis=1)) > threshold:
            kept.append(int(i))
    return np.array(kept, dtype=np.int64)
