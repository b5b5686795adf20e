"""``python -m baselines train LEARNER``: the run directory every learner writes, kill -9 and --resume, the flags."""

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
from mining_env.config import PRESETS as ENV_PRESETS
from moiim.run.config import field_docs
from moiim.run.directory import FRONT_COLUMNS, METRIC_COLUMNS
from moiim.run.loop import train
from moiim.run.storage import load_checkpoint, write_json_atomic

ROOT = Path(__file__).resolve().parents[2]
CLI_ENV = {**os.environ, "PYTHONPATH": str(ROOT)}
SCORING = {"coupling": 1, "presence_only": True}
TINY = {"nsga2": {"population_size": 4, "init_scale": 10.0}, "spea2": {"population_size": 4, "init_scale": 10.0},
        "random-search": {"batch_size": 4, "init_scale": 10.0}}
FRAMES_PER_GENERATION = 4 * 50
FIXED_GENERATIONS = [name for name in LEARNERS if name in TINY]
"""The learners whose generations are 4 episodes here; MO-AIM's and MRL's runs are tested in test_moaim_mrl_cli."""


def tiny(algorithm, **changes):
    return LEARNERS[algorithm].preset("c3", env_overrides=tuple(SCORING.items()), checkpoint_every=1,
                                      **{**TINY[algorithm], **changes})


def comparable(metrics: pd.DataFrame) -> pd.DataFrame:
    return metrics.drop(columns=["wall_seconds"])


def kill_after_rows(algorithm, config, out: Path, rows: int) -> list[str]:
    """Start ``python -m baselines train ALGO --resume`` on ``config`` in ``out``, SIGKILL it once ``metrics.csv``
    has ``rows`` rows; returns the command, to resume it with."""
    write_json_atomic(out / "config.json", {"algorithm": algorithm, **config.to_dict()})
    command = [sys.executable, "-m", "baselines", "train", algorithm, "--out", str(out), "--resume", "--quiet"]
    process = subprocess.Popen(command, env=CLI_ENV, cwd=ROOT)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and process.poll() is None:
        if (out / "metrics.csv").exists() and len(pd.read_csv(out / "metrics.csv")) >= rows:
            break
        time.sleep(0.02)
    assert process.poll() is None, "the run ended before it could be killed"
    process.send_signal(signal.SIGKILL)
    process.wait()
    return command


@pytest.mark.parametrize("algorithm", FIXED_GENERATIONS)
def test_resume_after_sigkill_equals_an_uninterrupted_run(tmp_path, algorithm):
    # random search's batches are fast: more of them, so that the kill comes well before the end under any load
    generations = 25 if algorithm == "random-search" else 12
    config = tiny(algorithm, total_frames=generations * FRAMES_PER_GENERATION)
    reference = train(LEARNERS[algorithm].learner, config, tmp_path / "reference", progress=False)
    killed = tmp_path / "killed"
    command = kill_after_rows(algorithm, config, killed, 4)
    assert 4 <= len(pd.read_csv(killed / "metrics.csv")) < len(reference)
    assert not (killed / "pareto_front.csv").exists()
    subprocess.run(command, env=CLI_ENV, cwd=ROOT, check=True, timeout=300, capture_output=True)
    pd.testing.assert_frame_equal(comparable(pd.read_csv(killed / "metrics.csv")), comparable(reference),
                                  check_dtype=False)
    for name in ("pareto_front.csv", "config.json"):
        assert (killed / name).read_bytes() == (tmp_path / "reference" / name).read_bytes(), name
    a, b = (torch.load(d / "pareto_teams.pt", weights_only=True) for d in (killed, tmp_path / "reference"))
    assert all(torch.equal(a[key], b[key]) for key in a)
    state, same = (load_checkpoint(d / "checkpoint.pt")["learner"] for d in (killed, tmp_path / "reference"))
    if "X" in state:  # pymoo's population and generator, exactly
        assert torch.equal(state["X"], same["X"]) and state["random_state"] == same["random_state"]
        assert state["survival"].keys() == same["survival"].keys()  # SPEA2's normalisation bounds
        assert all(torch.equal(state["survival"][key], same["survival"][key]) for key in state["survival"])


@pytest.mark.parametrize("algorithm", FIXED_GENERATIONS)
def test_every_learner_writes_the_run_directory_of_the_protocol(tmp_path, algorithm):
    train(LEARNERS[algorithm].learner, tiny(algorithm, total_frames=3 * FRAMES_PER_GENERATION), tmp_path,
          progress=False)
    for name in ("config.json", "metrics.csv", "pareto_front.csv", "pareto_teams.pt", "checkpoint.pt",
                 "training.png"):
        assert (tmp_path / name).stat().st_size > 0, name
    assert json.loads((tmp_path / "config.json").read_text())["algorithm"] == algorithm
    metrics = pd.read_csv(tmp_path / "metrics.csv")
    assert tuple(metrics.columns[:len(METRIC_COLUMNS)]) == METRIC_COLUMNS
    front = pd.read_csv(tmp_path / "pareto_front.csv")
    assert tuple(front.columns) == FRONT_COLUMNS
    assert front["phi0_norm"].is_monotonic_increasing and front["phi1_norm"].is_monotonic_decreasing
    teams = torch.load(tmp_path / "pareto_teams.pt", weights_only=True)
    assert teams["vectors"].shape[:2] == teams["classes"].shape == (len(front), 16)
    load_checkpoint(tmp_path / "checkpoint.pt")  # weights-only
    with pytest.raises(FileExistsError):
        train(LEARNERS[algorithm].learner, tiny(algorithm, total_frames=3 * FRAMES_PER_GENERATION), tmp_path,
              progress=False)
    with pytest.raises(ValueError, match="another config"):
        train(LEARNERS[algorithm].learner, tiny(algorithm, total_frames=4 * FRAMES_PER_GENERATION, seed=9),
              tmp_path, resume=True, progress=False)


def test_every_config_field_has_a_docstring_and_every_learner_plays_every_environment_preset():
    import dataclasses

    for name, spec in LEARNERS.items():
        docs = field_docs(spec.config)
        assert {f.name for f in dataclasses.fields(spec.config)} <= set(docs), name
        for env_preset in ENV_PRESETS:
            config = spec.preset(env_preset)
            assert isinstance(config, spec.config) and config.env_preset == env_preset, (name, env_preset)


def test_any_mining_env_preset_plays(monkeypatch):
    from mining_env import config as env_config

    monkeypatch.setitem(env_config.PRESETS, "rung", env_config.PRESETS["c3"].replace(coupling=2))
    assert LEARNERS["nsga2"].preset("rung").env_config().coupling == 2
    with pytest.raises(ValueError, match="preset='nope' is unknown"):
        LEARNERS["spea2"].preset("nope")


def test_help_lists_every_learner_and_its_fields(capsys):
    with pytest.raises(SystemExit):
        main(["train", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for name in LEARNERS:
        assert f"{name}:" in text
    assert "moaim: MO-AIM" in text and "mrl: MRL" in text and "c4-wholemap" in text
    assert "population_size = 20" in text and "batch_size = 64" in text and "[A" in text
    assert "immigrants = 0" in text  # MOI-IM's TrainConfig, listed once for its five learners


@pytest.mark.parametrize("argv, words", [
    (["train", "moaim", "--mu", "1,1,1"], "not to moaim"), (["train", "mrl", "--set", "n_islands=0"], "n_islands=0"),
    (["train", "nsga2", "--preset", "c9"], "preset='c9' is unknown"),
    (["train", "nsga2", "--mu", "1,2"], "three non-negative weights"),
    (["train", "nsga2", "--mu", "1,1,1", "--mu-from", "x"], "not allowed with"),
    (["train", "random-search", "--mu", "1,1,1"], "not to random-search"),
    (["train", "nsga2", "--mu-from", "/nowhere"], "does not exist"),
    (["train", "spea2", "--set", "population_size=1"], "SPEA2Config.population_size=1"),
    (["train", "spea2", "--set", "no_such=1"], "no such field"),
    (["train", "spea2", "--env", "coupling=0"], "MiningConfig.coupling=0"),
    (["train", "random-search", "--checkpoint-minutes", "-1"], "checkpoint_minutes")])
def test_bad_flags_are_usage_errors_that_say_why(tmp_path, capsys, argv, words):
    with pytest.raises(SystemExit) as stop:
        main([*argv, "--out", str(tmp_path / "run"), "--quiet"])
    assert stop.value.code == 2 and words in " ".join(capsys.readouterr().err.split())
    assert not (tmp_path / "run").exists()


def test_cli_trains_resumes_and_refuses_flags_that_contradict_the_run(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "spea2", "--out", str(out), "--seed", "2", "--mu", "2,1,1", "--set", "population_size=3",
                 "--frames", "300", "--quiet", *sum((["--env", f"{k}={json.dumps(v)}"] for k, v in SCORING.items()),
                                                    [])]) == 0
    assert "300 frames (asked 300: a run ends at a whole generation)" in capsys.readouterr().out
    stored = json.loads((out / "config.json").read_text())
    assert (stored["seed"], stored["mu"], stored["population_size"]) == (2, [0.5, 0.25, 0.25], 3)
    for flags, conflict in ((["--seed", "3"], "--seed"), (["--preset", "c4"], "--preset"),
                            (["--mu", "1,1,1"], "--mu"), (["--env", "presence_only=false"], "--env")):
        with pytest.raises(SystemExit) as stop:
            main(["train", "spea2", "--out", str(out), "--resume", "--frames", "450", *flags])
        assert stop.value.code == 2 and conflict in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["train", "nsga2", "--out", str(out), "--resume"])
    assert "holds a run of spea2" in capsys.readouterr().err
    # the flags it was started with agree with it; --frames extends it
    assert main(["train", "spea2", "--out", str(out), "--resume", "--frames", "450", "--seed", "2", "--preset", "c3",
                 "--set", "population_size=3", "--quiet"]) == 0
    assert pd.read_csv(out / "metrics.csv")["frames"].iloc[-1] == 450
