"""``python -m baselines train moaim|mrl``: the run directory, kill -9 and --resume to the uninterrupted run's files."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
import torch

from baselines.__main__ import main
from baselines.learners import LEARNERS
from moiim.run.directory import FRONT_COLUMNS, METRIC_COLUMNS
from moiim.run.loop import train
from moiim.run.storage import load_checkpoint, write_json_atomic

ROOT = Path(__file__).resolve().parents[2]
CLI_ENV = {**os.environ, "PYTHONPATH": str(ROOT)}
SCORING = {"coupling": 1, "presence_only": True}
TINY = {"moaim": {"population_size": 4, "n_elites": 1, "island_population": 3, "rollout_episodes": 2,
                  "ppo_epochs": 1, "ppo_minibatches": 1, "migration_period": 3, "init_scale": 10.0},
        "mrl": {"rollout_episodes": 2, "ppo_epochs": 1, "ppo_minibatches": 1, "init_scale": 10.0}}
FRAMES = {"moaim": 9_000, "mrl": 9 * 450}  # about 8 and exactly 9 generations


def tiny(algorithm, **changes):
    return LEARNERS[algorithm].preset("c3", env_overrides=tuple(SCORING.items()), checkpoint_every=1,
                                      **{**TINY[algorithm], "total_frames": FRAMES[algorithm], **changes})


def comparable(metrics: pd.DataFrame) -> pd.DataFrame:
    return metrics.drop(columns=["wall_seconds"])


def cli(algorithm, out: Path) -> list[str]:
    return [sys.executable, "-m", "baselines", "train", algorithm, "--out", str(out), "--resume", "--quiet"]


@pytest.mark.parametrize("algorithm", ["moaim", "mrl"])
def test_resume_after_sigkill_equals_an_uninterrupted_run(tmp_path, algorithm):
    config = tiny(algorithm)
    reference = tmp_path / "reference"
    spec = LEARNERS[algorithm]
    expected = train(spec.learner, config, reference, progress=False)
    killed = tmp_path / "killed"
    write_json_atomic(killed / "config.json", {"algorithm": algorithm, **config.to_dict()})
    process = subprocess.Popen(cli(algorithm, killed), env=CLI_ENV, cwd=ROOT)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and process.poll() is None:
        if (killed / "metrics.csv").exists() and len(pd.read_csv(killed / "metrics.csv")) >= 3:
            break
        time.sleep(0.02)
    assert process.poll() is None, "the run ended before it could be killed"
    process.send_signal(signal.SIGKILL)
    process.wait()
    assert 3 <= len(pd.read_csv(killed / "metrics.csv")) < len(expected)
    assert not (killed / "pareto_front.csv").exists()
    subprocess.run(cli(algorithm, killed), env=CLI_ENV, cwd=ROOT, check=True, timeout=300, capture_output=True)
    pd.testing.assert_frame_equal(comparable(pd.read_csv(killed / "metrics.csv")), comparable(expected),
                                  check_dtype=False)
    names = ["pareto_front.csv", "config.json"] + (["lineage.csv"] if algorithm == "moaim" else [])
    for name in names:
        assert (killed / name).read_bytes() == (reference / name).read_bytes(), name
    a, b = (torch.load(d / "pareto_teams.pt", weights_only=True) for d in (killed, reference))
    assert all(torch.equal(a[key], b[key]) for key in a)
    state, same = (load_checkpoint(d / "checkpoint.pt")["learner"] for d in (killed, reference))
    assert state["rng"] == same["rng"]
    if algorithm == "moaim":  # every policy's weights and every island's PPO value network, exactly
        assert torch.equal(state["registry"]["storage"], same["registry"]["storage"])
        assert all(torch.equal(x["policy"][k], y["policy"][k])
                   for x, y in zip(state["islands"], same["islands"]) for k in x["policy"])
    else:  # every policy, value network and Adam moment
        for x, y in zip(sum(state["models"], []), sum(same["models"], [])):
            assert all(torch.equal(x["policy"][k], y["policy"][k]) for k in x["policy"])
            assert torch.equal(x["optimizer"]["state"][1]["exp_avg_sq"], y["optimizer"]["state"][1]["exp_avg_sq"])


@pytest.mark.parametrize("algorithm", ["moaim", "mrl"])
def test_the_run_directory_of_the_protocol(tmp_path, algorithm, capsys):
    out = tmp_path / "run"
    flags = sum((["--set", f"{k}={json.dumps(v)}"] for k, v in TINY[algorithm].items()), [])
    flags += sum((["--env", f"{k}={json.dumps(v)}"] for k, v in SCORING.items()), [])
    assert main(["train", algorithm, "--out", str(out), "--frames", "1500", "--quiet", *flags]) == 0
    assert f"{algorithm}, " in capsys.readouterr().out
    files = ["config.json", "metrics.csv", "pareto_front.csv", "pareto_teams.pt", "checkpoint.pt", "training.png"]
    for name in files + (["lineage.csv"] if algorithm == "moaim" else []):
        assert (out / name).stat().st_size > 0, name
    assert json.loads((out / "config.json").read_text())["algorithm"] == algorithm
    metrics = pd.read_csv(out / "metrics.csv")
    assert tuple(metrics.columns[:len(METRIC_COLUMNS)]) == METRIC_COLUMNS and "front_size" in metrics
    assert metrics["frames"].iloc[-1] >= 1500 and metrics["frames"].is_monotonic_increasing
    front = pd.read_csv(out / "pareto_front.csv")
    assert tuple(front.columns) == FRONT_COLUMNS
    teams = torch.load(out / "pareto_teams.pt", weights_only=True)
    assert teams["vectors"].shape[:2] == teams["classes"].shape == (len(front), 16)
    if algorithm == "moaim":
        lineage = pd.read_csv(out / "lineage.csv")
        assert {"init", "mutation+ppo"} <= set(lineage["origin"])
        assert (lineage.loc[lineage["origin"] == "mutation+ppo", "parents"].astype(str).str.count(";") == 0).all()
        assert {f"mu_rover_mainland{m}" for m in range(3)} <= set(metrics.columns)
    else:
        assert {f"mu_refiner_island{i}" for i in range(3)} <= set(metrics.columns)
    with pytest.raises(ValueError, match="another config"):
        train(LEARNERS[algorithm].learner, tiny(algorithm, seed=9), out, resume=True, progress=False)
