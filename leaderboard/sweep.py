"""Sweeps: a grid of learners x presets x seeds, each run one process with one torch thread (spec 6).

Every run of a sweep is a :class:`RunSpec` and lives in ``ROOT/<preset>/<learner>/seed<seed>``: the run
directory its learner writes (``moiim.run.loop.train``). A run is trained with ``resume=True``, so a
run killed midway continues from its last checkpoint and writes the files it would have written had it never
stopped; once its learner returns, the sweep writes ``sweep.json`` into the directory (the frames asked, the
frames played). A re-run sweep skips the runs whose ``sweep.json`` asked at least as many frames, resumes the
others, and extends finished runs asked for more frames (``--frames`` is a run-control field).

Executors:

* local (default): ``concurrent.futures.ProcessPoolExecutor`` with ``--workers N`` processes, a fresh
  (``spawn``) process per run, so that no torch or numpy state passes from one run to the next;
* Ray (``--ray auto`` or ``--ray ADDRESS``, the ``ray`` extra): one task per run, ``num_cpus=1``, a fresh worker
  per task (``max_calls=1``), retried by Ray when its worker dies (``max_retries``), and the retry resumes from
  the run's checkpoint, so that a lost worker costs at most the work since that checkpoint. ``ROOT`` must be on a
  file system every node sees at the same path (the sweep passes it as an absolute path).

A run that raises is reported as ``failed`` and the sweep goes on with the others; it raises once they are done,
naming every failed run.

Learners: every learner of the registry (``baselines.learners.LEARNERS``), each run on its config of the preset.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import logging
import multiprocessing
import os
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any, Iterable, Sequence

from tqdm.auto import tqdm

from baselines.learners import LEARNERS, learner_spec
from mining_env.config import PRESETS as ENV_PRESETS
from mining_env.config import rung_of
from moiim.run import directory
from moiim.run.storage import write_json_atomic

_log = logging.getLogger("leaderboard")

DONE = "sweep.json"
"""Written into a run directory once its learner has returned: ``{"frames_asked": F, "frames": played}``."""
RAY_RETRIES = 3
"""Ray retries of a run whose worker died (each retry resumes from the run's checkpoint)."""


@dataclasses.dataclass(frozen=True)
class RunSpec:
    """One run of a sweep."""

    learner: str
    preset: str
    seed: int
    frames: int
    checkpoint_every: int | None = None
    """Generations between checkpoints; ``None``: the learner preset's."""

    def __post_init__(self) -> None:
        if self.learner not in LEARNERS:
            raise ValueError(f"learner={self.learner!r} is unknown; expected one of {', '.join(LEARNERS)}")
        if self.preset not in ENV_PRESETS:
            raise ValueError(f"preset={self.preset!r} is unknown; expected one of {sorted(ENV_PRESETS)}")
        starts_from = LEARNERS[self.learner].starts_from
        if starts_from is not None and rung_of(self.preset) not in starts_from:
            raise ValueError(f"preset={self.preset!r} is invalid for {self.learner}, which starts from a lower rung's "
                             f"run; expected a preset of the rungs {', '.join(starts_from)}")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed={self.seed!r} is invalid; expected an integer >= 0")
        if not isinstance(self.frames, int) or self.frames < 1:
            raise ValueError(f"frames={self.frames!r} is invalid; expected an integer >= 1")
        if self.checkpoint_every is not None and (not isinstance(self.checkpoint_every, int)
                                                  or self.checkpoint_every < 1):
            raise ValueError(f"checkpoint_every={self.checkpoint_every!r} is invalid; expected None or an integer "
                             ">= 1")

    def directory(self, root: str | Path) -> Path:
        return Path(root) / self.preset / self.learner / f"seed{self.seed}"

    def config(self, root: str | Path | None = None):
        """The learner's config of this run: its preset for ``self.preset``, this seed and these frames; a learner
        that starts from another run (``LearnerSpec.starts_from``) starts from that run under ``root``, which
        must have finished."""
        control = {"seed": self.seed, "total_frames": self.frames}
        if self.checkpoint_every is not None:
            control["checkpoint_every"] = self.checkpoint_every
        spec = learner_spec(self.learner)
        if spec.starts_from is not None:
            learner, rung = spec.starts_from[rung_of(self.preset)]
            earlier = RunSpec(learner, rung + self.preset.removeprefix(rung_of(self.preset)), self.seed, 1)
            if root is None or not (earlier.directory(root) / DONE).exists():
                raise ValueError(f"{self.learner} on {self.preset} seed {self.seed} starts from {learner}'s run on "
                                 f"{earlier.preset}, which has not finished under {root}; sweep it first")
            control["init_from"] = str(earlier.directory(root))
        return spec.preset(self.preset, **control)


def grid(learners: Iterable[str], presets: Iterable[str], seeds: Iterable[int], frames: int,
         checkpoint_every: int | None = None) -> list[RunSpec]:
    return [RunSpec(learner, preset, seed, frames, checkpoint_every)
            for preset, learner, seed in itertools.product(presets, learners, seeds)]


def is_done(spec: RunSpec, root: str | Path) -> bool:
    """Whether the run has already played ``spec.frames`` (its learner returned for at least that budget)."""
    path = spec.directory(root) / DONE
    return path.exists() and json.loads(path.read_text())["frames_asked"] >= spec.frames


def run_one(spec: RunSpec, root: str) -> dict[str, Any]:
    """Train one run to ``spec.frames`` (or skip it if done), in this process, on one torch thread. Returns
    ``{"run", "status" ("done" or "skipped"), "frames", "seconds"}``."""
    import torch

    out = spec.directory(root)
    if is_done(spec, root):
        return {"run": str(out), "status": "skipped", "frames": played_frames(out), "seconds": 0.0}
    torch.set_num_threads(1)
    started = time.perf_counter()
    learner_spec(spec.learner).train(spec.config(root), out, resume=True, progress=False)
    write_json_atomic(out / DONE, {"frames_asked": spec.frames, "frames": played_frames(out)})
    return {"run": str(out), "status": "done", "frames": played_frames(out), "seconds": time.perf_counter() - started}


def played_frames(out: Path) -> int:
    """The frames of the last row of the run's ``metrics.csv``."""
    import pandas as pd

    return int(pd.read_csv(out / directory.METRICS, usecols=["frames"])["frames"].iloc[-1])


def sweep(specs: Sequence[RunSpec], root: str | Path, workers: int = 1, ray_address: str | None = None,
          progress: bool = True) -> list[dict[str, Any]]:
    """Run every spec not done yet, ``workers`` at a time locally, or as Ray tasks on ``ray_address``
    (``"auto"``: the cluster this machine belongs to; ``"local"``: start one here). Returns ``run_one``'s
    results in the order of ``specs``."""
    root = str(Path(root).resolve())  # the same directory in every worker process, local or on a Ray node
    if workers < 1:
        raise ValueError(f"workers={workers!r} is invalid; expected an integer >= 1")
    todo = [spec for spec in specs if not is_done(spec, root)]
    _log.info("sweep: %d runs, %d done already, %d to run in %s", len(specs), len(specs) - len(todo), len(todo),
              root)
    results = {spec: {"run": str(spec.directory(root)), "status": "skipped", "frames": played_frames(
        spec.directory(root)), "seconds": 0.0} for spec in specs if spec not in todo}
    bar = tqdm(total=sum(spec.frames for spec in todo), unit="frame", unit_scale=True, disable=not progress,
               desc="sweep", dynamic_ncols=True)
    for spec, result in (_ray(todo, root, ray_address) if ray_address else _local(todo, root, workers)):
        results[spec] = result
        bar.update(spec.frames)
        bar.set_postfix_str(f"{spec.preset}/{spec.learner}/seed{spec.seed}: {result['frames']} frames")
    bar.close()
    failed = [result for result in results.values() if result["status"] == "failed"]
    if failed:
        raise RuntimeError(f"{len(failed)} of {len(specs)} runs failed: " + "; ".join(
            f"{result['run']}: {result['error']}" for result in failed))
    return [results[spec] for spec in specs]


def _local(specs: Sequence[RunSpec], root: str, workers: int):
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=context, max_tasks_per_child=1) as pool:
        pending = {pool.submit(run_one, spec, root): spec for spec in specs}
        while pending:
            finished, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in finished:
                spec = pending.pop(future)
                yield spec, _outcome(spec, root, future.result)


def _outcome(spec: RunSpec, root: str, result) -> dict[str, Any]:
    """``result()``'s value, or a ``failed`` record of what it raised."""
    try:
        return result()
    except Exception as error:  # noqa: BLE001 -- one failed run must not stop the others; sweep() raises after
        _log.error("sweep: %s failed: %r", spec.directory(root), error)
        return {"run": str(spec.directory(root)), "status": "failed", "frames": 0, "seconds": 0.0,
                "error": repr(error)}


def _ray(specs: Sequence[RunSpec], root: str, address: str):
    try:
        import ray
    except ImportError as error:
        raise ImportError("--ray needs Ray: pip install 'cooperative-mining[ray]' (the ray extra)") from error
    if not ray.is_initialized():
        if address == "local":
            # Ray nices its workers (15) so that they yield to other work on the machine; here they are the work,
            # and on a busy machine a niced run went 50 times slower.
            os.environ.setdefault("RAY_worker_niceness", "0")
        ray.init(address=None if address == "local" else address, include_dashboard=False,
                 log_to_driver=False)
    task = ray.remote(num_cpus=1, max_calls=1, max_retries=RAY_RETRIES, retry_exceptions=False)(run_one)
    pending = {task.remote(spec, root): spec for spec in specs}
    while pending:
        finished, _ = ray.wait(list(pending), num_returns=1)
        for ref in finished:
            spec = pending.pop(ref)
            yield spec, _outcome(spec, root, lambda: ray.get(ref))
