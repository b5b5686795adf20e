"""Validation of a run directory from outside before it enters the leaderboard (spec 6, ``submit``).

:func:`validate_run` reads a run directory as every learner writes it (spec 4.0, ``moiim.run.directory``) and
either returns what the leaderboard needs to know of it (:class:`ValidatedRun`) or raises
:class:`SubmissionError`, whose one-line message names the run directory, the file, the field, column or row, and
what is allowed, quoting at most :data:`EXCERPT` characters of what it found. What it checks, in this order:

* the directory: its path has no ``..`` component; ``config.json``, ``metrics.csv``, ``pareto_front.csv`` and
  ``pareto_teams.pt`` are there; no entry is a symbolic link out of it or a hard link (a file with another name
  elsewhere: the leaderboard must read the run, not whatever else a link reaches); and every file is within its
  size limit (:data:`SIZE_LIMITS`; ``pareto_teams.pt``: the front's teams and the best team at the actor's size),
  checked before a byte of it is parsed;
* the text files are UTF-8, not pickles: nothing in a submission is ever unpickled. A table is parsed by
  ``pandas.read_csv`` from the decoded text, and the one binary file opened, ``pareto_teams.pt``, only by
  ``torch.load(weights_only=True)``, which loads tensors and refuses code (``checkpoint.pt`` is not read);
* ``config.json``: a JSON object nested at most :data:`MAX_JSON_DEPTH` deep, with the current environment version
  (``mining_env.ENV_VERSION``: runs played under other rules score differently), a known algorithm (an
  ``"algorithm"`` of ``baselines.learners.ALGORITHMS``), a known preset played on its own rules (no
  ``env_overrides``), a seed that is an integer >= 0 and a budget (``total_frames``) within the largest the
  leaderboard publishes (``max_budget``); then the fields are loaded through that algorithm's config class, whose
  validators report a bad value;
* ``metrics.csv``: the columns every learner writes (``moiim.run.directory.METRIC_COLUMNS``), at least one row,
  every one of those values finite, ``generation`` and ``frames`` strictly increasing integers, ``wall_seconds``
  non-decreasing, fractions, normalised objectives and ``mu`` in ``[0, 1]``, the hypervolume within its largest
  value, the front size a positive integer, and the frames within the config's budget (below);
* ``pareto_front.csv``: ``moiim.run.directory.FRONT_COLUMNS``, at least one row, finite values, the normalised
  objectives and the refined fraction in ``[0, 1]``, each normalised objective the raw one over the bound of the
  run's layout (``mining_env.config.normalise_fitness``), a team composition that sums to the layout's team size,
  no row that another dominates and no point twice;
* ``pareto_teams.pt``: ``classes (n, S)`` and ``vectors (n, S, D)`` with ``n`` the front's rows, each row's classes
  the front's composition, and the best team, ``best_classes (S,)`` and ``best_vectors (S, D)``;
* the replay (:func:`replay`): every front team and the best team play one episode of the run's layout on the
  batched engine, as the learners play them; each front team's ``Phi`` and refined fraction must be its row's, and
  the last row of ``metrics.csv`` must claim no more than the teams replay: its ``best_refined_fraction`` is the
  best team's, its ``best_phi0_normalised``, ``best_phi1_normalised`` at most the front's best, its ``hypervolume``
  and ``front_size`` the front's. The rows before the last cannot be replayed: they are the submitter's claim.

The budget. A learner ends a run at the end of the first generation that reaches its ``total_frames`` (random
search cuts its last batch to fit), so every row but the last is below the budget, and the last one passes it by
one generation at most: by at most twice the largest increment of frames the rows before it show (a generation's
frames vary a little, e.g. at MOI-IM's period ends), or, for a run of one row, by at most the budget itself.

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
from moiim.evaluation import TeamEvaluator
from moiim.policy import n_parameters
from moiim.run.directory import FRONT_COLUMNS, METRIC_COLUMNS, MU_COLUMNS
from moiim.run.fronts import HV_REFERENCE, hypervolume, pareto_front

REQUIRED_FILES = ("config.json", "metrics.csv", "pareto_front.csv", "pareto_teams.pt")
KIB, MIB = 1024, 1024 * 1024
SIZE_LIMITS = {"config.json": 64 * KIB, "metrics.csv": 16 * MIB, "pareto_front.csv": 1 * MIB,
               "lineage.csv": 64 * MIB}
"""The most bytes each text file of a submission may hold, checked before it is read: ten times what a 7 M-frame
run of any learner here writes (a 1.5 M-frame MOI-IM run: ``metrics.csv`` 0.3 MB, ``lineage.csv`` 2 MB)."""
TEAMS_OVERHEAD = 64 * KIB
"""``pareto_teams.pt`` may hold its tensors (float32 weights, int64 classes and ids) and this much besides."""
MAX_JSON_DEPTH = 16
"""How deep ``config.json`` may nest (a config nests two levels: a nested config's fields)."""
EXCERPT = 60
"""The most characters of a value a message quotes."""
REPLAY_TOLERANCE = 1e-4
"""How far a replayed ``Phi`` may be from the stored one: the float32 rounding of one episode's sums."""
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
    replayed: str
    """What the replay verified, in words, for the page."""


def validate_run(run_dir: str | Path, max_budget: int | None = None) -> ValidatedRun:
    """Check the run directory ``run_dir`` (module docstring) and say what it holds; raises
    :class:`SubmissionError` at the first failure. ``max_budget``: the largest ``total_frames`` a run may have asked
    for (``None``: any)."""
    path = Path(run_dir)
    _check_directory(path)
    algorithm, fields, config = _read_config(path, max_budget)
    metrics = _check_metrics(path, config.total_frames)
    env = config.env_config()
    layout = layout_for_seed(env)
    front = _check_front(path, env, layout)
    teams = _check_teams(path, front, layout.n_agents)
    replayed = replay(path, metrics, front, teams, env, layout)
    return ValidatedRun(path=path, algorithm=algorithm, env_preset=config.env_preset, seed=config.seed,
                        frames=int(metrics["frames"].iloc[-1]), total_frames=config.total_frames, config=fields,
                        replayed=replayed)


def _fail(path: Path, message: str) -> NoReturn:
    raise SubmissionError(f"{path}: {message}")


def _show(value: Any) -> str:
    """A value as a message shows it: a number plainly (``1200``, ``0.5``, ``nan``), anything else by its repr,
    cut to :data:`EXCERPT` characters."""
    if isinstance(value, (int, float, np.number)) and not isinstance(value, bool):
        number = float(value)
        text = str(int(number)) if number.is_integer() else repr(number)
    else:
        text = repr(value)
    return text if len(text) <= EXCERPT else f"{text[:EXCERPT]}... ({len(text)} characters)"


# -- the directory and its bytes ---------------------------------------------------------------------------------
def _check_directory(path: Path) -> None:
    if ".." in path.parts:
        _fail(path, "names its run directory through '..'; expected a path without '..' components")
    if not path.is_dir():
        _fail(path, f"is not a directory; expected a run directory holding {', '.join(REQUIRED_FILES)}")
    root = path.resolve()
    for entry in sorted(path.rglob("*")):
        if entry.is_file() and not entry.is_symlink() and entry.stat().st_nlink > 1:
            _fail(path, f"{entry.relative_to(path)} is a hard link ({entry.stat().st_nlink} names for one file); "
                        "expected the run's own files")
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
    for name, limit in SIZE_LIMITS.items():
        _check_size(path, name, limit)


def _check_size(path: Path, name: str, limit: int) -> None:
    size = (path / name).stat().st_size if (path / name).is_file() else 0
    if size > limit:
        _fail(path, f"{name} is {size:,} bytes; expected at most {limit:,} (leaderboard.validate.SIZE_LIMITS)")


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
        _fail(path, f"{name} cannot be read as CSV ({_show(' '.join(str(error).split()))}); expected a table with "
                    f"the columns {', '.join(required)}")
    missing = [column for column in required if column not in table.columns]
    if missing:
        _fail(path, f"{name} has no column(s) {', '.join(missing)}; expected at least {', '.join(required)}")
    if len(table.columns) > 1000:
        _fail(path, f"{name} has {len(table.columns)} columns; expected the columns a learner writes (a few dozen)")
    if table.empty:
        _fail(path, f"{name} has no rows; expected at least one")
    return table


# -- config.json -------------------------------------------------------------------------------------------------
def json_depth(text: str) -> int:
    """How deep the arrays and objects of a JSON text nest, read without parsing it (strings skipped)."""
    depth = deepest = 0
    in_string = escaped = False
    for char in text:
        if in_string:
            escaped, in_string = (not escaped and char == "\\"), in_string and (escaped or char != '"')
        elif char == '"':
            in_string = True
        elif char in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif char in "]}":
            depth -= 1
    return deepest


def _read_config(path: Path, max_budget: int | None) -> tuple[str, dict[str, Any], Any]:
    """``(algorithm, config fields, the algorithm's config object)``."""
    text = _read_text(path, "config.json", "a JSON object")
    depth = json_depth(text)
    if depth > MAX_JSON_DEPTH:
        _fail(path, f"config.json nests {depth} levels deep; expected at most {MAX_JSON_DEPTH} (a config nests two)")
    try:
        values = json.loads(text)
    except json.JSONDecodeError as error:
        _fail(path, f"config.json is not valid JSON ({_show(str(error))}); expected a JSON object of the run's "
                    "config")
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
        _fail(path, f"config.json is not a valid {config_cls.__name__} (the config of {algorithm}): "
                    f"{str(error)[:4 * EXCERPT]}")
    if max_budget is not None and config.total_frames > max_budget:
        _fail(path, f"config.json field 'total_frames' is {_show(config.total_frames)}; expected at most "
                    f"{max_budget:,}, the largest budget the leaderboard publishes (a longer run enters under a "
                    "label of its own: submit --label)")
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


def _check_metrics(path: Path, budget: int) -> pd.DataFrame:
    """Checks ``metrics.csv``; returns it."""
    name = "metrics.csv"
    table = _read_csv(path, name, METRIC_COLUMNS)
    _increasing(path, name, "generation", _integers(path, name, table, "generation", 0), strictly=True)
    frames = _integers(path, name, table, "frames", 1)
    _increasing(path, name, "frames", frames, strictly=True)
    _increasing(path, name, "wall_seconds", _within(path, name, table, "wall_seconds", 0, np.inf), strictly=False)
    for column in FRACTION_COLUMNS + tuple(c for c in MU_COLUMNS if c in table.columns):
        _within(path, name, table, column, 0, 1)
    _within(path, name, table, "hypervolume", 0, MAX_HYPERVOLUME + TOLERANCE)
    _integers(path, name, table, "front_size", 1)
    past = np.flatnonzero(frames[:-1] >= budget)
    if len(past):
        _fail(path, f"{name} column 'frames' row {past[0] + 1} is {frames[past[0]]} of a budget of {budget}, and the "
                    f"run went on for {len(frames) - 1 - past[0]} more row(s) to {frames[-1]} frames; expected a run "
                    "that ends at the first generation that reaches its budget (only the last row may pass it)")
    increments = np.diff(frames, prepend=0)
    step = 2 * int(increments[:-1].max()) if len(frames) > 1 else budget
    if frames[-1] > budget + step:
        _fail(path, f"{name} column 'frames' row {len(frames)} is {frames[-1]}, {frames[-1] - budget} past the budget "
                    f"of {budget}; expected at most one generation past it ({step} frames: twice the largest "
                    "increment of the rows before it)")
    return table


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


def _check_teams(path: Path, front: pd.DataFrame, team_size: int) -> dict[str, torch.Tensor]:
    """``pareto_teams.pt``: the front's weights and the best team's, loaded weights-only, of the shapes and classes
    the front says; returns them."""
    name = "pareto_teams.pt"
    d = n_parameters()
    expected = (f"a dict of tensors 'classes' ({len(front)}, {team_size}) and 'vectors' ({len(front)}, {team_size}, "
                f"{d}), one row per row of pareto_front.csv, and the best team's 'best_classes' ({team_size},) and "
                f"'best_vectors' ({team_size}, {d})")
    limit = (len(front) + 1) * team_size * (4 * d + 2 * 8) + TEAMS_OVERHEAD
    _check_size(path, name, limit)
    try:
        teams = torch.load(path / name, map_location="cpu", weights_only=True)
    except Exception as error:  # whatever torch's restricted unpickler refuses, it says why
        _fail(path, f"{name} cannot be loaded with torch.load(weights_only=True) ({error}); expected {expected}")
    if not isinstance(teams, dict) or not all(isinstance(teams.get(key), torch.Tensor)
                                              for key in ("classes", "vectors", "best_classes", "best_vectors")):
        held = f"a dict of {sorted(teams)}" if isinstance(teams, dict) else f"a {type(teams).__name__}"
        _fail(path, f"{name} holds {held}; expected {expected}")
    classes, vectors = teams["classes"], teams["vectors"]
    shapes = {key: tuple(teams[key].shape) for key in ("classes", "vectors", "best_classes", "best_vectors")}
    if shapes != {"classes": (len(front), team_size), "vectors": (len(front), team_size, d),
                  "best_classes": (team_size,), "best_vectors": (team_size, d)}:
        _fail(path, f"{name} has shapes {shapes}; expected {expected}")
    for key in ("vectors", "best_vectors"):
        if not torch.isfinite(teams[key]).all():
            _fail(path, f"{name} {key!r} holds values that are not finite; expected finite actor weights")
    for key in ("classes", "best_classes"):
        if teams[key].dtype != torch.int64 or ((teams[key] < 0) | (teams[key] >= len(CLASS_NAMES))).any():
            _fail(path, f"{name} {key!r} holds values that are not classes; expected int64 0 (rover), 1 (excavator) "
                        "or 2 (refiner)")
    counts = np.stack([(classes == c).sum(dim=1).numpy() for c in range(len(CLASS_NAMES))], axis=1)
    stated = front[[f"n_{class_name}" for class_name in CLASS_NAMES]].to_numpy()
    bad = np.flatnonzero((counts != stated).any(axis=1))
    if len(bad):
        _fail(path, f"{name} team {bad[0] + 1} has classes {counts[bad[0]].tolist()} (rovers, excavators, refiners), "
                    f"but pareto_front.csv row {bad[0] + 1} says {stated[bad[0]].tolist()}; expected the same teams")
    return teams


# -- the replay --------------------------------------------------------------------------------------------------
def replay(path: Path, metrics: pd.DataFrame, front: pd.DataFrame, teams: dict[str, torch.Tensor], env,
           layout) -> str:
    """Play the front's teams and the best team on the run's layout; refuse a run whose stored front or last
    metrics row they do not bear out (module docstring). Returns what was verified, in words."""
    classes = torch.cat([teams["classes"], teams["best_classes"][None]]).numpy()
    vectors = torch.cat([teams["vectors"], teams["best_vectors"][None]])
    played = TeamEvaluator(env, layout).evaluate(classes, vectors.reshape(-1, vectors.shape[-1]))
    for k, column in enumerate(("phi0", "phi1")):
        stored = front[column].to_numpy(dtype=np.float64)
        wrong = np.flatnonzero(np.abs(played.phi[:-1, k] - stored) > REPLAY_TOLERANCE * np.maximum(1.0, stored))
        if len(wrong):
            row = wrong[0]
            _fail(path, f"pareto_front.csv row {row + 1} says {column} = {_show(stored[row])}, but its team in "
                        f"pareto_teams.pt replays to {_show(played.phi[row, k])}; expected the front's teams to play "
                        "what the front says")
    stored = front["refined_fraction"].to_numpy(dtype=np.float64)
    wrong = np.flatnonzero(np.abs(played.refined_fraction[:-1] - stored) > REPLAY_TOLERANCE)
    if len(wrong):
        row = wrong[0]
        _fail(path, f"pareto_front.csv row {row + 1} says refined_fraction = {_show(stored[row])}, but its team "
                    f"replays to {_show(played.refined_fraction[row])}; expected the front's teams to play what the "
                    "front says")
    last = metrics.iloc[-1]
    claims = (("best_refined_fraction", float(played.refined_fraction[-1]), "the best team (best_vectors) refines"),
              ("best_phi0_normalised", float(played.phi_normalised[:-1, 0].max()), "the best front team reaches"),
              ("best_phi1_normalised", float(played.phi_normalised[:-1, 1].max()), "the best front team reaches"),
              ("hypervolume", hypervolume(played.phi_normalised[:-1]), "the replayed front has"))
    for column, replayed, what in claims:
        exact = column in ("best_refined_fraction", "hypervolume")
        claimed = float(last[column])
        if claimed > replayed + REPLAY_TOLERANCE or (exact and claimed < replayed - REPLAY_TOLERANCE):
            _fail(path, f"metrics.csv row {len(metrics)} claims {column} = {_show(claimed)}, but {what} "
                        f"{_show(replayed)}; expected the last row to be what the stored teams play")
    if int(last["front_size"]) != len(front):
        _fail(path, f"metrics.csv row {len(metrics)} claims front_size = {int(last['front_size'])}, but "
                    f"pareto_front.csv has {len(front)} team(s); expected the same front")
    return (f"front of {len(front)} team(s) and the best team replayed; the last row verified, the rows before it "
            "are the submitter's claim")
