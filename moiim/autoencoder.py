"""The behaviour-space autoencoder of an island (paper 3.2.1, alg. 4 line 2; AURORA, Cully 2019).

An island infers its behaviour space from the trajectories in its replay buffer: an autoencoder is trained to
reconstruct a fixed-length summary of each trajectory, and its 2-D latent code [A: spec 3] is the behaviour
descriptor that both archives and NS-ES's novelty use. After every :meth:`BehaviourAutoencoder.retrain` the
latent space has moved, so the caller re-projects both archives: it keeps each archived policy's summary
(:meth:`BehaviourAutoencoder.summarize`, network-independent) and maps them again with
:meth:`BehaviourAutoencoder.encode_summaries` (:meth:`BehaviourAutoencoder.encode` does both at once).

The trajectory summary (decision, [A])
    A trajectory's states ``s_1 .. s_T`` (the ``next_obs`` its actions led to; ``s_0`` is the start state, set
    by the layout, not by the policy) and its actions ``a_0 .. a_{T-1}`` are averaged over ``n_windows`` equal
    consecutive windows of time (``adaptive_avg_pool1d``, any ``T``) and flattened:
    ``(T, 20 + 3) -> (n_windows * 23,)``, 10 windows of 5 steps and 230 inputs by default. Why:

    * these are the buffer's transitions (paper 4.2.2: the autoencoder's dataset is the trajectories of
      ``(s, a, s', u)``; the utility is left out, it is the class's reward, not a behaviour). The sensors say
      what an agent meets (ore and agent densities around it), the actions where it goes (the window means of
      ``(dx, dy)`` are its path's displacement, which no sensor measures) and how often it works;
    * a fixed number of windows gives a fixed input size and keeps the temporal order (going to an ore early
      or late are different behaviours), where a time average would not;
    * window means, unlike picking every 5th step, use every step and do not alias a short visit away.

    The sensors are sums of ``v / d`` with ``d`` floored at 1, heavy-tailed (one close ore dominates), so each
    sensor value is compressed by ``symlog(x) = sign(x) log(1 + |x|)``, and then every input is standardised
    with the mean and standard deviation of the buffer's summaries (the deviation floored at 0.1); without the
    compression the squared error would mostly fit the few steps spent next to an object.

Stability of the latent
    The input statistics are recomputed at each retrain, from the data it trains on, and frozen until the next.
    The latent code is then standardised (mean 0, standard deviation 1 per dimension over the same data), so
    that novelty distances keep one scale from retrain to retrain and from island to island (the ES step size
    depends on it, for the raw update). Retraining continues from the current weights (a warm start), so
    consecutive latent spaces stay close.

Architecture and training [A] (the paper takes "parameters from [7]", AURORA, whose networks are sized for
that paper's own sensory inputs; here the input is a vector of 230): an MLP
``230 -> 128 -> 32 -> 2 -> 32 -> 128 -> 230``, ReLU, mean squared reconstruction error, Adam ``lr = 1e-3``,
minibatches of 256 summaries drawn uniformly from the buffer.

Randomness: the initial weights come from ``seed`` (drawn inside ``torch.random.fork_rng``, so the global RNG
is left alone); minibatches from the ``torch.Generator`` passed to :meth:`retrain`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from typing import Any, NamedTuple, Sequence

import torch
from torch import nn
from torch.nn import functional as F

from mining_env.config import ACT_DIM, OBS_DIM
from moiim.buffers import TrajectoryBuffer
from moiim.flat_parameters import flatten_parameters, zero_grad
from moiim.validation import check, is_int

LATENT_DIM = 2
"""Dimension of the behaviour space [A] (spec 3)."""
MIN_INPUT_STD = 0.1
"""Floor of the input standard deviations (inputs are symlog sensors and actions, of order 1)."""

_check = partial(check, "AutoencoderConfig")


@dataclass(frozen=True)
class AutoencoderConfig:
    """Hyper-parameters of the behaviour autoencoder (all [A]; see the module docstring for why)."""

    n_windows: int = 10
    """Equal time windows a trajectory is averaged over; the input has ``n_windows * (20 + 3)`` values."""
    hidden: tuple[int, ...] = (128, 32)
    """Encoder hidden widths; the decoder mirrors them."""
    latent_dim: int = LATENT_DIM
    """Dimension of the behaviour descriptor."""
    lr: float = 1e-3
    """Adam learning rate."""
    batch_size: int = 256
    """Summaries per gradient step (drawn with replacement)."""

    def __post_init__(self) -> None:
        _check("n_windows", self.n_windows, is_int(self.n_windows) and self.n_windows >= 1,
               "expected an integer >= 1")
        hidden = tuple(self.hidden) if isinstance(self.hidden, (tuple, list)) else ()
        _check("hidden", self.hidden, len(hidden) >= 1 and all(is_int(h) and h >= 1 for h in hidden),
               "expected a non-empty sequence of integers >= 1")
        object.__setattr__(self, "hidden", hidden)
        _check("latent_dim", self.latent_dim, is_int(self.latent_dim) and self.latent_dim >= 1,
               "expected an integer >= 1")
        _check("lr", self.lr, isinstance(self.lr, (int, float)) and not isinstance(self.lr, bool) and
               0 < self.lr < float("inf"), "expected a finite number > 0")
        _check("batch_size", self.batch_size, is_int(self.batch_size) and self.batch_size >= 1,
               "expected an integer >= 1")


class RetrainStats(NamedTuple):
    """Reconstruction loss (mean squared error on standardised inputs) over the whole buffer, before and after
    a retrain, computed with the retrain's input statistics so that the two are comparable."""

    loss_before: float
    loss_after: float


def summarize(next_obs: torch.Tensor, actions: torch.Tensor, n_windows: int) -> torch.Tensor:
    """``next_obs (N, T, obs_dim), actions (N, T, act_dim) -> (N, n_windows * (obs_dim + act_dim))``: window
    means of the symlog of each sensor and of each action, window-major."""
    if next_obs.ndim != 3 or actions.ndim != 3 or next_obs.shape[:2] != actions.shape[:2]:
        raise ValueError(f"summarize: next_obs {tuple(next_obs.shape)} and actions {tuple(actions.shape)} must be "
                         "(N, T, obs_dim) and (N, T, act_dim)")
    x = torch.cat([torch.sign(next_obs) * torch.log1p(next_obs.abs()), actions], dim=2)
    pooled = F.adaptive_avg_pool1d(x.transpose(1, 2), n_windows)  # (N, obs_dim + act_dim, n_windows)
    return pooled.transpose(1, 2).flatten(1)


def _mlp(sizes: Sequence[int]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i, (n_in, n_out) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(nn.Linear(n_in, n_out))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class BehaviourAutoencoder:
    """One island's autoencoder, its input and latent normalisers, and its optimiser."""

    def __init__(self, config: AutoencoderConfig = AutoencoderConfig(), seed: int = 0,
                 obs_dim: int = OBS_DIM, act_dim: int = ACT_DIM, device: torch.device | str = "cpu"):
        self.config, self.obs_dim, self.act_dim = config, obs_dim, act_dim
        sizes = (config.n_windows * (obs_dim + act_dim), *config.hidden, config.latent_dim)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            self.encoder = _mlp(sizes).to(device)
            self.decoder = _mlp(sizes[::-1]).to(device)
        # Adam on one flat tensor: the per-tensor result, in one kernel per operation (moiim.flat_parameters).
        self._parameters = flatten_parameters(self.encoder, self.decoder)
        self.optimizer = torch.optim.Adam([self._parameters], lr=config.lr)
        # Normalisers, set by retrain: inputs (x - in_mean) / in_std, latent (z - z_mean) / z_std.
        n_in = sizes[0]
        self._stats = {"in_mean": torch.zeros(n_in, device=device), "in_std": torch.ones(n_in, device=device),
                       "z_mean": torch.zeros(config.latent_dim, device=device),
                       "z_std": torch.ones(config.latent_dim, device=device)}
        self.fitted = False

    @property
    def device(self) -> torch.device:
        return self._stats["in_mean"].device

    def summarize(self, next_obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """The fixed-size summaries ``(N, n_windows * (obs_dim + act_dim))`` of trajectories
        ``next_obs (N, T, obs_dim)``, ``actions (N, T, act_dim)``: what to keep per archived policy, since they do
        not depend on the network, and :meth:`encode_summaries` maps them into the current latent space."""
        if next_obs.ndim != 3 or next_obs.shape[2] != self.obs_dim or actions.ndim != 3 \
                or actions.shape[2] != self.act_dim:
            raise ValueError(f"BehaviourAutoencoder: next_obs {tuple(next_obs.shape)} and actions "
                             f"{tuple(actions.shape)}; expected (N, T, {self.obs_dim}) and (N, T, {self.act_dim})")
        as_float = {"device": self.device, "dtype": torch.float32}
        return summarize(next_obs.to(**as_float), actions.to(**as_float), self.config.n_windows)

    @torch.no_grad()
    def encode_summaries(self, summaries: torch.Tensor) -> torch.Tensor:
        """Behaviour descriptors ``(N, latent_dim)`` of summaries from :meth:`summarize`."""
        if not self.fitted:
            raise RuntimeError("BehaviourAutoencoder.encode before the first retrain: the latent space and its "
                               "normalisers are defined by retrain(buffer, steps)")
        n_in = self._stats["in_mean"].numel()
        if summaries.ndim != 2 or summaries.shape[1] != n_in:
            raise ValueError(f"BehaviourAutoencoder.encode_summaries: summaries have shape {tuple(summaries.shape)}; "
                             f"expected (N, {n_in})")
        x = (summaries.to(self.device, torch.float32) - self._stats["in_mean"]) / self._stats["in_std"]
        return (self.encoder(x) - self._stats["z_mean"]) / self._stats["z_std"]

    def encode(self, next_obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Behaviour descriptors ``(N, latent_dim)`` of trajectories ``next_obs (N, T, obs_dim)``,
        ``actions (N, T, act_dim)``."""
        return self.encode_summaries(self.summarize(next_obs, actions))

    @torch.no_grad()
    def _loss(self, x: torch.Tensor) -> float:
        return F.mse_loss(self.decoder(self.encoder(x)), x).item()

    def retrain(self, buffer: TrajectoryBuffer, steps: int, generator: torch.Generator) -> RetrainStats:
        """Alg. 4 line 2: refit the normalisers to the buffer's trajectories, take ``steps`` Adam steps on the
        reconstruction error, then refit the latent normaliser. The caller re-projects its archives next."""
        if isinstance(steps, bool) or not isinstance(steps, int) or steps < 0:
            raise ValueError(f"BehaviourAutoencoder.retrain: steps={steps!r} is invalid: expected an integer >= 0")
        if len(buffer) == 0:
            raise ValueError("BehaviourAutoencoder.retrain: the buffer is empty")
        stored = buffer.trajectories()
        raw = self.summarize(stored.next_obs, stored.actions)
        self._stats["in_mean"] = raw.mean(0)
        # Floored: an input that (nearly) never varies in the buffer, e.g. the sensors of a class absent from
        # every team so far, must not blow up the code of a later trajectory that does vary there.
        self._stats["in_std"] = raw.std(0, correction=0).clamp_min(MIN_INPUT_STD)
        x = (raw - self._stats["in_mean"]) / self._stats["in_std"]

        loss_before = self._loss(x)
        for _ in range(steps):
            idx = torch.randint(len(x), (self.config.batch_size,), generator=generator, device=generator.device)
            batch = x.index_select(0, idx.to(self.device))  # the rows x[idx], without advanced indexing's overhead
            loss = F.mse_loss(self.decoder(self.encoder(batch)), batch)
            zero_grad(self._parameters)
            loss.backward()
            self.optimizer.step()
        with torch.no_grad():
            z = self.encoder(x)
        self._stats["z_mean"] = z.mean(0)
        self._stats["z_std"] = z.std(0, correction=0).clamp_min(1e-6)
        self.fitted = True
        return RetrainStats(loss_before, self._loss(x))

    # -- checkpoints --------------------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        return {"encoder": self.encoder.state_dict(), "decoder": self.decoder.state_dict(),
                "optimizer": self.optimizer.state_dict(), "fitted": self.fitted,
                **{name: t.clone() for name, t in self._stats.items()}}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.encoder.load_state_dict(state["encoder"])
        self.decoder.load_state_dict(state["decoder"])
        self.optimizer.load_state_dict(state["optimizer"])
        for name in self._stats:
            self._stats[name] = state[name].to(self.device).clone()
        self.fitted = bool(state["fitted"])
