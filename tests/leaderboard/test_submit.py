"""``python -m leaderboard submit`` as an adversary tries it: real short runs, each copy changed in one way. Every
refusal is one line on stderr with exit status 2, no traceback, and leaves the stored results as they were."""

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch

from baselines.__main__ import main as baselines_main
from leaderboard.score import curve_rows
from leaderboard.validate import SubmissionError, validate_run
from moiim.__main__ import main as moiim_main

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    assert moiim_main(["train", "--preset", "demo", "--frames", "5000", "--out", str(root / "moiim"), "--quiet"]) == 0
    assert baselines_main(["train", "random-search", "--preset", "c1", "--seed", "2", "--frames", "5000",
                           "--set", "init_scale=10", "--out", str(root / "search"), "--quiet"]) == 0
    return root


@pytest.fixture
def moiim(runs, tmp_path):
    return shutil.copytree(runs / "moiim", tmp_path / "moiim", ignore=shutil.ignore_patterns("checkpoint.pt"))


@pytest.fixture
def search(runs, tmp_path):
    return shutil.copytree(runs / "search", tmp_path / "search")


def cli(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", *args], cwd=cwd, env=ENV, capture_output=True, text=True,
                          timeout=300)


def refused(run: subprocess.CompletedProcess, words: str) -> None:
    """Exit status 2, one line on stderr that says ``words``, no traceback."""
    lines = run.stderr.strip().splitlines()
    assert run.returncode == 2 and "Traceback" not in run.stderr, run.stderr[-3000:]
    assert len(lines) == 1 or lines[0].startswith("usage:"), run.stderr[-3000:]
    assert words in lines[-1], lines[-1]


def submit(run_dir: Path, results: Path, *extra: str) -> subprocess.CompletedProcess:
    return cli("leaderboard", "submit", str(run_dir), "--learner", "mine", "--results", str(results), *extra)


def forge_curve(run: Path) -> None:
    """Claim a perfect best team at every row from 1,000 to 1,500,000 frames, the budget set to match."""
    metrics = pd.read_csv(run / "metrics.csv")
    frames = np.linspace(1000, 1_500_000, len(metrics)).round().astype(int)
    metrics = metrics.assign(frames=frames, best_refined_fraction=1.0, best_phi0_normalised=1.0,
                             best_phi1_normalised=1.0, hypervolume=1.21)
    metrics.to_csv(run / "metrics.csv", index=False)
    config = json.loads((run / "config.json").read_text())
    (run / "config.json").write_text(json.dumps(config | {"total_frames": 1_500_000}))


# -- what a run claims is what its teams replay -------------------------------------------------------------------
def test_the_runs_the_learners_write_replay_to_what_they_say(moiim, search):
    for run in (moiim, search):
        assert "replayed" in validate_run(run).replayed


def test_a_forged_curve_is_refused_by_the_replay_of_its_best_team(moiim, tmp_path):
    forge_curve(moiim)
    refused(submit(moiim, tmp_path / "results"), "metrics.csv row 3 claims best_refined_fraction = 1, but the best "
                                                  "team (best_vectors) refines 0")
    assert not (tmp_path / "results").exists()


def test_a_forged_front_is_refused_by_the_replay_of_its_teams(moiim, tmp_path):
    forge_curve(moiim)
    front = pd.read_csv(moiim / "pareto_front.csv")
    config = json.loads((moiim / "config.json").read_text())
    from mining_env.config import fitness_bounds, layout_for_seed, make_config

    env = make_config(config["env_preset"], layout_seed=config["seed"])
    bounds = fitness_bounds(layout_for_seed(env), env)
    front.iloc[:1].assign(phi0=bounds[0], phi1=bounds[1], phi0_norm=1.0, phi1_norm=1.0, refined_fraction=1.0) \
        .to_csv(moiim / "pareto_front.csv", index=False)
    teams = torch.load(moiim / "pareto_teams.pt", weights_only=True)
    torch.save({key: value[:1] if key in ("classes", "vectors", "ids") else value for key, value in teams.items()},
               moiim / "pareto_teams.pt")
    refused(submit(moiim, tmp_path / "results"), f"pareto_front.csv row 1 says phi0 = {float(bounds[0])!r}, but its "
                                                  "team in pareto_teams.pt replays to 0")


def test_a_best_team_swapped_for_another_is_refused(search, tmp_path):
    teams = torch.load(search / "pareto_teams.pt", weights_only=True)
    torch.save({**teams, "best_vectors": torch.zeros_like(teams["best_vectors"])}, search / "pareto_teams.pt")
    refused(submit(search, tmp_path / "results"), "claims best_refined_fraction = 0.125, but the best team")


# -- the budget is the run's ----------------------------------------------------------------------------------------
def test_rows_past_the_configs_own_budget_are_refused(search, tmp_path):
    metrics = pd.read_csv(search / "metrics.csv").iloc[:2].assign(frames=[3200, 1_499_999])
    metrics.to_csv(search / "metrics.csv", index=False)
    config = json.loads((search / "config.json").read_text())
    assert config["total_frames"] == 5000
    refused(submit(search, tmp_path / "results"), "metrics.csv column 'frames' row 2 is 1499999, 1494999 past the "
                                                   "budget of 5000; expected at most one generation past it")


def test_a_last_row_of_a_trillion_frames_is_refused_and_a_curve_has_a_point_a_row_at_most(search, tmp_path):
    metrics = pd.read_csv(search / "metrics.csv")
    metrics.assign(frames=[*metrics["frames"][:-1], 10 ** 12]).to_csv(search / "metrics.csv", index=False)
    refused(submit(search, tmp_path / "results"), "row 2 is 1000000000000")
    curve = curve_rows(pd.DataFrame({"frames": [3200, 10 ** 12], "best_refined_fraction": [0.0, 0.5]}), {})
    assert len(curve) <= 3


def test_a_budget_beyond_the_leaderboards_enters_only_under_a_label(search, tmp_path):
    config = json.loads((search / "config.json").read_text())
    (search / "config.json").write_text(json.dumps(config | {"total_frames": 7_000_000}))
    refused(submit(search, tmp_path / "results"), "expected at most 1,500,000, the largest budget the leaderboard "
                                                   "publishes")
    assert submit(search, tmp_path / "results", "--label", "7M").returncode == 0


# -- bounded inputs -----------------------------------------------------------------------------------------------
def test_a_200_mb_metrics_csv_is_refused_before_it_is_read(search, tmp_path):
    with open(search / "metrics.csv", "wb") as f:  # sparse: 200 MB that take no disk
        f.truncate(200 * 1024 * 1024)
    started = time.monotonic()
    with pytest.raises(SubmissionError) as error:
        validate_run(search)
    assert time.monotonic() - started < 1.0
    assert "metrics.csv is 209,715,200 bytes; expected at most 16,777,216" in str(error.value)
    assert len(str(error.value)) < 300


def test_a_huge_cell_is_quoted_as_a_short_excerpt(search):
    metrics = pd.read_csv(search / "metrics.csv").astype({"wall_seconds": object})
    metrics.loc[0, "wall_seconds"] = "x" * 1_000_000
    metrics.to_csv(search / "metrics.csv", index=False)
    with pytest.raises(SubmissionError, match=r"is 'xxxx.*\.\.\. \(1000002 characters\); expected a finite number"
                       ) as error:
        validate_run(search)
    assert len(str(error.value)) < 400


def test_a_config_nested_deep_is_refused_without_a_recursion(search, tmp_path):
    (search / "config.json").write_text("[" * 200_000 + "]" * 200_000)  # over the size limit
    refused(submit(search, tmp_path / "results"), "config.json is 400,000 bytes; expected at most 65,536")
    (search / "config.json").write_text("[" * 20_000 + "]" * 20_000)  # within it: deeper than json can parse
    refused(submit(search, tmp_path / "results"), "config.json nests 20000 levels deep; expected at most 16")


def test_hard_links_and_parent_components_are_refused_like_symlinks(search, tmp_path):
    elsewhere = tmp_path / "passwd"
    elsewhere.write_text("root:x:0:0:root:/root:/bin/bash\n")
    (search / "metrics.csv").unlink()
    os.link(elsewhere, search / "metrics.csv")
    refused(submit(search, tmp_path / "results"), "metrics.csv is a hard link (2 names for one file)")
    (search / "metrics.csv").unlink()
    shutil.copy(tmp_path / "passwd", search / "metrics.csv")
    dotted = search / ".." / search.name
    refused(cli("leaderboard", "submit", str(dotted), "--learner", "mine", "--results", str(tmp_path / "results")),
            "names its run directory through '..'")


def test_the_same_run_twice_in_one_submission_is_one_line(search, tmp_path):
    refused(cli("leaderboard", "submit", str(search), str(search), "--learner", "mine", "--results",
                str(tmp_path / "results")), "are both runs of preset c1 seed 2")


@pytest.mark.parametrize("command", [["moiim", "train", "--preset", "paper-c1"],
                                     ["baselines", "train", "random-search", "--preset", "c1"]])
def test_out_over_another_run_is_one_line_for_both_clis(runs, tmp_path, command):
    other = shutil.copytree(runs / "moiim", tmp_path / "other", ignore=shutil.ignore_patterns("checkpoint.pt"))
    refused(cli(*command, "--frames", "1000", "--out", str(other), "--quiet"), "already holds a run")
    resumed = cli(*command, "--frames", "1000", "--out", str(other), "--resume", "--quiet")
    refused(resumed, "--resume")  # another config (moiim) or another algorithm (baselines): one line either way
