"""The loop that drives any learner into its run directory, with checkpoints, resume and progress.

A learner (:class:`Learner`) knows how to play and learn; :func:`train` owns everything else a run is: start or
resume, one ``learner.step()`` per generation until ``total_frames``, a checkpoint every ``checkpoint_every``
generations and whenever ``checkpoint_minutes`` of wall time have passed, the files of ``moiim.run.directory``
after every generation and the front at the end. ``--resume`` may change only the fields of
``moiim.run.config.RUN_CONTROL_FIELDS``, a directory that holds a run is never overwritten without ``--resume``,
and a resumed run writes the same files as one that never stopped.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any, Protocol

import pandas as pd
from tqdm import tqdm

from moiim.run import directory
from moiim.run.config import RUN_CONTROL_FIELDS, RunConfig
from moiim.run.storage import load_checkpoint, save_checkpoint, write_csv_atomic, write_json_atomic

_log = logging.getLogger("moiim.run")


class RunRefused(ValueError):
    """A run directory that ``train`` will not write into as asked: it holds another run, or a checkpoint that
    ``--resume`` cannot continue. The message says why and what to do."""


class Learner(Protocol):
    """What :func:`train` drives. ``generation`` counts the learner's generations (1 after ``start``), and ``frames``
    every environment step it has taken."""

    ALGORITHM: str
    """The learner's name in ``config.json`` and its checkpoint (``python -m baselines train ALGO``)."""
    CHECKPOINT_FORMAT: int
    """Bumped whenever the learner's checkpoint changes meaning; ``--resume`` refuses another format."""
    config: RunConfig
    generation: int
    frames: int

    def __init__(self, config: RunConfig): ...
    def start(self) -> None:
        """The first generation (generation 1)."""
    def step(self) -> None:
        """One generation: play, learn, count frames."""
    def metrics_row(self) -> dict[str, Any]:
        """The row's columns after ``generation, frames, wall_seconds``: ``moiim.run.fronts.team_metrics`` first,
        then the learner's own."""
    def pareto_front(self) -> tuple[pd.DataFrame, dict]:
        """``pareto_front.csv`` and ``pareto_teams.pt`` (``moiim.run.directory.front_outputs``)."""
    def state_dict(self) -> dict[str, Any]:
        """Everything else a resumed run needs: tensors, numbers, strings, lists and dicts only."""
    def load_state_dict(self, state: dict[str, Any]) -> None: ...


def finished(learner: Learner) -> bool:
    """Whether the learner has spent its budget: ``learner.finished()`` where it defines one (a learner that cuts
    its last generation to fit, as random search, ends when no whole episode fits), else ``frames >= total_frames``.
    """
    own = getattr(learner, "finished", None)
    return own() if own is not None else learner.frames >= learner.config.total_frames


def _write_outputs(out: Path, learner: Learner, metrics: list[dict], final: bool) -> None:
    write_csv_atomic(out / directory.METRICS, pd.DataFrame(metrics))
    own = getattr(learner, "write_files", None)  # a learner's own files, e.g. lineage.csv
    if own is not None:
        own(out, final)
    if final:
        table, weights = learner.pareto_front()
        write_csv_atomic(out / directory.FRONT, table)
        save_checkpoint(out / directory.FRONT_TEAMS, weights)


def _checkpoint(learner: Learner, metrics: list[dict], wall_seconds: float) -> dict[str, Any]:
    return {"format": learner.CHECKPOINT_FORMAT, "algorithm": learner.ALGORITHM,
            "config": learner.config.to_dict(), "generation": learner.generation, "frames": learner.frames,
            "wall_seconds": wall_seconds, "metrics": metrics, "learner": learner.state_dict()}


def _resume(learner_cls, config: RunConfig, checkpoint: Path):
    state = load_checkpoint(checkpoint)
    if state.get("algorithm") != learner_cls.ALGORITHM:
        raise RunRefused(f"--resume: {checkpoint} is a checkpoint of {state.get('algorithm')!r}, not of "
                         f"{learner_cls.ALGORITHM!r}")
    if state.get("format") != learner_cls.CHECKPOINT_FORMAT:
        raise RunRefused(f"--resume: {checkpoint} has checkpoint format {state.get('format')}, this version of "
                         f"{learner_cls.ALGORITHM} reads format {learner_cls.CHECKPOINT_FORMAT}; start the run again "
                         "in a new directory")
    stored = type(config).from_dict(state["config"])
    if not stored.resumable_as(config):
        raise RunRefused(f"--resume: {checkpoint} was written by another config; its config.json is the one to "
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
    ``out/checkpoint.pt``, whose config must equal ``config`` but for ``RUN_CONTROL_FIELDS`` (a finished run can be
    extended); without a checkpoint it starts afresh. Either way it logs (logger ``moiim.run``) where it starts
    from. ``max_generations`` stops early, as a kill would.
    """
    out = Path(out)
    checkpoint = out / directory.CHECKPOINT
    if resume and not checkpoint.exists():
        _log.info("--resume: no checkpoint in %s yet; starting the run afresh from generation 0", out)
    if resume and checkpoint.exists():
        learner, metrics, wall_seconds = _resume(learner_cls, config, checkpoint)
        write_json_atomic(out / directory.CONFIG, directory.config_json(learner_cls.ALGORITHM, config))
        _log.info("--resume: continuing %s from its checkpoint at generation %d, %d frames", out,
                  learner.generation, learner.frames)
    else:
        if ((out / directory.METRICS).exists() or (out / directory.CONFIG).exists()) and not resume:
            raise FileExistsError(f"{out} already holds a run; pass --resume to continue it or choose another --out")
        out.mkdir(parents=True, exist_ok=True)
        write_json_atomic(out / directory.CONFIG, directory.config_json(learner_cls.ALGORITHM, config))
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
        from moiim.run.plot import plot_run

        plot_run(out, title=f"{learner_cls.ALGORITHM}: {out.name}")
    return pd.DataFrame(metrics)


def _row(learner: Learner, wall_seconds: float) -> dict[str, Any]:
    return {"generation": learner.generation, "frames": learner.frames, "wall_seconds": round(wall_seconds, 3),
            **learner.metrics_row()}
