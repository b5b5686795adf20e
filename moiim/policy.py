"""Actors: one MLP per agent, as a torch module, as a flat parameter vector, and stacked for batched inference.

An actor maps the 20 sensor values to the 3 actions: ``20 -> 64 -> 64 -> 64 -> 3``, ReLU, tanh output (spec 2).
The evolutionary operators work on flat vectors, gradient learners on modules, and rollouts on a
:class:`PolicyStack`, where ``P`` actors' weights are stacked so that one batched matrix product per layer runs
all of them (:class:`GroupedPolicyStack` when actors repeat across rows: each once, its rows in one product). The
three views convert losslessly:

    vec = actor_to_vector(actor)            # (D,)
    stack = PolicyStack.from_vectors(vecs)  # rows in the order of vecs
    stack.vectors()[i] == vecs[i] exactly; stack(obs)[i] equals actor i's output to float rounding
    (a batched product sums in another order than nn.Linear).

The flat layout is ``torch.nn.utils.parameters_to_vector`` order: each layer's weight ``(out, in)``, row-major,
then its bias.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import torch
from torch import nn

from mining_env.config import ACT_DIM, OBS_DIM

HIDDEN_SIZES: tuple[int, ...] = (64, 64, 64)


def layer_sizes(hidden: Sequence[int] = HIDDEN_SIZES) -> tuple[int, ...]:
    return (OBS_DIM, *hidden, ACT_DIM)


def n_parameters(hidden: Sequence[int] = HIDDEN_SIZES) -> int:
    """``D``, the length of an actor's flat vector."""
    sizes = layer_sizes(hidden)
    return sum(i * o + o for i, o in zip(sizes[:-1], sizes[1:]))


def layer_rms(vectors: torch.Tensor, hidden: Sequence[int] = HIDDEN_SIZES, floor: float = 1e-8) -> torch.Tensor:
    """``(..., D)``: each coordinate of flat ``vectors`` replaced by the root mean square of its layer (the
    layer's weights and bias together), floored at ``floor``: the scale of a weight in its own layer."""
    sizes = layer_sizes(hidden)
    counts = [i * o + o for i, o in zip(sizes[:-1], sizes[1:])]
    rms = [part.pow(2).mean(-1, keepdim=True).sqrt().clamp(min=floor).expand(part.shape)
           for part in vectors.split(counts, dim=-1)]
    return torch.cat(rms, dim=-1)


class Actor(nn.Module):
    """``obs (..., 20) -> action (..., 3)`` in ``[-1, 1]``."""

    def __init__(self, hidden: Sequence[int] = HIDDEN_SIZES):
        super().__init__()
        sizes = layer_sizes(hidden)
        layers: list[nn.Module] = []
        for i, (n_in, n_out) in enumerate(zip(sizes[:-1], sizes[1:])):
            layers.append(nn.Linear(n_in, n_out))
            layers.append(nn.ReLU() if i < len(sizes) - 2 else nn.Tanh())
        self.net = nn.Sequential(*layers)
        self.hidden = tuple(hidden)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(obs)


def actor_to_vector(actor: Actor) -> torch.Tensor:
    """The actor's parameters as one detached ``(D,)`` vector (a copy)."""
    return nn.utils.parameters_to_vector(actor.parameters()).detach().clone()


def vector_to_actor(vector: torch.Tensor, hidden: Sequence[int] = HIDDEN_SIZES) -> Actor:
    """A new actor whose parameters are ``vector``."""
    vector = torch.as_tensor(vector)
    if vector.shape != (n_parameters(hidden),):
        raise ValueError(f"vector has shape {tuple(vector.shape)}; an actor with hidden sizes {tuple(hidden)} "
                         f"has {n_parameters(hidden)} parameters")
    with torch.random.fork_rng(devices=[]):  # the init is overwritten at once: leave the global RNG alone
        actor = Actor(hidden).to(vector.dtype)
    nn.utils.vector_to_parameters(vector.detach().clone(), actor.parameters())
    return actor


def random_vectors(n: int, generator: torch.Generator, hidden: Sequence[int] = HIDDEN_SIZES,
                   dtype: torch.dtype = torch.float32, scale: float = 1.0) -> torch.Tensor:
    """``(n, D)`` flat vectors of freshly initialised actors (PyTorch's default ``nn.Linear`` init), drawn
    from ``generator`` so that a seed fixes them.

    ``scale`` multiplies every weight and bias bound (``1.0``, the default, is PyTorch's init exactly). The default
    init gives actors whose actions are small and almost constant over an episode; ``scale > 1`` gives random
    actors that move and work decisively (``moiim.config.TrainConfig.init_scale``)."""
    if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not 0 < scale < float("inf"):
        raise ValueError(f"scale={scale!r} is invalid: expected a finite number > 0")
    sizes = layer_sizes(hidden)
    parts = []
    for n_in, n_out in zip(sizes[:-1], sizes[1:]):
        bound = scale / n_in ** 0.5  # kaiming_uniform(a=sqrt(5)) and the bias init both reduce to 1 / sqrt(n_in)
        w = (torch.rand(n, n_out * n_in, generator=generator, dtype=dtype) * 2 - 1) * bound
        b = (torch.rand(n, n_out, generator=generator, dtype=dtype) * 2 - 1) * bound
        parts += [w, b]
    return torch.cat(parts, dim=1)


class PolicyStack:
    """``P`` actors' weights stacked for batched inference.

    ``weights[l]`` is ``(P, in_l, out_l)`` (transposed from ``nn.Linear`` so that ``x @ W`` is one ``bmm``),
    ``biases[l]`` is ``(P, 1, out_l)``.
    """

    def __init__(self, weights: list[torch.Tensor], biases: list[torch.Tensor], hidden: Sequence[int]):
        self.weights, self.biases, self.hidden = weights, biases, tuple(hidden)

    @classmethod
    def from_vectors(cls, vectors: torch.Tensor, hidden: Sequence[int] = HIDDEN_SIZES) -> "PolicyStack":
        vectors = torch.as_tensor(vectors)
        d = n_parameters(hidden)
        if vectors.ndim != 2 or vectors.shape[1] != d:
            raise ValueError(f"vectors has shape {tuple(vectors.shape)}; expected (P, {d}) for hidden sizes "
                             f"{tuple(hidden)}")
        p, sizes, offset = vectors.shape[0], layer_sizes(hidden), 0
        weights, biases = [], []
        for n_in, n_out in zip(sizes[:-1], sizes[1:]):
            w = vectors[:, offset:offset + n_in * n_out].reshape(p, n_out, n_in)
            offset += n_in * n_out
            b = vectors[:, offset:offset + n_out].reshape(p, 1, n_out)
            offset += n_out
            weights.append(w.transpose(1, 2).contiguous())
            biases.append(b.contiguous())
        return cls(weights, biases, hidden)

    @classmethod
    def from_actors(cls, actors: Sequence[Actor]) -> "PolicyStack":
        hidden = actors[0].hidden
        return cls.from_vectors(torch.stack([actor_to_vector(a) for a in actors]), hidden)

    def __len__(self) -> int:
        return self.weights[0].shape[0]

    def vectors(self) -> torch.Tensor:
        """``(P, D)`` flat vectors, the inverse of :meth:`from_vectors`."""
        p = len(self)
        parts = []
        for w, b in zip(self.weights, self.biases):
            parts += [w.transpose(1, 2).reshape(p, -1), b.reshape(p, -1)]
        return torch.cat(parts, dim=1)

    def actor(self, i: int) -> Actor:
        """Row ``i`` as a module."""
        return vector_to_actor(self.vectors()[i], self.hidden)

    @torch.no_grad()
    def __call__(self, obs: torch.Tensor) -> torch.Tensor:
        """``obs (P, N, 20) -> actions (P, N, 3)``: row ``p`` of the stack acts on ``obs[p]``."""
        x = obs
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            x = torch.baddbmm(b, x, w)
            x = x.relu_() if i < last else x.tanh_()  # in place: x is this layer's fresh output
        return x

    def act_teams(self, obs: torch.Tensor) -> torch.Tensor:
        """``obs (B, S, 20) -> actions (B, S, 3)`` for ``B`` teams of ``S`` agents, each agent its own row.

        Rows are team-major: row ``b * S + j`` is agent ``j`` of team ``b``. This is the policy of a batched
        rollout: ``mining_env.engine.rollout(engine, stack.act_teams)``. ``obs`` is cast to the weights' dtype.
        """
        b, s = obs.shape[0], obs.shape[1]
        if obs.ndim != 3 or b * s != len(self):
            raise ValueError(f"obs has shape {tuple(obs.shape)}; expected (teams, agents, {OBS_DIM}) with "
                             f"teams * agents = {len(self)} rows of this stack")
        x = obs.reshape(b * s, 1, obs.shape[2]).to(self.weights[0].dtype)
        return self(x).reshape(b, s, -1)


def distinct_rows(vectors: torch.Tensor, segments: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Group the equal rows of ``vectors (P, D)``: ``inverse (P,)``, the group of each row, and ``first (U,)``, the
    first row of each group, groups in the order of their first rows. With ``segments (P,)``, rows of different
    segments never share a group.

    Rows are keyed by a hash of the bits of 64 evenly spaced coordinates and each row is then compared with the
    first row of its key, bit for bit; a row that differs (a collision) gets a group of its own."""
    p, d = vectors.shape
    segments = np.zeros(p, dtype=np.int64) if segments is None else np.asarray(segments, dtype=np.int64)
    columns = torch.from_numpy(np.unique(np.linspace(0, d - 1, min(d, 64)).astype(np.int64)))
    bits = vectors[:, columns.to(vectors.device)].cpu().numpy().view(np.uint32).astype(np.uint64)
    powers = np.uint64(1_000_003) ** np.arange(1, bits.shape[1] + 1, dtype=np.uint64)  # wraps mod 2^64
    keys = segments.astype(np.uint64) + (bits * powers).sum(axis=1)
    _, first_of_key, key_of_row = np.unique(keys, return_index=True, return_inverse=True)
    leader = first_of_key[key_of_row.reshape(-1)]  # return_index: each key's first row
    for row in np.flatnonzero(leader != np.arange(p)):
        if not torch.equal(vectors[row], vectors[leader[row]]):
            leader[row] = row
    first, inverse = np.unique(leader, return_inverse=True)
    return inverse.reshape(-1), first


class GroupedPolicyStack:
    """The policy of ``P`` rows of actors in which actors repeat (a class's shared policy, the unchanged slots of
    the ES teams): each distinct actor's weights are stored once and all its rows go through them in one product.

    Actors are bucketed by their number of rows, rounded up to a power of two (the bucket's rows padded), and each
    bucket is one :class:`PolicyStack` product per layer, ``(U_b, m_b, 20) -> (U_b, m_b, 3)``. Why: a step's cost
    is the weights read per row, so ``P`` rows of ``U`` distinct actors cost about ``U`` rows. A row's actions
    depend on its actor, its observation and its bucket's ``m_b`` (a product of several rows may sum in another
    order than one of one row; with this machine's MKL, for more than two), so they are fixed by the batch and its
    ``segments`` (:func:`distinct_rows`): rows of different segments never share an actor, so a segment's actions
    do not depend on the other segments of the batch.
    """

    def __init__(self, vectors: torch.Tensor, hidden: Sequence[int] = HIDDEN_SIZES,
                 segments: np.ndarray | None = None):
        vectors = torch.as_tensor(vectors)
        inverse, first = distinct_rows(vectors, segments)
        self.n_rows, self.n_actors = len(inverse), len(first)
        counts = np.bincount(inverse, minlength=len(first))
        width = 2 ** np.ceil(np.log2(counts)).astype(np.int64)  # the bucket of each actor
        rows_by_actor = np.split(np.argsort(inverse, kind="stable"), np.cumsum(counts)[:-1])
        self._buckets: list[tuple[PolicyStack, torch.Tensor]] = []
        for m in np.unique(width):
            actors = np.flatnonzero(width == m)
            rows = np.full((len(actors), m), self.n_rows, dtype=np.int64)  # row n_rows: padding
            for i, actor in enumerate(actors):
                rows[i, :counts[actor]] = rows_by_actor[actor]
            stack = PolicyStack.from_vectors(vectors[torch.from_numpy(first[actors]).to(vectors.device)], hidden)
            self._buckets.append((stack, torch.from_numpy(rows).to(vectors.device)))
        self.dtype = vectors.dtype

    @torch.no_grad()
    def act_teams(self, obs: torch.Tensor) -> torch.Tensor:
        """``obs (B, S, 20) -> actions (B, S, 3)``, rows team-major as :meth:`PolicyStack.act_teams`."""
        b, s = obs.shape[0], obs.shape[1]
        if obs.ndim != 3 or b * s != self.n_rows:
            raise ValueError(f"obs has shape {tuple(obs.shape)}; expected (teams, agents, {OBS_DIM}) with "
                             f"teams * agents = {self.n_rows} rows of this stack")
        if self.n_actors == self.n_rows:  # no actor repeats: the rows are the one bucket's, in order
            return self._buckets[0][0].act_teams(obs)
        x = obs.reshape(b * s, -1).to(self.dtype)
        x = torch.cat([x, x.new_zeros(1, x.shape[1])])
        actions = x.new_empty(b * s + 1, ACT_DIM)
        for stack, rows in self._buckets:
            actions[rows.flatten()] = stack(x[rows]).flatten(0, 1)  # the padding rows all land on the last row
        return actions[:-1].reshape(b, s, ACT_DIM)
