"""The policy registry: every policy of a run, its weights, and where it came from.

Each policy gets an integer id (0, 1, 2, ... in the order of registration) and a record: its class, how it was
made, the generation it was born in, and its parents' ids. The lineage (one row per policy) is what the paper's
phylogenetic tree (fig. 6) is drawn from: an edge ``parent -> child`` for every parent of every policy.

How a policy is made (``origin``) and how many parents it has:

==========================  ======  ==========================================================================
origin                      parents
==========================  ======  ==========================================================================
``init``                    0       a freshly initialised actor (alg. 2, line 2)
``crossover``               2       one-point crossover on the mainland (alg. 3, line 9): (own policy, elite's)
``mutation``                1       Gaussian mutation on the mainland (alg. 3, line 10) of the policy perturbed
``crossover+mutation``      2       both: the crossover child was mutated before it ever played
``es``                      1       the island's NS-ES result, from the policy the strategy ``chi`` drew
``ddpg``                    0 or 1  the island's DDPG actor (its previous snapshot as parent, if any)
``mutation+ppo``            1       an island's mutated policy improved by PPO (MO-AIM's islands, spec 4.2)
==========================  ======  ==========================================================================

The registry also keeps, per policy, the number of mainland teams it played in and the sum of the ``Phi`` it
was given for them (:meth:`~PolicyRegistry.record_evaluations`; ``moiim.train`` passes normalised ``Phi``, so the
lineage's ``mean_phi_0/1`` are normalised): fig. 6 colours each node by the mean fitness of its teams.

The flat weight vectors (``moiim.policy`` layout) live in one growing ``(capacity, D)`` tensor. A policy that
nothing refers to any more can be :meth:`~PolicyRegistry.release`\\ d: its row is reused by later policies and
its lineage record is kept.
"""

from __future__ import annotations

import os
from typing import Any, Sequence

import numpy as np
import pandas as pd
import torch

from mining_env.config import CLASS_NAMES, N_CLASSES
from moiim.run.storage import write_csv_atomic
from moiim.teams import Teams

ORIGINS: tuple[str, ...] = ("init", "crossover", "mutation", "crossover+mutation", "es", "ddpg", "mutation+ppo")
ISLAND_ORIGINS: tuple[str, ...] = ("es", "ddpg", "mutation+ppo")
"""The origins of the policies islands make (MOI-IM's alg. 4, line 7; MO-AIM's islands)."""
PARENT_COUNTS: dict[str, tuple[int, ...]] = {
    "init": (0,), "crossover": (2,), "mutation": (1,), "crossover+mutation": (2,), "es": (1,), "ddpg": (0, 1),
    "mutation+ppo": (1,),
}
"""Allowed numbers of parents per origin."""

_NO_ROW = -1


class PolicyRegistry:
    """All policies of a run: weights by id, and each policy's class, origin, generation and parents."""

    def __init__(self, dim: int, dtype: torch.dtype = torch.float32, capacity: int = 256):
        if isinstance(dim, bool) or not isinstance(dim, (int, np.integer)) or dim < 1:
            raise ValueError(f"PolicyRegistry.dim={dim!r} is invalid: expected the flat vector length, >= 1")
        if not (isinstance(dtype, torch.dtype) and dtype.is_floating_point):
            raise ValueError(f"PolicyRegistry.dtype={dtype!r} is invalid: expected a floating torch dtype")
        self.dim, self.dtype = int(dim), dtype
        self._storage = torch.zeros(max(int(capacity), 1), self.dim, dtype=dtype)
        self._n_rows = 0          # rows of _storage ever handed out
        self._free_rows: list[int] = []
        self._row: list[int] = []  # per id: its row in _storage, or _NO_ROW once released
        self._class: list[int] = []
        self._origin: list[int] = []
        self._generation: list[int] = []
        self._parents: list[tuple[int, ...]] = []
        self._n_teams: list[int] = []
        self._phi_sum: list[tuple[float, float]] = []
        self._island_lineage: list[bool] = []  # derived from origins and parents, extended on demand
        self._held: set[int] = set()  # ids that still have their weights (derived from _row)

    def __len__(self) -> int:
        """Number of policies ever registered (released ones included)."""
        return len(self._row)

    # -- registering -------------------------------------------------------------------------------------------
    def add(self, vectors: torch.Tensor, classes: int | Sequence[int], origin: str | Sequence[str], generation: int,
            parents: Sequence[Sequence[int]] | None = None) -> np.ndarray:
        """Register ``n`` new policies and return their ids (consecutive, ascending).

        ``vectors`` is ``(n, D)`` (or ``(D,)`` for one policy); ``classes`` and ``origin`` one for all or one per
        policy; ``parents`` one id sequence per policy (``None``: no parents, only valid for ``init`` and ``ddpg``).
        The checks run once for the batch, so registering a generation's children together is cheaper than one by
        one.
        """
        vectors = torch.as_tensor(vectors)
        if vectors.ndim == 1:
            vectors = vectors.unsqueeze(0)
        n = vectors.shape[0]
        if vectors.ndim != 2 or vectors.shape[1] != self.dim:
            raise ValueError(f"vectors has shape {tuple(vectors.shape)}; expected (n, {self.dim})")
        if not torch.isfinite(vectors).all():
            raise ValueError("vectors holds NaN or infinite weights")
        origins = [origin] * n if isinstance(origin, str) else list(origin)
        if len(origins) != n:
            raise ValueError(f"origin has {len(origins)} entries; expected {n}, one per policy")
        for o in set(origins):
            if o not in ORIGINS:
                raise ValueError(f"origin={o!r} is invalid: expected one of {ORIGINS}")
        if isinstance(generation, bool) or not isinstance(generation, (int, np.integer)) or generation < 0:
            raise ValueError(f"generation={generation!r} is invalid: expected an integer >= 0")
        classes = np.broadcast_to(np.asarray(classes, dtype=np.int64), (n,))
        if ((classes < 0) | (classes >= N_CLASSES)).any():
            raise ValueError(f"classes={classes.tolist()} is invalid: expected classes in 0..{N_CLASSES - 1}")
        parent_lists = [()] * n if parents is None else [tuple(int(p) for p in ps) for ps in parents]
        if len(parent_lists) != n:
            raise ValueError(f"parents has {len(parent_lists)} entries; expected {n}, one per policy")
        for ps, o in zip(parent_lists, origins):
            if len(ps) not in PARENT_COUNTS[o]:
                raise ValueError(f"parents={ps} is invalid for origin {o!r}: expected "
                                 f"{' or '.join(map(str, PARENT_COUNTS[o]))} parent id(s)")
            if any(p < 0 or p >= len(self) for p in ps):
                raise ValueError(f"parents={ps} is invalid: ids must be registered, 0..{len(self) - 1}")

        first = len(self)
        rows = [self._take_row() for _ in range(n)]
        self._storage[torch.tensor(rows, dtype=torch.int64)] = vectors.to(self.dtype)
        self._row += rows
        self._class += classes.tolist()
        self._origin += [ORIGINS.index(o) for o in origins]
        self._generation += [int(generation)] * n
        self._parents += parent_lists
        self._n_teams += [0] * n
        self._phi_sum += [(0.0, 0.0)] * n
        self._held.update(range(first, first + n))
        return np.arange(first, first + n, dtype=np.int64)

    def _take_row(self) -> int:
        if self._free_rows:
            return self._free_rows.pop()
        if self._n_rows == self._storage.shape[0]:
            grown = torch.zeros(2 * self._n_rows, self.dim, dtype=self.dtype)
            grown[:self._n_rows] = self._storage
            self._storage = grown
        self._n_rows += 1
        return self._n_rows - 1

    def release(self, ids: Sequence[int]) -> None:
        """Free the weights of ``ids`` (their rows are reused); their lineage records stay."""
        for i in self._checked_ids(ids):
            row = self._row[i]
            if row == _NO_ROW:
                raise ValueError(f"policy {i} was already released")
            self._row[i] = _NO_ROW
            self._free_rows.append(row)
            self._held.discard(int(i))

    def release_all_except(self, live: set[int]) -> None:
        """Free the weights of every policy that still has them and is not in ``live`` (in id order)."""
        self.release(sorted(self._held - live))

    def record_evaluations(self, teams: Teams, phi: np.ndarray) -> None:
        """Count one evaluated team, and add its ``Phi`` ``(M, 2)``, for every distinct policy in it."""
        phi = np.asarray(phi, dtype=np.float64)
        if phi.shape != (len(teams), 2) or not np.all(np.isfinite(phi)):
            raise ValueError(f"phi has shape {phi.shape}; expected finite ({len(teams)}, 2), one row per team")
        self._checked_ids(teams.ids)
        for team_ids, (a, b) in zip(teams.ids, phi):
            for i in np.unique(team_ids).tolist():
                self._n_teams[i] += 1
                self._phi_sum[i] = (self._phi_sum[i][0] + a, self._phi_sum[i][1] + b)

    # -- reading -----------------------------------------------------------------------------------------------
    def _checked_ids(self, ids: Sequence[int] | np.ndarray | int) -> np.ndarray:
        ids = np.asarray(ids, dtype=np.int64).reshape(-1)
        bad = ids[(ids < 0) | (ids >= len(self))]
        if bad.size:
            raise ValueError(f"ids {bad.tolist()} are not registered (0..{len(self) - 1})")
        return ids

    def vectors(self, ids: Sequence[int] | np.ndarray) -> torch.Tensor:
        """``(n, D)`` copies of the weights of ``ids``, in that order."""
        ids = self._checked_ids(ids)
        rows = np.array([self._row[i] for i in ids], dtype=np.int64)
        if (rows == _NO_ROW).any():
            raise ValueError(f"policies {ids[rows == _NO_ROW].tolist()} were released; their weights are gone")
        return self._storage.index_select(0, torch.from_numpy(rows))  # a copy; plain [] indexing is O(capacity)

    def has_weights(self, ids: Sequence[int] | np.ndarray) -> np.ndarray:
        """Whether each of ``ids`` still holds its weights (not released)."""
        return np.array([self._row[i] != _NO_ROW for i in self._checked_ids(ids)], dtype=bool)

    def classes(self, ids: Sequence[int] | np.ndarray) -> np.ndarray:
        return np.array([self._class[i] for i in self._checked_ids(ids)], dtype=np.int64)

    def origin(self, pid: int) -> str:
        return ORIGINS[self._origin[int(self._checked_ids(pid)[0])]]

    def generation(self, pid: int) -> int:
        return self._generation[int(self._checked_ids(pid)[0])]

    def parents(self, pid: int) -> tuple[int, ...]:
        return self._parents[int(self._checked_ids(pid)[0])]

    # -- lineage -----------------------------------------------------------------------------------------------
    def n_teams(self, ids: Sequence[int] | np.ndarray) -> np.ndarray:
        """Number of evaluated teams each of ``ids`` played in (0: it never played on the mainland)."""
        return np.array([self._n_teams[i] for i in self._checked_ids(ids)], dtype=np.int64)

    def lineage(self) -> pd.DataFrame:
        """One row per policy: ``id, class, class_name, origin, generation, parents`` (parent ids joined by
        ``";"``, empty for none), ``n_teams`` and ``mean_phi_0, mean_phi_1`` over those teams (empty if none)."""
        n = np.array(self._n_teams, dtype=np.float64)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean_phi = np.array(self._phi_sum, dtype=np.float64).reshape(-1, 2) / np.where(n > 0, n, np.nan)[:, None]
        return pd.DataFrame({
            "id": np.arange(len(self), dtype=np.int64),
            "class": np.array(self._class, dtype=np.int64),
            "class_name": [CLASS_NAMES[c] for c in self._class],
            "origin": [ORIGINS[o] for o in self._origin],
            "generation": np.array(self._generation, dtype=np.int64),
            "parents": [";".join(map(str, ps)) for ps in self._parents],
            "n_teams": np.array(self._n_teams, dtype=np.int64),
            "mean_phi_0": mean_phi[:, 0],
            "mean_phi_1": mean_phi[:, 1],
        })

    def write_lineage(self, path: str | os.PathLike) -> None:
        """Write :meth:`lineage` as CSV, atomically."""
        write_csv_atomic(path, self.lineage())

    def origins(self, ids: Sequence[int] | np.ndarray) -> np.ndarray:
        """The origin of each of ``ids``, as strings."""
        return np.array([ORIGINS[self._origin[i]] for i in self._checked_ids(ids)])

    def island_lineage(self, ids: Sequence[int] | np.ndarray) -> np.ndarray:
        """Whether each of ``ids`` was made on an island (``es``, ``ddpg``) or descends from a policy that was."""
        # Parents are registered before their children, so one pass in id order settles every new policy.
        for i in range(len(self._island_lineage), len(self)):
            self._island_lineage.append(ORIGINS[self._origin[i]] in ISLAND_ORIGINS
                                        or any(self._island_lineage[p] for p in self._parents[i]))
        return np.array([self._island_lineage[i] for i in self._checked_ids(ids)], dtype=bool)

    def edges(self) -> np.ndarray:
        """``(E, 2)`` ``(parent, child)`` pairs, by child id then parent order: the lineage tree's edges."""
        pairs = [(p, child) for child, ps in enumerate(self._parents) for p in ps]
        return np.array(pairs, dtype=np.int64).reshape(-1, 2)

    # -- checkpoints -------------------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """Tensors and numbers only, for ``torch.save`` / ``torch.load(weights_only=True)``."""
        counts = [len(ps) for ps in self._parents]
        return {
            "dim": self.dim,
            "dtype": str(self.dtype).removeprefix("torch."),
            "storage": self._storage[:self._n_rows].clone(),
            "free_rows": torch.tensor(self._free_rows, dtype=torch.int64),
            "row": torch.tensor(self._row, dtype=torch.int64),
            "class": torch.tensor(self._class, dtype=torch.int64),
            "origin": torch.tensor(self._origin, dtype=torch.int64),
            "generation": torch.tensor(self._generation, dtype=torch.int64),
            "parent_counts": torch.tensor(counts, dtype=torch.int64),
            "parents_flat": torch.tensor([p for ps in self._parents for p in ps], dtype=torch.int64),
            "n_teams": torch.tensor(self._n_teams, dtype=torch.int64),
            "phi_sum": torch.tensor(self._phi_sum, dtype=torch.float64).reshape(-1, 2),
        }

    @classmethod
    def from_state_dict(cls, state: dict[str, Any]) -> "PolicyRegistry":
        storage = state["storage"]
        registry = cls(int(state["dim"]), getattr(torch, state["dtype"]), capacity=max(storage.shape[0], 1))
        registry._storage[:storage.shape[0]] = storage
        registry._n_rows = storage.shape[0]
        registry._free_rows = state["free_rows"].tolist()
        registry._row = state["row"].tolist()
        registry._held = {i for i, row in enumerate(registry._row) if row != _NO_ROW}
        registry._class = state["class"].tolist()
        registry._origin = state["origin"].tolist()
        registry._generation = state["generation"].tolist()
        flat, ends = state["parents_flat"].tolist(), np.cumsum(state["parent_counts"].tolist()).tolist()
        registry._parents = [tuple(flat[a:b]) for a, b in zip([0] + ends[:-1], ends)]
        registry._n_teams = state["n_teams"].tolist()
        registry._phi_sum = [tuple(row) for row in state["phi_sum"].tolist()]
        return registry
