"""leaderboard.sweep: a tiny grid through local processes and a local Ray cluster, killed and re-run.

Every comparison is of the files a run writes (``metrics.csv`` but for its wall-clock column, and
``pareto_front.csv``) and of the scores ``leaderboard.score`` computes from them, never of wall time.
"""

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from baselines.evolution import NSGA2Config
from leaderboard.score import score_runs, sweep_runs
from leaderboard.states import load_states
from leaderboard.sweep import DONE, RunSpec, grid, is_done, sweep
from moiim.config import PRESETS

PRESET = "c1"  # the small rung: runs of a few generations take seconds
GRID = dict(learners=["random-search", "nsga2"], presets=[PRESET], seeds=[0, 1], frames=3000)
LONG = RunSpec("nsga2", PRESET, 0, 16_000, checkpoint_every=2)
"""A run long enough to be killed midway, checkpointed every other generation."""


@pytest.fixture(scope="module")
def states_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("states")
    for seed in GRID["seeds"]:
        load_states(PRESET, seed, root)
    return root


def _files(run_dir: Path) -> dict[str, pd.DataFrame]:
    metrics = pd.read_csv(run_dir / "metrics.csv").drop(columns="wall_seconds")
    return {"metrics": metrics, "front": pd.read_csv(run_dir / "pareto_front.csv")}


def _assert_same_runs(a: Path, b: Path) -> None:
    for name, table in _files(a).items():
        pd.testing.assert_frame_equal(table, _files(b)[name], obj=f"{a} vs {b}: {name}")


def _scores(root: Path, states_root: Path) -> pd.DataFrame:
    runs = score_runs(sweep_runs(root), references=False, states_root=states_root).runs
    return runs.drop(columns=["wall_seconds", "run"])


def _wait_for(condition, timeout: float = 120.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise TimeoutError("the sweep did not get there in time")
        time.sleep(0.05)


def _generations(run_dir: Path) -> int:
    try:
        return len(pd.read_csv(run_dir / "metrics.csv"))
    except (FileNotFoundError, pd.errors.EmptyDataError):
        return 0


def _checkpointed_midway(run_dir: Path) -> bool:
    return (run_dir / "checkpoint.pt").exists() and _generations(run_dir) >= 5


def _assert_resumed(before: pd.DataFrame, run_dir: Path) -> None:
    """The rows up to the last checkpoint before the kill are the ones written then, wall time included: the rerun
    resumed from the checkpoint instead of starting again (which would write the same frames at other times)."""
    kept = len(before) - LONG.checkpoint_every
    assert kept >= 3, "killed too early to tell a resume from a restart"
    pd.testing.assert_frame_equal(pd.read_csv(run_dir / "metrics.csv").iloc[:kept], before.iloc[:kept])


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory):
    root = tmp_path_factory.mktemp("local")
    results = sweep(grid(**GRID), root, workers=2, progress=False)
    return root, results


def test_a_local_sweep_runs_every_cell_and_a_rerun_skips_them(local_sweep, tmp_path):
    root, results = local_sweep
    root = Path(shutil.copytree(root, tmp_path / "copy"))  # extended below; the Ray test compares with the original
    specs = grid(**GRID)
    assert [r["status"] for r in results] == ["done"] * 4
    assert all(is_done(spec, root) for spec in specs)
    assert [r["status"] for r in sweep(specs, root, progress=False)] == ["skipped"] * 4
    # A larger budget is not done: the run is extended from its checkpoint, and the rows it had stay.
    longer = RunSpec("nsga2", PRESET, 0, 6000)
    assert not is_done(longer, root)
    before = pd.read_csv(longer.directory(root) / "metrics.csv")
    assert sweep([longer], root, progress=False)[0]["frames"] >= 6000
    after = pd.read_csv(longer.directory(root) / "metrics.csv")
    pd.testing.assert_frame_equal(after.iloc[:len(before)], before)
    assert is_done(longer, root) and len(after) > len(before)


def test_a_failed_run_is_named_after_the_others_have_finished(tmp_path):
    good, bad = RunSpec("random-search", PRESET, 0, 3000), RunSpec("random-search", PRESET, 1, 3000)
    bad.directory(tmp_path).mkdir(parents=True)
    (bad.directory(tmp_path) / "checkpoint.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(RuntimeError, match=r"1 of 2 runs failed: .*seed1"):
        sweep([good, bad], tmp_path, workers=2, progress=False)
    assert is_done(good, tmp_path) and not is_done(bad, tmp_path)


def test_a_sweep_killed_midway_and_rerun_writes_the_files_of_one_never_killed(tmp_path):
    command = [sys.executable, "-m", "leaderboard", "sweep", "--learners", LONG.learner, "--presets", PRESET,
               "--seeds", "0", "--frames", str(LONG.frames), "--checkpoint-every", str(LONG.checkpoint_every),
               "--quiet", "--root"]
    killed = tmp_path / "killed"
    run_dir = LONG.directory(killed)
    process = subprocess.Popen([*command, str(killed)], start_new_session=True, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
    try:
        _wait_for(lambda: _checkpointed_midway(run_dir) or process.poll() is not None)
    finally:
        os.killpg(process.pid, signal.SIGKILL)  # the sweep and its worker process, as a lost machine would
        process.wait()
    assert not (run_dir / DONE).exists(), "the run finished before it could be killed; make LONG longer"
    before = pd.read_csv(run_dir / "metrics.csv")
    subprocess.run([*command, str(killed)], check=True, capture_output=True)
    _assert_resumed(before, run_dir)
    whole = tmp_path / "whole"
    sweep([LONG], whole, progress=False)
    _assert_same_runs(run_dir, LONG.directory(whole))


@pytest.mark.filterwarnings("ignore::DeprecationWarning")
def test_ray_gives_the_local_scores_and_retries_a_killed_worker(local_sweep, states_root, tmp_path):
    ray = pytest.importorskip("ray", reason="the ray extra (pip install -e '.[ray]') runs the sweep on Ray")
    psutil = pytest.importorskip("psutil")
    try:  # the first sweep starts a local Ray instance, the second finds it running
        root, _ = local_sweep
        on_ray = tmp_path / "ray"
        assert [r["status"] for r in sweep(grid(**GRID), on_ray, ray_address="local", progress=False)] == \
            ["done"] * 4
        pd.testing.assert_frame_equal(_scores(on_ray, states_root), _scores(root, states_root))

        # A worker killed mid-run: Ray retries the task, which resumes from the run's checkpoint.
        killed = tmp_path / "ray-killed"
        finished = {}
        thread = threading.Thread(target=lambda: finished.update(
            results=sweep([LONG], killed, ray_address="local", progress=False)))
        thread.start()
        _wait_for(lambda: _checkpointed_midway(LONG.directory(killed)))
        workers = [p for p in psutil.process_iter(["cmdline"]) if "ray::run_one" in " ".join(p.info["cmdline"] or [])]
        assert workers, "no Ray worker is running the task"
        for worker in workers:
            worker.kill()
        before = pd.read_csv(LONG.directory(killed) / "metrics.csv")
        thread.join(timeout=300)
        assert not thread.is_alive() and finished["results"][0]["status"] == "done"
        _assert_resumed(before, LONG.directory(killed))
        whole = tmp_path / "whole"
        sweep([LONG], whole, progress=False)
        _assert_same_runs(LONG.directory(killed), LONG.directory(whole))
    finally:
        ray.shutdown()


def test_run_specs_name_the_bad_field():
    with pytest.raises(ValueError, match="learner='ppo' is unknown"):
        RunSpec("ppo", "c3", 0, 10)
    with pytest.raises(ValueError, match="preset='c9' is unknown"):
        RunSpec("nsga2", "c9", 0, 10)
    with pytest.raises(ValueError, match="seed=-1 is invalid"):
        RunSpec("nsga2", "c3", -1, 10)
    with pytest.raises(ValueError, match="frames=0 is invalid"):
        RunSpec("nsga2", "c3", 0, 0)
    with pytest.raises(ValueError, match="preset='c1-wholemap' is invalid for ippo-curriculum, which starts from a "
                                         "lower rung's run; expected a preset of the rungs c2, c3, c4"):
        RunSpec("ippo-curriculum", "c1-wholemap", 0, 10)
    with pytest.raises(ValueError, match="workers=0 is invalid"):
        sweep([], "unused", workers=0)
    assert np.array_equal([s.seed for s in grid(["nsga2"], ["c3"], [3, 1], 10)], [3, 1])


def test_a_run_spec_is_its_learners_config_of_the_preset_with_its_seed_and_frames():
    tuned = RunSpec("moiim-tuned", "c3", 2, 10_000).config()
    assert tuned == PRESETS["tuned-c3"].replace(seed=2, total_frames=10_000)
    assert RunSpec("moiim-uniform", "c4-wholemap", 0, 10).config() == \
        PRESETS["paper-c4-wholemap"].replace(sampling="uniform", total_frames=10)
    assert RunSpec("nsga2", "c1", 1, 10, checkpoint_every=3).config() == \
        NSGA2Config(env_preset="c1", seed=1, total_frames=10, checkpoint_every=3)


@pytest.mark.parametrize("learner, preset, earlier", [
    ("ippo-curriculum", "c4-wholemap", "c1-wholemap/ippo"),
    ("ippo-ladder-entropy1e-4", "c2", "c1/ippo"),
    ("ippo-ladder-entropy1e-4", "c3-wholemap", "c2-wholemap/ippo-ladder-entropy1e-4"),
    ("ippo-ladder-entropy1e-4", "c4", "c3/ippo-ladder-entropy1e-4")])
def test_a_run_that_starts_from_another_finds_it_on_its_rung_below_in_its_family(tmp_path, learner, preset, earlier):
    start = tmp_path / earlier / "seed3"
    start.mkdir(parents=True)
    spec = RunSpec(learner, preset, 3, 10)
    with pytest.raises(ValueError, match=f"starts from .* on {earlier.split('/')[0]}, which has not finished"):
        spec.config(tmp_path)
    (start / DONE).write_text(json.dumps({"frames_asked": 1, "frames": 1}))
    assert spec.config(tmp_path).init_from == str(start)
