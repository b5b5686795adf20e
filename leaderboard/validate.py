"""Validation of a run directory from outside before it enters the leaderboard (spec 6, ``submit``).

:func:`validate_run` reads a run directory as every learner writes it (spec 4.0, ``moiim.run.directory``) and
either returns what the leaderboard needs to know of it
(:class:`ValidatedRun`) or raises :class:`SubmissionError`, whose message names the run directory, the file, the
field, column or row, and what is allowed. What it checks, in this order:

* the directory: ``config.json``, ``metrics.csv`` and ``pareto_front.csv`` are there, and no symbolic link in it
  points outside it (the leaderboard must read the run, not whatever else the link reaches);
* those three files are UTF-8 text, not pickles: nothing in a submission is ever unpickled. A table is parsed by
  ``pandas.read_csv`` from the decoded text, and the one binary file opened, the optional ``pareto_teams.pt``,
  only by ``torch.load(weights_only=True)``, which loads tensors and refuses code (``checkpoint.pt`` is not read);
* ``config.json``: a JSON object with the current environment version (``mining_env.ENV_VERSION``: runs played
  under other rules score differently), a known algorithm (an ``"algorithm"`` of ``baselines.learners.ALGORITHMS``), a known preset played on its own rules (no
  ``env_overrides``), and a seed that is an integer >= 0; then the
  fields are loaded through that learner's config class, whose validators report a bad value;
* ``metrics.csv``: the columns every learner writes (``moiim.run.directory.METRIC_COLUMNS``), at least one row, every
  one of those values finite, ``generation`` and ``frames`` strictly increasing integers, ``wall_seconds``
  non-decreasing, fractions, normalised objectives and ``mu`` in ``[0, 1]``, the hypervolume within its largest
  value, and the frames within the budget (below);
* ``pareto_front.csv``: ``moiim.run.directory.FRONT_COLUMNS``, at least one row, finite values, the normalised
  objectives and the refined fraction in ``[0, 1]``, each normalised objective the raw one over the bound of the
  run's layout (``mining_env.config.normalise_fitness``, the layout drawn from the run's preset and seed as every
  learner draws it), a team composition that sums to the layout's team size, no row that another dominates
  (``moiim.run.fronts.pareto_front``) and no point twice;
* ``pareto_teams.pt``, where there is one: ``classes (n, S)`` and ``vectors (n, S, D)`` with ``n`` the front's
  rows, ``S`` the team size, ``D`` the actor's parameters, and each row's classes the front's composition.

The budget. A learner ends a run at the end of the first generation that reaches its ``total_frames`` (random
search cuts its last batch to fit), so a run may pass its budget by one generation, and only in its last row.
The check is exactly that: every row but the last is below the budget. The last row is then above the budget by
less than its own increment of frames: one generation, however large a generation the learner plays.

Rows are counted from 1, the first row under the header.
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

import numpy as np
import pandas as pd
import torch

from baselines.learners import ALGORITHMS, config_class
from mining_env import ENV_VERSION
from mining_env.config import CLASS_NAMES, PRESETS, fitness_bounds, layout_for_seed, normalise_fitness
from moiim.policy import n_parameters
from moiim.run.directory import FRONT_COLUMNS, METRIC_COLUMNS, MU_COLUMNS
from moiim.run.fronts import HV_REFERENCE, pareto_front

REQUIRED_FILES = ("config.json", "metrics.csv", "pareto_front.csv")
FRACTION_COLUMNS = ("best_refined_fraction", "mean_refined_fraction", "best_phi0_normalised",
                    "best_phi1_normalised")
MAX_HYPERVOLUME = (1 - HV_REFERENCE[0]) * (1 - HV_REFERENCE[1])
"""The hypervolume of the front ``{(1, 1)}``, the most any set of normalised objectives can have."""
PICKLE_PROTOCOL = b"\x80"
"""The first byte of every pickle of protocol 2 or later (``pickle.dumps``, ``DataFrame.to_pickle``)."""
TOLERANCE = 1e-6
"""How far a stored float may be from the value it is checked against (a normalised objective from the raw one
over its bound, the hypervolume from its largest value): the rounding of a learner that computes in float32."""


class SubmissionError(ValueError):
    """A run directory that the leaderboard does not take; the message says where and why."""


@dataclass(frozen=True)
class ValidatedRun:
    """What the leaderboard reads of a run that passed :func:`validate_run`."""

    path: Path
    algorithm: str
    """``config.json``'s ``"algorithm"`` (``baselines.learners.ALGORITHMS``)."""
    env_preset: str
    seed: int
    frames: int
    """The frames of the last row of ``metrics.csv``: what the run played."""
    total_frames: int
    """The budget its config asked for."""
    config: dict[str, Any]
    """The learner's config fields, as ``config.json`` holds them without ``"algorithm"`` and ``"env_version"``."""


def validate_run(run_dir: str | Path, budget: int | None = None) -> ValidatedRun:
    """Check the run directory ``run_dir`` (module docstring) and say what it holds; raises
    :class:`SubmissionError` at the first failure. ``budget``: the most frames the run may have played (default
    its config's ``total_frames``), passed by at most its last generation."""
    path = Path(run_dir)
    _check_directory(path)
    algorithm, fields, config = _read_config(path)
    frames = _check_metrics(path, config.total_frames if budget is None else budget)
    env = config.env_config()
    layout = layout_for_seed(env)
    front = _check_front(path, env, layout)
    if (path / "pareto_teams.pt").exists():
        _check_teams(path, front, layout.n_agents)
    return ValidatedRun(path=path, algorithm=algorithm, env_preset=config.env_preset, seed=config.seed, frames=frames,
                        total_frames=config.total_frames, config=fields)


def _fail(path: Path, message: str) -> NoReturn:
    raise SubmissionError(f"{path}: {message}")


def _show(value: Any) -> str:
    """A value as a message shows it: a number plainly (``1200``, ``0.5``, ``nan``), anything else by its repr."""
    if isinstance(value, (int, float, np.number)) and not isinstance(value, bool):
        number = float(value)
        return str(int(number)) if number.is_integer() else repr(number)
    return repr(value)


# -- the directory and its bytes ---------------------------------------------------------------------------------
def _check_directory(path: Path) -> None:
    if not path.is_dir():
        _fail(path, f"is not a directory; expected a run directory holding {', '.join(REQUIRED_FILES)}")
    root = path.resolve()
    for entry in sorted(path.rglob("*")):
        if entry.is_symlink():
            try:
                target = entry.resolve()
            except (OSError, RuntimeError):  # a loop of links
                _fail(path, f"{entry.relative_to(path)} is a symbolic link that does not resolve; expected the run's "
                            "own files")
            if not target.is_relative_to(root):
                _fail(path, f"{entry.relative_to(path)} is a symbolic link to {target}, outside the run directory; "
                            "expected the run's own files")
    for name in REQUIRED_FILES:
        if not (path / name).is_file():
            _fail(path, f"{name} is missing; expected a run directory of spec 4.0 holding {', '.join(REQUIRED_FILES)}")


def _read_text(path: Path, name: str, expected: str) -> str:
    """The file's text, refused if it is a pickle or any other binary: it is parsed as text, never unpickled."""
    data = (path / name).read_bytes()
    if data.startswith(PICKLE_PROTOCOL):
        _fail(path, f"{name} is a pickle (it starts with the pickle protocol byte 0x80), which is never unpickled; "
                    f"expected {expected}")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as error:
        _fail(path, f"{name} is not UTF-8 text (byte {error.start} is {data[error.start]:#04x}); expected {expected}")


def _read_csv(path: Path, name: str, required: tuple[str, ...]) -> pd.DataFrame:
    text = _read_text(path, name, "a CSV table")
    try:
        table = pd.read_csv(io.StringIO(text))
    except (pd.errors.ParserError, pd.errors.EmptyDataError, ValueError) as error:
        _fail(path, f"{name} cannot be read as CSV ({' '.join(str(error).split())}); expected a table with the "
                    f"columns {', '.join(required)}")
    missing = [column for column in required if column not in table.columns]
    if missing:
        _fail(path, f"{name} has no column(s) {', '.join(missing)}; expected at least {', '.join(required)}")
    if table.empty:
        _fail(path, f"{name} has no rows; expected at least one")
    return table


# -- config.json -------------------------------------------------------------------------------------------------
def _read_config(path: Path) -> tuple[str, dict[str, Any], Any]:
    """``(algorithm, config fields, the algorithm's config object)``."""
    text = _read_text(path, "config.json", "a JSON object")
    try:
        values = json.loads(text)
    except json.JSONDecodeError as error:
        _fail(path, f"config.json is not valid JSON ({error}); expected a JSON object of the run's config")
    if not isinstance(values, dict):
        _fail(path, f"config.json holds a JSON {type(values).__name__}; expected an object of the run's config")
    fields = dict(values)
    if "env_version" not in fields:
        _fail(path, "config.json has no 'env_version': it was written before runs recorded the environment version "
                    f"they played; expected 'env_version': {ENV_VERSION!r} (run it again with this package)")
    version = fields.pop("env_version")
    if version != ENV_VERSION:
        _fail(path, f"config.json field 'env_version' is {version!r}; expected {ENV_VERSION!r}, the version of the "
                    "environment this leaderboard scores")
    algorithm = fields.pop("algorithm", None)
    if algorithm not in ALGORITHMS:
        _fail(path, f"config.json field 'algorithm' is {algorithm!r}; expected one of {', '.join(ALGORITHMS)}")
    preset = fields.get("env_preset")
    if not (isinstance(preset, str) and preset in PRESETS):
        _fail(path, f"config.json field 'env_preset' is {preset!r}; expected one of {', '.join(sorted(PRESETS))}")
    if fields.get("env_overrides"):
        _fail(path, f"config.json field 'env_overrides' is {fields['env_overrides']!r}; expected {{}}: the leaderboard "
                    "ranks runs on the presets' own rules")
    seed = fields.get("seed")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        _fail(path, f"config.json field 'seed' is {seed!r}; expected an integer >= 0")
    config_cls = config_class(algorithm)
    try:
        config = config_cls.from_dict(fields)
    except (ValueError, TypeError) as error:
        _fail(path, f"config.json is not a valid {config_cls.__name__} (the config of {algorithm}): {error}")
    return algorithm, fields, config


# -- metrics.csv -------------------------------------------------------------------------------------------------
def _numbers(path: Path, name: str, table: pd.DataFrame, column: str) -> np.ndarray:
    """The column as float64, every value finite."""
    values = pd.to_numeric(table[column], errors="coerce").to_numpy(dtype=np.float64)
    bad = np.flatnonzero(~np.isfinite(values))
    if len(bad):
        _fail(path, f"{name} column {column!r} row {bad[0] + 1} is {_show(table[column].iloc[bad[0]])}; expected a "
                    "finite number")
    return values


def _integers(path: Path, name: str, table: pd.DataFrame, column: str, low: int) -> np.ndarray:
    values = _numbers(path, name, table, column)
    bad = np.flatnonzero((values != np.round(values)) | (values < low))
    if len(bad):
        _fail(path, f"{name} column {column!r} row {bad[0] + 1} is {_show(values[bad[0]])}; expected an integer "
                    f">= {low}")
    return values.astype(np.int64)


def _within(path: Path, name: str, table: pd.DataFrame, column: str, low: float, high: float) -> np.ndarray:
    values = _numbers(path, name, table, column)
    bad = np.flatnonzero((values < low) | (values > high))
    if len(bad):
        _fail(path, f"{name} column {column!r} row {bad[0] + 1} is {_show(values[bad[0]])}; expected a value in "
                    f"[{_show(low)}, {_show(high)}]")
    return values


def _increasing(path: Path, name: str, column: str, values: np.ndarray, strictly: bool) -> None:
    steps = np.diff(values)
    bad = np.flatnonzero(steps <= 0 if strictly else steps < 0)
    if len(bad):
        row = bad[0] + 1  # the later row of the pair, 0-based
        order = "strictly increasing" if strictly else "non-decreasing"
        _fail(path, f"{name} column {column!r} row {row + 1} is {_show(values[row])} after "
                    f"{_show(values[row - 1])}; expected {order} {column}")


def _check_metrics(path: Path, budget: int) -> int:
    """Checks ``metrics.csv``; returns its last row's frames."""
    name = "metrics.csv"
    table = _read_csv(path, name, METRIC_COLUMNS)
    _increasing(path, name, "generation", _integers(path, name, table, "generation", 0), strictly=True)
    frames = _integers(path, name, table, "frames", 1)
    _increasing(path, name, "frames", frames, strictly=True)
    _increasing(path, name, "wall_seconds", _within(path, name, table, "wall_seconds", 0, np.inf), strictly=False)
    for column in FRACTION_COLUMNS + tuple(c for c in MU_COLUMNS if c in table.columns):
        _within(path, name, table, column, 0, 1)
    _within(path, name, table, "hypervolume", 0, MAX_HYPERVOLUME + TOLERANCE)
    if "front_size" in table.columns:
        _integers(path, name, table, "front_size", 1)
    past = np.flatnonzero(frames[:-1] >= budget)
    if len(past):
        _fail(path, f"{name} column 'frames' row {past[0] + 1} is {frames[past[0]]} of a budget of {budget}, and the "
                    f"run went on for {len(frames) - 1 - past[0]} more row(s) to {frames[-1]} frames; expected a run "
                    "that ends at the first generation that reaches its budget (only the last row may pass it)")
    return int(frames[-1])


# -- pareto_front.csv and pareto_teams.pt ------------------------------------------------------------------------
def _check_front(path: Path, env, layout) -> pd.DataFrame:
    """Checks ``pareto_front.csv`` against the run's environment config and layout; returns it."""
    name = "pareto_front.csv"
    table = _read_csv(path, name, FRONT_COLUMNS)
    _integers(path, name, table, "team", 0)
    phi = np.stack([_within(path, name, table, column, 0, np.inf) for column in ("phi0", "phi1")], axis=1)
    phi_norm = np.stack([_within(path, name, table, column, 0, 1) for column in ("phi0_norm", "phi1_norm")], axis=1)
    _within(path, name, table, "refined_fraction", 0, 1)
    team_size = sum(_integers(path, name, table, f"n_{class_name}", 0) for class_name in CLASS_NAMES)
    bad = np.flatnonzero(team_size != layout.n_agents)
    if len(bad):
        _fail(path, f"{name} row {bad[0] + 1} has a team of {team_size[bad[0]]} agents "
                    f"({', '.join(f'n_{c}' for c in CLASS_NAMES)}); expected the layout's {layout.n_agents}")

    bounds = fitness_bounds(layout, env)
    expected = normalise_fitness(phi, bounds)
    wrong = np.argwhere(np.abs(phi_norm - expected) > TOLERANCE)
    if len(wrong):
        row, k = wrong[0]
        _fail(path, f"{name} column 'phi{k}_norm' row {row + 1} is {_show(phi_norm[row, k])}, but phi{k} = "
                    f"{_show(phi[row, k])} over the bound {_show(bounds[k])} of the run's layout is "
                    f"{_show(expected[row, k])}; expected phi{k} over its bound (mining_env.config.normalise_fitness)")

    front = pareto_front(phi_norm)
    for row, point in enumerate(phi_norm):
        if not (front == point).all(axis=1).any():
            better = np.flatnonzero((phi_norm >= point).all(axis=1) & (phi_norm > point).any(axis=1))[0]
            _fail(path, f"{name} row {row + 1} {_point(point)} is dominated by row {better + 1} "
                        f"{_point(phi_norm[better])}; expected non-dominated teams only")
    # one team per point, as the learners write it: a repeated point would count twice in the front's cardinality
    _, first = np.unique(phi_norm, axis=0, return_index=True)
    repeated = np.setdiff1d(np.arange(len(phi_norm)), first)
    if len(repeated):
        row = repeated[0]
        original = np.flatnonzero((phi_norm == phi_norm[row]).all(axis=1))[0]
        _fail(path, f"{name} row {row + 1} {_point(phi_norm[row])} repeats row {original + 1}; expected one team per "
                    "distinct point")
    return table


def _point(point: np.ndarray) -> str:
    return f"(phi0_norm {_show(point[0])}, phi1_norm {_show(point[1])})"


def _check_teams(path: Path, front: pd.DataFrame, team_size: int) -> None:
    """``pareto_teams.pt``: the front's weights, loaded weights-only, of the shapes and classes the front says."""
    name = "pareto_teams.pt"
    expected = (f"a dict of tensors 'classes' ({len(front)}, {team_size}) and 'vectors' ({len(front)}, {team_size}, "
                f"{n_parameters()}), one row per row of pareto_front.csv")
    try:
        teams = torch.load(path / name, map_location="cpu", weights_only=True)
    except Exception as error:  # whatever torch's restricted unpickler refuses, it says why
        _fail(path, f"{name} cannot be loaded with torch.load(weights_only=True) ({error}); expected {expected}")
    if not isinstance(teams, dict) or not all(isinstance(teams.get(key), torch.Tensor)
                                              for key in ("classes", "vectors")):
        held = f"a dict of {sorted(teams)}" if isinstance(teams, dict) else f"a {type(teams).__name__}"
        _fail(path, f"{name} holds {held}; expected {expected}")
    classes, vectors = teams["classes"], teams["vectors"]
    if tuple(classes.shape) != (len(front), team_size) or \
            tuple(vectors.shape) != (len(front), team_size, n_parameters()):
        _fail(path, f"{name} has 'classes' {tuple(classes.shape)} and 'vectors' {tuple(vectors.shape)}; "
                    f"expected {expected}")
    if not torch.isfinite(vectors).all():
        _fail(path, f"{name} 'vectors' holds values that are not finite; expected finite actor weights")
    counts = np.stack([(classes == c).sum(dim=1).numpy() for c in range(len(CLASS_NAMES))], axis=1)
    stated = front[[f"n_{class_name}" for class_name in CLASS_NAMES]].to_numpy()
    bad = np.flatnonzero((counts != stated).any(axis=1))
    if len(bad):
        _fail(path, f"{name} team {bad[0] + 1} has classes {counts[bad[0]].tolist()} (rovers, excavators, refiners), "
                    f"but pareto_front.csv row {bad[0] + 1} says {stated[bad[0]].tolist()}; expected the same teams")
