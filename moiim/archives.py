"""The two behaviour archives of an island (paper 3.2.1, 3.3; spec 3).

Both hold policy ids with a latent descriptor each (a point of the behaviour space the island's autoencoder
infers). The archives do not know how a policy is described: the caller passes ``describe(ids) -> (n, L)``,
built on its current encoder, whenever descriptors are needed. After each autoencoder retrain the caller
calls :meth:`reproject` with the new ``describe`` (alg. 4, line 2), so that every descriptor lives in the same,
current latent space.

* :class:`EliteArchive` ``A_i^E`` -- the high-fitness policies of class ``i`` *now* on the mainland, with the
  team fitnesses they earned, and the island's newest products (alg. 3 line 13, alg. 4 line 7). It is what the
  sampling strategies ``chi`` draw ES parents from and what migration draws new teams from. Its rules:

  - :meth:`EliteArchive.refresh` (alg. 3, line 13) *replaces* the content by the class-``i`` policies of the
    given elite teams. Each member keeps the ``Phi`` of every one of those teams it plays in (a policy can sit
    in several teams), and whether at least one of them is on the Pareto front. Policies that are no longer in
    an elite team leave the archive: ``A^E`` catalogues the policies "currently participating".
  - :meth:`EliteArchive.add` (alg. 4, line 7) appends the island's products (ES, DDPG). They have played in no
    team yet: no fitness, not on the front. An id already present is left as it is.

* :class:`NoveltyArchive` ``A_i^N`` -- every policy of class ``i`` that ever played on the mainland (and the
  island's products), append-only: an id is inserted once and never removed. NS-ES measures novelty against it
  (:meth:`NoveltyArchive.novelty`: mean Euclidean distance to the ``k`` nearest members, paper section 2).
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np
import torch

from mining_env.config import N_CLASSES
from moiim.novelty_es import knn_novelty
from moiim.teams import Teams

Describe = Callable[[np.ndarray], Any]
"""``describe(ids (n,) int64) -> (n, L)`` descriptors (numpy array or tensor) of the given policies."""


def _check_dim(latent_dim: int) -> int:
    if isinstance(latent_dim, bool) or not isinstance(latent_dim, (int, np.integer)) or latent_dim < 1:
        raise ValueError(f"latent_dim={latent_dim!r} is invalid: expected an integer >= 1")
    return int(latent_dim)


def _describe(describe: Describe, ids: np.ndarray, latent_dim: int) -> np.ndarray:
    """``describe(ids)`` as a finite float64 ``(n, L)`` array."""
    out = describe(ids)
    if isinstance(out, torch.Tensor):
        out = out.detach().cpu().numpy()
    out = np.asarray(out, dtype=np.float64)
    if out.shape != (len(ids), latent_dim):
        raise ValueError(f"describe returned shape {out.shape}; expected ({len(ids)}, {latent_dim})")
    if not np.all(np.isfinite(out)):
        raise ValueError("describe returned NaN or infinite descriptors")
    return out


def _ids(ids: Any) -> np.ndarray:
    ids = np.asarray(ids, dtype=np.int64).reshape(-1)
    if (ids < 0).any():
        raise ValueError(f"ids {ids[ids < 0].tolist()} are invalid: policy ids are >= 0")
    return ids


class EliteArchive:
    """``A_i^E`` of one class (see the module docstring for its rules).

    Besides ids and descriptors it keeps one record per (member, elite team it plays in): that team's ``Phi``
    and whether the team is on the Pareto front. A member sitting in two slots of one team plays in it once.
    """

    def __init__(self, cls: int, latent_dim: int):
        if isinstance(cls, bool) or not isinstance(cls, (int, np.integer)) or not 0 <= cls < N_CLASSES:
            raise ValueError(f"cls={cls!r} is invalid: expected a class in 0..{N_CLASSES - 1}")
        self.cls, self.latent_dim = int(cls), _check_dim(latent_dim)
        self._set(np.empty(0, np.int64), np.empty((0, self.latent_dim)), np.empty(0, np.int64),
                  np.empty((0, 2)), np.empty(0, bool))

    def _set(self, ids, descriptors, record_member, record_phi, record_front) -> None:
        self.ids, self.descriptors = ids, descriptors
        self._record_member, self._record_phi, self._record_front = record_member, record_phi, record_front

    def __len__(self) -> int:
        return len(self.ids)

    @property
    def n_teams(self) -> np.ndarray:
        """``(n,)`` number of teams each member plays in (0 for a fresh island product)."""
        return np.bincount(self._record_member, minlength=len(self)).astype(np.int64)

    @property
    def on_front(self) -> np.ndarray:
        """``(n,)`` whether a member plays in at least one Pareto-front team: ``A_PF`` of eq. 2."""
        front = np.zeros(len(self), dtype=bool)
        np.logical_or.at(front, self._record_member, self._record_front)
        return front

    def _team_mean(self, values: np.ndarray) -> np.ndarray:
        total = np.zeros((len(self), 2))
        np.add.at(total, self._record_member, values)
        with np.errstate(invalid="ignore", divide="ignore"):
            return total / np.where(self.n_teams > 0, self.n_teams, np.nan)[:, None]

    @property
    def mean_fitness(self) -> np.ndarray:
        """``(n, 2)``: ``(1/|T|) sum_t Phi(t)`` over the teams each member plays in (eq. 4); NaN for none."""
        return self._team_mean(self._record_phi)

    def mean_deviation(self, target: np.ndarray) -> np.ndarray:
        """``(n, 2)``: ``(1/|T|) sum_t |Phi(t) - Z|`` over the teams each member plays in (eq. 5); NaN for none."""
        return self._team_mean(np.abs(self._record_phi - np.asarray(target, dtype=np.float64)))

    def refresh(self, teams: Teams, phi: np.ndarray, on_front: np.ndarray, describe: Describe) -> None:
        """Alg. 3, line 13: the archive becomes the class-``cls`` policies of ``teams`` (the mainland's elites),
        given ``Phi`` ``(e, 2)`` and the Pareto-front flag ``(e,)`` of each of those teams."""
        phi = np.asarray(phi, dtype=np.float64)
        on_front = np.asarray(on_front, dtype=bool)
        if phi.shape != (len(teams), 2) or on_front.shape != (len(teams),):
            raise ValueError(f"phi {phi.shape} and on_front {on_front.shape} must be ({len(teams)}, 2) and "
                             f"({len(teams)},), one row per team")
        team, slot = np.nonzero(teams.classes == self.cls)
        records = np.unique(np.stack([teams.ids[team, slot], team], axis=1), axis=0).reshape(-1, 2)
        ids, member = np.unique(records[:, 0], return_inverse=True)
        self._set(ids, _describe(describe, ids, self.latent_dim), member.astype(np.int64),
                  phi[records[:, 1]], on_front[records[:, 1]])

    def add(self, ids: Any, describe: Describe) -> np.ndarray:
        """Alg. 4, line 7: append the island's products; returns the ids actually inserted (new ones, in order)."""
        new = _new_ids(_ids(ids), self.ids)
        if len(new):
            self.ids = np.concatenate([self.ids, new])
            self.descriptors = np.concatenate([self.descriptors, _describe(describe, new, self.latent_dim)])
        return new

    def reproject(self, describe: Describe) -> None:
        """Alg. 4, line 2: describe every member again in the retrained latent space."""
        self.descriptors = _describe(describe, self.ids, self.latent_dim)

    def state_dict(self) -> dict[str, Any]:
        arrays = {"ids": self.ids, "descriptors": self.descriptors, "record_member": self._record_member,
                  "record_phi": self._record_phi, "record_front": self._record_front}
        return {"cls": self.cls, "latent_dim": self.latent_dim,
                **{k: torch.from_numpy(np.array(v)) for k, v in arrays.items()}}

    @classmethod
    def from_state_dict(cls, state: dict[str, Any]) -> "EliteArchive":
        archive = cls(state["cls"], state["latent_dim"])
        archive._set(*(state[k].numpy().copy() for k in ("ids", "descriptors", "record_member", "record_phi",
                                                         "record_front")))
        return archive


def _new_ids(ids: np.ndarray, present: np.ndarray) -> np.ndarray:
    """``ids`` not in ``present``, first occurrences only, in their given order."""
    first = np.sort(np.unique(ids, return_index=True)[1])
    ids = ids[first]
    return ids[~np.isin(ids, present)]


class NoveltyArchive:
    """``A_i^N`` of one class: append-only ids and descriptors, with a k-nearest-neighbour novelty query."""

    def __init__(self, latent_dim: int):
        self.latent_dim = _check_dim(latent_dim)
        self._ids = np.empty(64, dtype=np.int64)  # capacity doubles as members arrive
        self._descriptors = np.empty((64, self.latent_dim))
        self._n = 0

    def __len__(self) -> int:
        return self._n

    def __contains__(self, pid: int) -> bool:
        return bool(np.any(self.ids == int(pid)))

    @property
    def ids(self) -> np.ndarray:
        return self._ids[:self._n]

    @property
    def descriptors(self) -> np.ndarray:
        return self._descriptors[:self._n]

    def add(self, ids: Any, describe: Describe) -> np.ndarray:
        """Insert the ids not yet in the archive (first occurrences, in order); returns them."""
        new = _new_ids(_ids(ids), self.ids)
        if len(new) == 0:
            return new
        end = self._n + len(new)
        if end > len(self._ids):
            capacity = max(end, 2 * len(self._ids))
            self._ids = np.resize(self._ids, capacity)
            self._descriptors = np.resize(self._descriptors, (capacity, self.latent_dim))
        self._ids[self._n:end] = new
        self._descriptors[self._n:end] = _describe(describe, new, self.latent_dim)
        self._n = end
        return new

    def reproject(self, describe: Describe) -> None:
        """Alg. 4, line 2: describe every member again in the retrained latent space."""
        self._descriptors[:self._n] = _describe(describe, self.ids, self.latent_dim)

    def descriptors_without(self, pid: int) -> np.ndarray:
        """Every member's descriptor but ``pid``'s: what a member's own novelty is measured against."""
        return self.descriptors[self.ids != int(pid)]

    def novelty(self, descriptors: Any, k: int = 10) -> np.ndarray:
        """``eta`` of each query row ``(q, L)``: the mean Euclidean distance to its ``k`` nearest members (paper
        section 2), or to all members when the archive holds fewer than ``k`` (``moiim.novelty_es.knn_novelty``,
        the function NS-ES uses). Raises on an empty archive."""
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
            raise ValueError(f"k={k!r} is invalid: expected an integer >= 1")
        queries = torch.as_tensor(descriptors, dtype=torch.float64)
        return knn_novelty(queries, torch.from_numpy(self.descriptors), int(k)).numpy()

    def state_dict(self) -> dict[str, Any]:
        return {"latent_dim": self.latent_dim, "ids": torch.from_numpy(self.ids.copy()),
                "descriptors": torch.from_numpy(self.descriptors.copy())}

    @classmethod
    def from_state_dict(cls, state: dict[str, Any]) -> "NoveltyArchive":
        archive = cls(state["latent_dim"])
        ids = state["ids"].numpy()
        descriptors = state["descriptors"].numpy()
        archive.add(ids, lambda _: descriptors)
        return archive
