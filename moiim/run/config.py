"""The config every learner's run extends: what it plays, its seed, its budget and how often it checkpoints.

A learner's config is a frozen dataclass that extends :class:`RunConfig` with its own fields, each with a docstring
(``[A]`` marks a value the paper does not give), and calls ``super().__post_init__()``. Validated at construction: a
bad value raises ``ValueError`` naming the config, the field, the value and what is allowed. Configs round-trip
through a dict (the run directory's ``config.json``).
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import math
import textwrap
from dataclasses import dataclass
from typing import Any, ClassVar, Mapping

from moiim.validation import check, is_int

RUN_CONTROL_FIELDS = ("total_frames", "checkpoint_every", "checkpoint_minutes")
"""What ``--resume`` may change: how long the run goes on and how often it checkpoints. A resumed run computes the
same generations whatever these are."""


def is_number(value: Any) -> bool:
    """An ``int`` or ``float`` that is not a ``bool``."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def check_number(owner: str, name: str, value: Any, low: float, strict: bool = True) -> None:
    """``value`` a finite number above ``low`` (``strict``) or at least ``low``."""
    ok = is_number(value) and math.isfinite(value) and (value > low if strict else value >= low)
    check(owner, name, value, ok, f"expected a finite number {'>' if strict else '>='} {low}")


def check_probability(owner: str, name: str, value: Any) -> None:
    check(owner, name, value, is_number(value) and 0.0 <= value <= 1.0, "expected a probability in [0, 1]")


@dataclass(frozen=True)
class RunConfig:
    """The fields every run has. Two runs with equal configs write equal files."""

    NESTED_CONFIGS: ClassVar[Mapping[str, type]] = {}
    """Fields that are configs of their own (a dict in ``config.json``), by name."""

    env_preset: str = "c3"
    """Cooperative-mining preset (``mining_env.config.PRESETS``): a rung ``c1`` to ``c4``, or ``c1-wholemap`` to
    ``c4-wholemap``."""
    env_overrides: tuple[tuple[str, Any], ...] = ()
    """``MiningConfig`` fields to override, as ``(name, value)`` pairs, e.g. ``(("presence_only", True),)``."""
    seed: int = 0
    """Seeds the layout (``layout_seed = seed``) and every random draw of the run."""
    total_frames: int = 1_500_000
    """The budget: environment steps, counted everywhere (one step of one team's episode is one frame)."""
    device: str = "cpu"
    """Torch device of the engine and the learners."""
    checkpoint_every: int = 50
    """Write a checkpoint every this many generations, and at the end."""
    checkpoint_minutes: float = 5.0
    """Also write a checkpoint at the end of the first generation that ends this many minutes of wall time after
    the last checkpoint (``0``: off), so that a killed run loses at most that much work whatever its speed."""

    def __post_init__(self) -> None:
        from mining_env.config import PRESETS, MiningConfig

        owner = type(self).__name__
        check(owner, "env_preset", self.env_preset, self.env_preset in PRESETS, f"expected one of {sorted(PRESETS)}")
        try:
            overrides = tuple((str(k), v) for k, v in dict(self.env_overrides).items())
        except (TypeError, ValueError):
            check(owner, "env_overrides", self.env_overrides, False, "expected (field, value) pairs")
        fields = {f.name for f in dataclasses.fields(MiningConfig)}
        for name, _ in overrides:
            check(owner, "env_overrides", name, name in fields, f"expected MiningConfig fields: {sorted(fields)}")
            check(owner, "env_overrides", name, name not in ("layout_seed", "randomize_layout"),
                  "a run plays one fixed layout, drawn from its seed")
        object.__setattr__(self, "env_overrides", overrides)
        for name, low in (("seed", 0), ("total_frames", 1), ("checkpoint_every", 1)):
            value = getattr(self, name)
            check(owner, name, value, is_int(value) and value >= low, f"expected an integer >= {low}")
        env = self.env_config()  # validates the overridden values, naming the MiningConfig field
        # Keep the overrides as MiningConfig normalised them (tuples), so that a config read back from JSON is equal.
        object.__setattr__(self, "env_overrides", tuple((k, getattr(env, k)) for k, _ in overrides))
        minutes = self.checkpoint_minutes
        check(owner, "checkpoint_minutes", minutes, is_number(minutes) and 0 <= minutes < math.inf,
              "expected a finite number >= 0 (0: off)")
        check(owner, "device", self.device, isinstance(self.device, str) and bool(self.device),
              "expected a torch device string such as 'cpu' or 'cuda'")
        for name, kind in self.NESTED_CONFIGS.items():
            check(owner, name, getattr(self, name), isinstance(getattr(self, name), kind),
                  f"expected a {kind.__name__}")

    def env_config(self):
        """The run's ``MiningConfig``: the preset, the overrides, and ``layout_seed = seed``."""
        from mining_env.config import make_config

        return make_config(self.env_preset, layout_seed=self.seed, **dict(self.env_overrides))

    def replace(self, **changes: Any):
        return dataclasses.replace(self, **changes)

    def resumable_as(self, other: "RunConfig") -> bool:
        """Whether a run of this config may be continued under ``other``: equal but for :data:`RUN_CONTROL_FIELDS`,
        which steer the run without changing what it computes."""
        return type(self) is type(other) and \
            self.replace(**{name: getattr(other, name) for name in RUN_CONTROL_FIELDS}) == other

    def to_dict(self) -> dict[str, Any]:
        values = dataclasses.asdict(self)
        values["env_overrides"] = dict(self.env_overrides)
        return values

    def learner_fields(self) -> dict[str, Any]:
        """:meth:`to_dict` without the seed, the device and :data:`RUN_CONTROL_FIELDS`: what makes two runs runs of
        one learner (a preset's, or a variant's), whatever layout and budget they played."""
        values = self.to_dict()
        for name in ("seed", "device", *RUN_CONTROL_FIELDS):
            del values[name]
        return values

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]):
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(values) - names
        if unknown:
            raise ValueError(f"{cls.__name__} has no field(s) {sorted(unknown)}; allowed: {sorted(names)}")
        values = dict(values)
        if "env_overrides" in values:
            values["env_overrides"] = tuple(dict(values["env_overrides"]).items())
        for name, value in values.items():
            if name in cls.NESTED_CONFIGS and isinstance(value, Mapping):
                values[name] = cls.NESTED_CONFIGS[name](**value)
            elif isinstance(value, list) and name != "env_overrides":  # JSON lists back to the tuples it holds
                values[name] = tuple(value)
        return cls(**values)


def field_docs(cls: type) -> dict[str, str]:
    """The docstring under each dataclass field of ``cls`` and its bases (read from their source), by name."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass) or klass.__module__ == "builtins":
            continue
        body = ast.parse(textwrap.dedent(inspect.getsource(klass))).body[0].body
        for node, following in zip(body, body[1:]):
            if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) \
                    and isinstance(following, ast.Expr) and isinstance(following.value, ast.Constant) \
                    and isinstance(following.value.value, str):
                docs[node.target.id] = " ".join(following.value.value.split())
    return docs
