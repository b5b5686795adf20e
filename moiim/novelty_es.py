"""NS-ES: an evolution-strategy step on k-nearest-neighbour novelty (paper section 2, alg. 1; alg. 4 line 5).

A policy's novelty is the mean distance from its behaviour descriptor to its ``k`` nearest neighbours among the
descriptors of the island's novelty archive ``A^N`` (paper 2: ``eta = 1/K sum_k ||d_theta - d_k||``). One ES step
from the flat policy vector ``theta`` (``D`` values):

    alg. 1 line 2   eps_1 .. eps_Z ~ N(0, I)
    alg. 1 line 3   eta_i = novelty(describe(theta + sigma eps_i))
    alg. 1 line 4   theta <- theta + lr / (Z sigma) * sum_i eta_i eps_i

``update="raw"`` is that line 4 as the paper writes it. Its expectation is ``lr`` times the gradient of the
Gaussian-smoothed novelty, but the novelties are not centred, so it also carries a random walk of standard
deviation ``lr * mean(eta) / (sigma sqrt(Z))`` per coordinate. That walk grows with the novelty itself: where
the descriptor moves by ``G`` per unit of parameter, each step changes the novelty by a random relative amount
of about ``lr G / (sigma sqrt(Z))``, so a large ``lr`` feeds on itself and diverges (on a linear toy with
``G = 10``, ``lr = 0.01`` multiplies the novelty by 10^7 in 20 steps). The autoencoder standardises its latent,
which keeps ``eta`` of order 1 or less on real trajectories.
``update="ranked"`` is the variant of the NS-ES paper (Conti et al. 2018, after Salimans et al. 2017):
mirrored pairs ``theta +- sigma eps_j`` (``Z / 2`` noise vectors), novelties replaced by centred ranks in
``[-0.5, 0.5]``, and ``theta <- theta + lr / (Z sigma) * sum_j (r_j+ - r_j-) eps_j``; it is invariant to the
novelty's scale and has much less variance. Both are plain gradient ascent (no Adam) so that ``lr`` means the
same in both.

Defaults [A] (the paper gives none): ``Z = 10``, ``sigma = 0.02`` (Salimans et al., Conti et al.), ``k = 10``
(the paper, Conti et al.) and ``lr = 0.002``. Those two papers step with Adam at ``0.01``, i.e. at most about
``sigma / 2`` per coordinate; with plain ascent the ranked update moves a coordinate by about
``lr sqrt(Z / 12) / (Z sigma)``, which is ``sigma / 2`` at ``lr = 0.002`` for ``Z = 10``, and the raw update
moves about as much at a typical novelty ``eta ~ 0.3`` in the standardised latent.

How a perturbed policy is described is the caller's business (spec 3: roll it out in the team it last played
in, and count those frames): ``describe`` takes the ``(Z, D)`` perturbed vectors and returns their ``(Z, 2)``
descriptors and the number of environment frames it used. The noise is drawn apart, by :func:`draw_noise` from a
``torch.Generator`` passed by the caller, so that a seed fixes the step and a caller may draw it, and roll out
:func:`perturbed` vectors, before the step (``moiim.train`` rolls the islands' first ES step out with the mainland).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from typing import Any, Callable, NamedTuple

import torch

from moiim.policy import layer_rms
from moiim.validation import check, is_int

Describe = Callable[[torch.Tensor], tuple[torch.Tensor, int]]
"""``describe(vectors (Z, D)) -> (descriptors (Z, latent_dim), frames used)``."""

UPDATES = ("raw", "ranked")
NOISE_SCALES = ("absolute", "layer")

_check = partial(check, "ESConfig")


def _is_positive(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and 0 < value < float("inf")


@dataclass(frozen=True)
class ESConfig:
    """Hyper-parameters of one NS-ES step (alg. 1)."""

    population: int = 10
    """``Z``: perturbations per step (with ``update="ranked"``, ``Z / 2`` mirrored pairs; ``Z`` must be even)."""
    sigma: float = 0.02
    """``sigma``: standard deviation of the parameter perturbations."""
    lr: float = 0.002
    """``lambda`` of alg. 1 line 4: the step size of the update."""
    k: int = 10
    """Nearest neighbours in the novelty archive that the novelty averages over (all of them if fewer)."""
    update: str = "raw"
    """``"raw"``: alg. 1 line 4 as the paper writes it. ``"ranked"``: mirrored pairs and centred ranks
    (Conti et al. 2018)."""
    noise_scale: str = "absolute"
    """``"absolute"``: ``sigma`` and ``lr`` in weight units (alg. 1). ``"layer"``: in units of each layer's RMS
    weight in ``theta`` (``moiim.policy.layer_rms``), so that a step changes behaviour as much whatever the scale
    of the weights; the search runs in those coordinates. [A]"""

    def __post_init__(self) -> None:
        _check("population", self.population, is_int(self.population) and self.population >= 2,
               "expected an integer >= 2")
        _check("sigma", self.sigma, _is_positive(self.sigma), "expected a finite number > 0")
        _check("lr", self.lr, _is_positive(self.lr), "expected a finite number > 0")
        _check("k", self.k, is_int(self.k) and self.k >= 1, "expected an integer >= 1")
        _check("update", self.update, self.update in UPDATES, f"expected one of {UPDATES}")
        _check("noise_scale", self.noise_scale, self.noise_scale in NOISE_SCALES, f"expected one of {NOISE_SCALES}")
        if self.update == "ranked":
            _check("population", self.population, self.population % 2 == 0,
                   'expected an even number with update="ranked" (mirrored pairs)')


class ESStats(NamedTuple):
    """What one step saw: the perturbed policies' mean and largest novelty, and the frames ``describe`` used."""

    mean_novelty: float
    max_novelty: float
    frames: int


def knn_novelty(descriptors: torch.Tensor, archive: torch.Tensor, k: int) -> torch.Tensor:
    """``(Z,)`` mean Euclidean distance from each of ``descriptors (Z, L)`` to its ``min(k, N)`` nearest rows of
    ``archive (N, L)``."""
    if archive.ndim != 2 or descriptors.ndim != 2 or archive.shape[1] != descriptors.shape[1]:
        raise ValueError(f"knn_novelty: descriptors {tuple(descriptors.shape)} and archive {tuple(archive.shape)} "
                         "must be (Z, L) and (N, L)")
    if len(archive) == 0:
        raise ValueError("knn_novelty: the novelty archive is empty; novelty is measured against it")
    distances = torch.cdist(descriptors, archive.to(descriptors))
    return distances.topk(min(k, len(archive)), dim=1, largest=False).values.mean(1)


def centred_ranks(x: torch.Tensor) -> torch.Tensor:
    """Ranks of ``x`` mapped linearly onto ``[-0.5, 0.5]`` (Salimans et al. 2017); ties broken by position."""
    ranks = torch.empty_like(x)
    ranks[torch.argsort(x, stable=True)] = torch.arange(len(x), dtype=x.dtype, device=x.device)
    return ranks / (len(x) - 1) - 0.5


def draw_noise(theta: torch.Tensor, generator: torch.Generator, config: ESConfig = ESConfig()) -> torch.Tensor:
    """Alg. 1 line 2: the ``(Z, D)`` noise ``eps`` of one step from ``theta (D,)`` (with ``update="ranked"``,
    rows ``j`` and ``j + Z/2`` are the mirrored pair ``eps_j``, ``-eps_j``)."""
    if theta.ndim != 1:
        raise ValueError(f"draw_noise: theta has shape {tuple(theta.shape)}; expected a flat vector (D,)")
    mirrored = config.update == "ranked"
    # Drawn on the generator's device so that a seed gives the same noise everywhere.
    eps = torch.randn(config.population // 2 if mirrored else config.population, theta.numel(),
                      generator=generator, device=generator.device, dtype=theta.dtype).to(theta.device)
    return torch.cat([eps, -eps]) if mirrored else eps


def _scale(theta: torch.Tensor, config: ESConfig) -> torch.Tensor:
    # With noise_scale="layer" the step runs in coordinates theta / scale, where each layer's RMS weight is 1.
    return layer_rms(theta) if config.noise_scale == "layer" else torch.ones_like(theta)


def perturbed(theta: torch.Tensor, eps: torch.Tensor, config: ESConfig = ESConfig()) -> torch.Tensor:
    """The ``(Z, D)`` perturbed vectors ``theta + sigma eps_i`` that alg. 1 line 3 describes."""
    return theta + config.sigma * _scale(theta, config) * eps


def es_step(theta: torch.Tensor, describe: Describe, archive: torch.Tensor, eps: torch.Tensor,
            config: ESConfig = ESConfig()) -> tuple[torch.Tensor, ESStats]:
    """One NS-ES step (alg. 1) from ``theta (D,)`` with the noise ``eps`` (:func:`draw_noise`) against the novelty
    archive's descriptors ``archive (N, L)``.

    Returns the new vector (``theta`` is not modified) and the step's :class:`ESStats`.
    """
    if theta.ndim != 1 or eps.shape != (config.population, theta.numel()):
        raise ValueError(f"es_step: theta has shape {tuple(theta.shape)} and eps {tuple(eps.shape)}; expected a "
                         f"flat vector (D,) and ({config.population}, D)")
    z, sigma = config.population, config.sigma
    descriptors, frames = describe(perturbed(theta, eps, config))  # alg. 1 line 3
    if descriptors.shape[0] != z:
        raise ValueError(f"es_step: describe returned {descriptors.shape[0]} descriptors for {z} perturbations")
    novelty = knn_novelty(descriptors.to(theta), archive, config.k)
    # Alg. 1 line 4. With mirroring, sum_i rank_i eps_i over both halves is sum_j (r_j+ - r_j-) eps_j.
    weights = centred_ranks(novelty) if config.update == "ranked" else novelty
    new_theta = theta + _scale(theta, config) * (config.lr / (z * sigma) * (weights @ eps))
    return new_theta, ESStats(novelty.mean().item(), novelty.max().item(), int(frames))
