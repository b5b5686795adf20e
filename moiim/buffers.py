"""Per-class cyclic replay buffer of whole per-agent trajectories (paper alg. 2 line 4, alg. 3 line 3, 4.2.2).

Every transition ``(s_t, a_t, s_{t+1}, u_t)`` that a policy of class ``i`` makes on the mainland goes to island
``i``'s buffer ``R_i``. The paper calls a stored item a *trajectory* ("a vector of state transitions", 4.2.2), and
its two readers want different views of the same data, so the buffer keeps whole trajectories:

* the autoencoder (alg. 4 line 2) reads trajectories: :meth:`TrajectoryBuffer.trajectories`;
* DDPG (alg. 4 line 6) reads uniform minibatches of single transitions: :meth:`TrajectoryBuffer.draw` draws
  their indices, :meth:`TrajectoryBuffer.transitions` reads them, each with the flag ``last`` that marks
  ``t = T - 1``, the step after which the episode was truncated. The two are apart so that indices can be drawn
  before the trajectories they read are added (``moiim.island``: a generation's draws come first).

Storage is preallocated, fixed-size tensors of ``capacity`` trajectories of ``horizon`` steps; once full, the
oldest trajectory is overwritten (cyclic). Every episode of the env lasts exactly ``T = max_steps`` steps
(truncation, never termination), so trajectories need no padding.

Random draws use a ``torch.Generator`` passed by the caller (on the CPU; indices are moved to the buffer's
device), so a seed fixes every minibatch and the buffer itself holds no random state.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import torch

from mining_env.config import ACT_DIM, OBS_DIM


class Transitions(NamedTuple):
    """A minibatch of ``n`` transitions: ``obs (n, 20)``, ``actions (n, 3)``, ``next_obs (n, 20)``,
    ``utility (n,)``, ``last (n,)`` bool (``t = T - 1``)."""

    obs: torch.Tensor
    actions: torch.Tensor
    next_obs: torch.Tensor
    utility: torch.Tensor
    last: torch.Tensor


class Trajectories(NamedTuple):
    """``n`` whole trajectories: ``obs (n, T, 20)``, ``actions (n, T, 3)``, ``next_obs (n, T, 20)``,
    ``utility (n, T)``."""

    obs: torch.Tensor
    actions: torch.Tensor
    next_obs: torch.Tensor
    utility: torch.Tensor


_FIELDS = Trajectories._fields


def _positive_int(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"TrajectoryBuffer.{name}={value!r} is invalid: expected an integer >= 1")
    return value


class TrajectoryBuffer:
    """A cyclic buffer of at most ``capacity`` trajectories of ``horizon`` steps of one agent class.

    ``len(buffer)`` is the number of trajectories held; :attr:`n_transitions` is ``len(buffer) * horizon``.
    """

    def __init__(self, capacity: int, horizon: int, obs_dim: int = OBS_DIM, act_dim: int = ACT_DIM,
                 dtype: torch.dtype = torch.float32, device: torch.device | str = "cpu"):
        self.capacity = _positive_int("capacity", capacity)
        self.horizon = _positive_int("horizon", horizon)
        self.obs_dim = _positive_int("obs_dim", obs_dim)
        self.act_dim = _positive_int("act_dim", act_dim)
        if not dtype.is_floating_point:
            raise ValueError(f"TrajectoryBuffer.dtype={dtype} is invalid: expected a floating-point dtype")
        shapes = {"obs": (obs_dim,), "actions": (act_dim,), "next_obs": (obs_dim,), "utility": ()}
        self._data = {name: torch.zeros(capacity, horizon, *shape, dtype=dtype, device=device)
                      for name, shape in shapes.items()}
        self._next = 0  # slot the next trajectory is written to
        self._size = 0

    @property
    def device(self) -> torch.device:
        return self._data["obs"].device

    def __len__(self) -> int:
        return self._size

    @property
    def n_transitions(self) -> int:
        return self._size * self.horizon

    # -- writing ------------------------------------------------------------------------------------------------
    def add(self, obs: torch.Tensor, actions: torch.Tensor, next_obs: torch.Tensor,
            utility: torch.Tensor) -> None:
        """Append ``n`` trajectories, ``obs (n, T, 20)``, ``actions (n, T, 3)``, ``next_obs (n, T, 20)``,
        ``utility (n, T)``, overwriting the oldest ones once full. If ``n > capacity`` only the last
        ``capacity`` are kept, as if they had been added one by one."""
        batch = {"obs": obs, "actions": actions, "next_obs": next_obs, "utility": utility}
        n = None
        for name, value in batch.items():
            expected = self._data[name].shape[1:]
            if not isinstance(value, torch.Tensor) or value.ndim != len(expected) + 1 \
                    or value.shape[1:] != expected:
                shape = tuple(value.shape) if isinstance(value, torch.Tensor) else type(value).__name__
                raise ValueError(f"TrajectoryBuffer.add: {name} has shape {shape}; expected (n, "
                                 f"{', '.join(map(str, expected))})")
            if n is not None and value.shape[0] != n:
                raise ValueError(f"TrajectoryBuffer.add: {name} holds {value.shape[0]} trajectories, obs holds {n}")
            n = value.shape[0]
        if n == 0:
            return
        keep = min(n, self.capacity)
        slots = (self._next + (n - keep) + torch.arange(keep)) % self.capacity
        slots = slots.to(self.device)
        for name, value in batch.items():
            self._data[name][slots] = value[n - keep:].detach().to(self._data[name])
        self._next = (self._next + n) % self.capacity
        self._size = self.size_after(n)

    def size_after(self, n: int) -> int:
        """``len(self)`` once ``n`` more trajectories are added."""
        return min(self._size + n, self.capacity)

    def add_rollout(self, obs: torch.Tensor, actions: torch.Tensor, next_obs: torch.Tensor, utility: torch.Tensor,
                    agent_classes: torch.Tensor, class_index: int) -> None:
        """Append the trajectories of every agent of class ``class_index`` in a batched rollout.

        ``obs (B, T, S, 20)``, ``actions (B, T, S, 3)``, ``next_obs (B, T, S, 20)``, ``utility (B, T, S)`` as
        the engine returns them, ``agent_classes (B, S)`` (or ``(S,)``, the same for every episode). Agents are
        added episode-major, slot-minor.
        """
        if obs.ndim != 4:
            raise ValueError(f"TrajectoryBuffer.add_rollout: obs has shape {tuple(obs.shape)}; expected "
                             f"(B, T, S, {self.obs_dim})")
        b, _, s, _ = obs.shape
        classes = torch.as_tensor(agent_classes).to(obs.device).expand(b, s)
        mask = classes == class_index  # (B, S)

        def per_agent(x: torch.Tensor) -> torch.Tensor:  # (B, T, S, ...) -> (n, T, ...)
            return x.movedim(2, 1)[mask]

        self.add(per_agent(obs), per_agent(actions), per_agent(next_obs), per_agent(utility))

    # -- reading ------------------------------------------------------------------------------------------------
    def _order(self) -> torch.Tensor:
        """Slots of the stored trajectories, oldest first."""
        start = self._next if self._size == self.capacity else 0
        return ((start + torch.arange(self._size)) % self.capacity).to(self.device)

    def trajectories(self) -> Trajectories:
        """Every stored trajectory, oldest first (copies)."""
        order = self._order()
        return Trajectories(*(self._data[name][order] for name in _FIELDS))

    def recent_states(self, n: int) -> torch.Tensor:
        """The observations ``(<= n, 20)`` of the newest trajectories, newest first: a state set that needs no
        random draw (the islands' diagnostics compare policies' actions on it)."""
        newest = self._order().flip(0)[:-(-n // self.horizon)]
        return self._data["obs"][newest].reshape(-1, self._data["obs"].shape[-1])[:n]

    def draw(self, n: int, generator: torch.Generator, size: int | None = None) -> torch.Tensor:
        """``n`` transition indices drawn uniformly with replacement, for :meth:`transitions`, from the
        ``size * horizon`` transitions that a buffer of ``size`` trajectories holds (default ``len(self)``)."""
        size = self._size if size is None else size
        if size == 0:
            raise ValueError("TrajectoryBuffer is empty: add trajectories before sampling")
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ValueError(f"TrajectoryBuffer.draw: n={n!r} is invalid: expected an integer >= 1")
        if isinstance(size, bool) or not isinstance(size, int) or not 0 < size <= self.capacity:
            raise ValueError(f"TrajectoryBuffer.draw: size={size!r} is invalid: expected 1..{self.capacity}")
        return torch.randint(size * self.horizon, (n,), generator=generator, device=generator.device)

    def transitions(self, flat: torch.Tensor) -> Transitions:
        """The transitions at indices ``flat`` (:meth:`draw`), all of which this buffer must hold."""
        if len(flat) and int(flat.max()) >= self.n_transitions:  # drawn for a fuller buffer than this one
            raise ValueError(f"TrajectoryBuffer.transitions: index {int(flat.max())} is past the "
                             f"{self.n_transitions} stored transitions")
        # Slots below size are the stored ones, whether the buffer is filling or full, so no mapping is needed.
        flat = flat.to(self.device)
        # Row ``flat`` of the (capacity * horizon, ...) view is (slot flat // horizon, step flat % horizon).
        rows = {name: tensor.flatten(0, 1).index_select(0, flat) for name, tensor in self._data.items()}
        return Transitions(rows["obs"], rows["actions"], rows["next_obs"], rows["utility"],
                           flat % self.horizon == self.horizon - 1)

    # -- checkpoints --------------------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """Tensors and ints only, so ``torch.load(weights_only=True)`` reads it back."""
        return {"capacity": self.capacity, "horizon": self.horizon, "next": self._next, "size": self._size,
                **{name: tensor.clone() for name, tensor in self._data.items()}}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if (state["capacity"], state["horizon"]) != (self.capacity, self.horizon):
            raise ValueError(f"TrajectoryBuffer.load_state_dict: the state has capacity {state['capacity']} and "
                             f"horizon {state['horizon']}; this buffer has {self.capacity} and {self.horizon}")
        for name, tensor in self._data.items():
            if state[name].shape != tensor.shape:
                raise ValueError(f"TrajectoryBuffer.load_state_dict: {name} has shape {tuple(state[name].shape)}; "
                                 f"expected {tuple(tensor.shape)}")
            tensor.copy_(state[name])
        self._next, self._size = int(state["next"]), int(state["size"])
