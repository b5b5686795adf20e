"""The run directory of SPEC 4.0, written alike by every baseline, and the loop that drives a learner into it.

A learner (:class:`Learner`) knows how to play and learn; this module owns everything else a run is:

    config.json        the learner's config, ``{"algorithm": ALGO, "env_version": mining_env.ENV_VERSION,
                       **config.to_dict()}``
    metrics.csv        one row per generation (or batch): :data:`METRIC_COLUMNS` first, as MOI-IM's
                       ``metrics.csv`` names them, then ``front_size`` and, where the learner has a team
                       composition distribution, ``mu_rover, mu_excavator, mu_refiner``
    pareto_front.csv   the non-dominated teams the learner holds at the end: :data:`FRONT_COLUMNS`, as MOI-IM's
    pareto_teams.pt    their weights: ``{"classes": (n, S) int64, "vectors": (n, S, D) float32}`` (MOI-IM's file
                       also has the registry ``ids``, which a learner without a policy registry has not)
    checkpoint.pt      everything a resumed run needs, loadable with ``torch.load(weights_only=True)``
    training.png       ``leaderboard.figures.plot_run``, once the run has spent its frames

Every file is written atomically (``moiim.storage``). :func:`train` is the loop: start or resume, one
``learner.step()`` per generation until ``total_frames``, a checkpoint every ``checkpoint_every`` generations and
whenever ``checkpoint_minutes`` of wall time have passed, the metrics after every step and the front at the end.
It is learner-agnostic, so MO-AIM and MRL slot in by implementing :class:`Learner` and a config that extends
:class:`RunConfig`. The rules are MOI-IM's (``moiim.train.train``): ``--resume`` may change only the fields of
``moiim.config.RUN_CONTROL_FIELDS``, a directory that holds a run is never overwritten without ``--resume``,
and a resumed run writes the same files as one that never stopped.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import json
import logging
import math
import textwrap
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Protocol

import numpy as np
import pandas as pd
import torch
from tqdm import tqdm

from leaderboard.metrics import hypervolume, pareto_front
from mining_env import ENV_VERSION
from mining_env.config import CLASS_NAMES, N_CLASSES
from moiim.config import RUN_CONTROL_FIELDS
from moiim.storage import load_checkpoint, save_checkpoint, write_csv_atomic, write_json_atomic
from moiim.validation import check, is_int

_log = logging.getLogger("baselines")

CHECKPOINT = "checkpoint.pt"
METRIC_COLUMNS = ("generation", "frames", "wall_seconds", "best_refined_fraction", "mean_refined_fraction",
                  "hypervolume", "best_phi0_normalised", "best_phi1_normalised")
"""The columns of ``metrics.csv`` that every learner writes, in MOI-IM's order and meaning."""
FRONT_COLUMNS = ("team", "phi0", "phi1", "phi0_norm", "phi1_norm", "refined_fraction",
                 *(f"n_{name}" for name in CLASS_NAMES))
"""The columns of ``pareto_front.csv``, as MOI-IM's."""
MU_COLUMNS = tuple(f"mu_{name}" for name in CLASS_NAMES)


# -- the config every learner extends ---------------------------------------------------------------------------
@dataclass(frozen=True)
class RunConfig:
    """The fields every baseline run has: what it plays, its seed and budget, and how often it checkpoints.

    A learner's config extends this class with its own fields (each with a docstring; [A] marks a value the paper
    does not give) and calls ``super().__post_init__()``. Validated at construction: a bad value raises
    ``ValueError`` naming the config, the field, the value and what is allowed."""

    env_preset: str = "c3"
    """Cooperative-mining preset (``mining_env.config.PRESETS``), e.g. ``"c3"`` or ``"c4"``."""
    env_overrides: tuple[tuple[str, Any], ...] = ()
    """``MiningConfig`` fields to override, as ``(name, value)`` pairs, e.g. ``(("presence_only", True),)``."""
    seed: int = 0
    """Seeds the layout (``layout_seed = seed``, as MOI-IM) and every random draw of the run."""
    total_frames: int = 1_500_000
    """The budget: environment steps, counted everywhere (one step of one team's episode is one frame)."""
    device: str = "cpu"
    """Torch device of the engine and the actors."""
    checkpoint_every: int = 50
    """Write a checkpoint every this many generations (or batches), and at the end."""
    checkpoint_minutes: float = 5.0
    """Also write a checkpoint at the end of the first generation that ends this many minutes of wall time after
    the last checkpoint (``0``: off), so that a killed run loses at most that much work."""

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
        check(owner, "checkpoint_minutes", minutes, _is_number(minutes) and 0 <= minutes < math.inf,
              "expected a finite number >= 0 (0: off)")
        check(owner, "device", self.device, isinstance(self.device, str) and bool(self.device),
              "expected a torch device string such as 'cpu' or 'cuda'")

    def env_config(self):
        """The run's ``MiningConfig``: the preset, the overrides, and ``layout_seed = seed``."""
        from mining_env.config import make_config

        return make_config(self.env_preset, layout_seed=self.seed, **dict(self.env_overrides))

    def replace(self, **changes: Any):
        return dataclasses.replace(self, **changes)

    def resumable_as(self, other: "RunConfig") -> bool:
        """Whether a run of this config may be continued under ``other``: equal but for the run-control fields
        (``moiim.config.RUN_CONTROL_FIELDS``), which steer the run without changing what it computes."""
        return type(self) is type(other) and \
            self.replace(**{name: getattr(other, name) for name in RUN_CONTROL_FIELDS}) == other

    def to_dict(self) -> dict[str, Any]:
        values = dataclasses.asdict(self)
        values["env_overrides"] = dict(self.env_overrides)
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
        for f in dataclasses.fields(cls):  # JSON lists back to the tuples the dataclass holds
            if isinstance(values.get(f.name), list) and f.name != "env_overrides":
                values[f.name] = tuple(values[f.name])
        return cls(**values)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def check_number(owner: str, name: str, value: Any, low: float, strict: bool = True) -> None:
    """``value`` a finite number above ``low`` (``strict``) or at least ``low``."""
    ok = _is_number(value) and math.isfinite(value) and (value > low if strict else value >= low)
    check(owner, name, value, ok, f"expected a finite number {'>' if strict else '>='} {low}")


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


# -- what the rows and the front are made of ---------------------------------------------------------------------
def front_indices(phi_normalised: np.ndarray) -> np.ndarray:
    """One index per distinct non-dominated point of ``phi_normalised`` (the first team with it), in the order of
    ``leaderboard.metrics.pareto_front`` (by the first objective): the teams of ``pareto_front.csv``."""
    phi_normalised = np.asarray(phi_normalised, dtype=np.float64)
    return np.array([int(np.flatnonzero((phi_normalised == point).all(axis=1))[0])
                     for point in pareto_front(phi_normalised)], dtype=np.int64)


def team_metrics(phi_normalised: np.ndarray, refined_fraction: np.ndarray) -> dict[str, Any]:
    """The learner-side columns of a metrics row, over one set of teams: the best and mean refined fraction, the
    hypervolume and size of their front, and the best of each normalised objective."""
    phi_normalised = np.asarray(phi_normalised, dtype=np.float64)
    return {"best_refined_fraction": float(np.max(refined_fraction)),
            "mean_refined_fraction": float(np.mean(refined_fraction)),
            "hypervolume": hypervolume(phi_normalised),
            "best_phi0_normalised": float(phi_normalised[:, 0].max()),
            "best_phi1_normalised": float(phi_normalised[:, 1].max()),
            "front_size": len(pareto_front(phi_normalised))}


def mu_columns(mu) -> dict[str, float]:
    return {column: float(p) for column, p in zip(MU_COLUMNS, mu)}


def front_outputs(phi: np.ndarray, phi_normalised: np.ndarray, refined_fraction: np.ndarray, classes: np.ndarray,
                  vectors: torch.Tensor, teams: np.ndarray | None = None) -> tuple[pd.DataFrame, dict]:
    """``pareto_front.csv`` and ``pareto_teams.pt`` of teams that are already on their front: ``phi (n, 2)``,
    ``classes (n, S)``, ``vectors (n, S, D)``; ``teams`` their indices in the learner's population (default
    ``0..n-1``)."""
    classes = np.asarray(classes, dtype=np.int64)
    table = pd.DataFrame({
        "team": np.arange(len(phi)) if teams is None else teams,
        "phi0": phi[:, 0], "phi1": phi[:, 1], "phi0_norm": phi_normalised[:, 0], "phi1_norm": phi_normalised[:, 1],
        "refined_fraction": refined_fraction,
        **{f"n_{name}": (classes == c).sum(axis=1) for c, name in enumerate(CLASS_NAMES)},
    }, columns=list(FRONT_COLUMNS))
    weights = {"classes": torch.from_numpy(classes.copy()), "vectors": vectors.detach().to(torch.float32).clone()}
    return table, weights


def read_final_mu(run_dir: str | Path) -> tuple[float, float, float]:
    """The last ``mu`` of a run (its ``metrics.csv``'s final ``mu_rover, mu_excavator, mu_refiner``): what
    ``--mu-from RUN_DIR`` reads, e.g. from a MOI-IM run."""
    path = Path(run_dir) / "metrics.csv"
    if not path.is_file():
        raise ValueError(f"--mu-from {run_dir}: {path} does not exist; expected a run directory with a metrics.csv")
    metrics = pd.read_csv(path)
    missing = [c for c in MU_COLUMNS if c not in metrics.columns]
    if missing or not len(metrics):
        raise ValueError(f"--mu-from {run_dir}: {path} has no {', '.join(missing) or 'rows'}; expected the columns "
                         f"{', '.join(MU_COLUMNS)} of a learner with a team composition (e.g. MOI-IM)")
    mu = tuple(float(metrics[c].iloc[-1]) for c in MU_COLUMNS)
    if not all(math.isfinite(p) and p >= 0 for p in mu) or sum(mu) <= 0:
        raise ValueError(f"--mu-from {run_dir}: its final mu {mu} is not a probability vector")
    return mu  # type: ignore[return-value]


def draw_composition(mu, team_size: int, rng: np.random.Generator) -> np.ndarray:
    """``(team_size,)`` slot classes drawn from ``Categorical(mu)``, sorted (rovers, excavators, refiners: the
    engines' agent order)."""
    mu = np.asarray(mu, dtype=np.float64)
    return np.sort(rng.choice(N_CLASSES, size=team_size, p=mu / mu.sum()))


# -- the learner protocol and the loop ---------------------------------------------------------------------------
class Learner(Protocol):
    """What :func:`train` drives. ``generation`` counts the learner's evaluation rounds (1 after ``start``), and
    ``frames`` every environment step it has taken."""

    ALGORITHM: str
    """The name of ``python -m baselines train ALGO``; written into ``config.json`` and the checkpoint."""
    CHECKPOINT_FORMAT: int
    """Bumped whenever the learner's checkpoint changes meaning; ``--resume`` refuses another format."""
    config: RunConfig
    generation: int
    frames: int

    def __init__(self, config: RunConfig): ...
    def start(self) -> None:
        """The first evaluation round (generation 1)."""
    def step(self) -> None:
        """One generation (or batch): play, learn, count frames."""
    def metrics_row(self) -> dict[str, Any]:
        """The row's columns after ``generation, frames, wall_seconds`` (:func:`team_metrics` and more)."""
    def pareto_front(self) -> tuple[pd.DataFrame, dict]:
        """``pareto_front.csv`` and ``pareto_teams.pt`` (:func:`front_outputs`)."""
    def state_dict(self) -> dict[str, Any]:
        """Everything else a resumed run needs: tensors, numbers, strings, lists and dicts only."""
    def load_state_dict(self, state: dict[str, Any]) -> None: ...


def finished(learner: Learner) -> bool:
    """Whether the learner has spent its budget: ``learner.finished()`` where it defines one (a learner that
    cuts its last generation to fit, as random search, ends when no whole episode fits), else
    ``frames >= total_frames``."""
    own = getattr(learner, "finished", None)
    return own() if own is not None else learner.frames >= learner.config.total_frames


def config_json(learner_cls, config: RunConfig) -> dict[str, Any]:
    """What ``config.json`` holds: the learner, the environment version it played, and the config's fields."""
    return {"algorithm": learner_cls.ALGORITHM, "env_version": ENV_VERSION, **config.to_dict()}


def read_config(out: str | Path) -> tuple[str, dict[str, Any]]:
    """``(algorithm, config fields)`` of the run in ``out`` (its ``config.json``); the ``env_version`` is dropped
    (a run written before it was recorded has none), ``leaderboard.validate`` is what checks it."""
    values = json.loads((Path(out) / "config.json").read_text())
    if "algorithm" not in values:
        raise ValueError(f"{out}/config.json has no 'algorithm': it is not a baseline run (a MOI-IM run resumes "
                         "with python -m moiim train --resume)")
    algorithm = values.pop("algorithm")
    values.pop("env_version", None)
    return algorithm, values


def _write_outputs(out: Path, learner: Learner, metrics: list[dict], final: bool) -> None:
    write_csv_atomic(out / "metrics.csv", pd.DataFrame(metrics))
    if final:
        table, weights = learner.pareto_front()
        write_csv_atomic(out / "pareto_front.csv", table)
        save_checkpoint(out / "pareto_teams.pt", weights)


def _checkpoint(learner: Learner, metrics: list[dict], wall_seconds: float) -> dict[str, Any]:
    return {"format": learner.CHECKPOINT_FORMAT, "algorithm": learner.ALGORITHM,
            "config": learner.config.to_dict(), "generation": learner.generation, "frames": learner.frames,
            "wall_seconds": wall_seconds, "metrics": metrics, "learner": learner.state_dict()}


def _resume(learner_cls, config: RunConfig, checkpoint: Path):
    state = load_checkpoint(checkpoint)
    if state.get("algorithm") != learner_cls.ALGORITHM:
        raise ValueError(f"--resume: {checkpoint} is a checkpoint of {state.get('algorithm')!r}, not of "
                         f"{learner_cls.ALGORITHM!r}")
    if state.get("format") != learner_cls.CHECKPOINT_FORMAT:
        raise ValueError(f"--resume: {checkpoint} has checkpoint format {state.get('format')}, this version of "
                         f"{learner_cls.ALGORITHM} reads format {learner_cls.CHECKPOINT_FORMAT}; start the run again "
                         "in a new directory")
    stored = type(config).from_dict(state["config"])
    if not stored.resumable_as(config):
        raise ValueError(f"--resume: {checkpoint} was written by another config; its config.json is the one to "
                         f"resume with (only {', '.join(RUN_CONTROL_FIELDS)} may change)")
    learner = learner_cls(config)
    learner.load_state_dict(state["learner"])
    learner.generation, learner.frames = state["generation"], state["frames"]
    return learner, list(state["metrics"]), float(state["wall_seconds"])


def train(learner_cls, config: RunConfig, out: str | Path, resume: bool = False, progress: bool = True,
          max_generations: int | None = None) -> pd.DataFrame:
    """Run ``learner_cls(config)`` until ``config.total_frames``, writing the run directory ``out``; returns the
    metrics.

    A run stops at the end of the first generation that reaches ``total_frames`` (a learner may cut its last
    generation to fit exactly, as random search does: :func:`finished`). ``resume=True`` continues from
    ``out/checkpoint.pt``, whose config must equal ``config`` but for ``moiim.config.RUN_CONTROL_FIELDS`` (a
    finished run can be extended); without a checkpoint it starts afresh. Either way it logs (logger
    ``baselines``) where it starts from. ``max_generations`` stops early, as a kill would.
    """
    out = Path(out)
    checkpoint = out / CHECKPOINT
    if resume and not checkpoint.exists():
        _log.info("--resume: no checkpoint in %s yet; starting the run afresh", out)
    if resume and checkpoint.exists():
        learner, metrics, wall_seconds = _resume(learner_cls, config, checkpoint)
        write_json_atomic(out / "config.json", config_json(learner_cls, config))
        _log.info("--resume: continuing %s from its checkpoint at generation %d, %d frames", out,
                  learner.generation, learner.frames)
    else:
        if (out / "metrics.csv").exists() and not resume:
            raise FileExistsError(f"{out} already holds a run; pass --resume to continue it or choose another --out")
        out.mkdir(parents=True, exist_ok=True)
        write_json_atomic(out / "config.json", config_json(learner_cls, config))
        learner = learner_cls(config)
        started = time.perf_counter()
        learner.start()
        wall_seconds = time.perf_counter() - started
        metrics = [_row(learner, wall_seconds)]
        _write_outputs(out, learner, metrics, final=False)

    bar = tqdm(total=config.total_frames, initial=min(learner.frames, config.total_frames), unit="frame",
               unit_scale=True, disable=not progress, dynamic_ncols=True, desc=learner_cls.ALGORITHM)
    done, last_checkpoint = 0, time.monotonic()
    while not finished(learner) and (max_generations is None or done < max_generations):
        started, frames_before = time.perf_counter(), learner.frames
        learner.step()
        wall_seconds += time.perf_counter() - started
        metrics.append(_row(learner, wall_seconds))
        done += 1
        bar.update(min(learner.frames, config.total_frames) - min(frames_before, config.total_frames))
        bar.set_postfix(gen=learner.generation, best=f"{metrics[-1]['best_refined_fraction']:.2f}",
                        hv=f"{metrics[-1]['hypervolume']:.3f}")
        overdue = 0 < config.checkpoint_minutes <= (time.monotonic() - last_checkpoint) / 60
        if learner.generation % config.checkpoint_every == 0 or overdue:
            save_checkpoint(checkpoint, _checkpoint(learner, metrics, wall_seconds))
            last_checkpoint = time.monotonic()
        _write_outputs(out, learner, metrics, final=False)
    bar.close()
    save_checkpoint(checkpoint, _checkpoint(learner, metrics, wall_seconds))
    _write_outputs(out, learner, metrics, final=True)
    if finished(learner):
        from leaderboard.figures import plot_run

        plot_run(out, title=f"{learner_cls.ALGORITHM}: {out.name}")
    return pd.DataFrame(metrics)


def _row(learner: Learner, wall_seconds: float) -> dict[str, Any]:
    return {"generation": learner.generation, "frames": learner.frames, "wall_seconds": round(wall_seconds, 3),
            **learner.metrics_row()}
