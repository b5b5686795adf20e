"""python -m leaderboard: submit a real run, refuse a broken one, then score, figures and build from what is stored."""

import json
import shutil

import pandas as pd
import pytest

from baselines.learners import LEARNERS
from leaderboard.__main__ import main


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "mine"
    spec = LEARNERS["random-search"]
    spec.train(spec.preset("c1", seed=0, total_frames=3000), out, progress=False)
    return out


def test_submit_adds_a_valid_run_and_refuses_a_broken_one(run_dir, tmp_path, capsys):
    results = tmp_path / "results"
    assert main(["submit", str(run_dir), "--learner", "my-method", "--results", str(results)]) == 0
    runs = pd.read_csv(results / "runs.csv")
    assert runs.set_index("learner").loc["my-method", ["preset", "seed", "frames", "source"]].tolist() == \
        ["c1", 0, 3000, "submitted"]
    assert {"planner", "greedy-reactive"} <= set(runs["learner"])

    broken = tmp_path / "broken"
    shutil.copytree(run_dir, broken)
    config = json.loads((broken / "config.json").read_text())
    (broken / "config.json").write_text(json.dumps(config | {"env_preset": "c9"}))
    assert main(["submit", str(broken), "--results", str(results)]) == 2
    assert "c9" in capsys.readouterr().err
    assert len(pd.read_csv(results / "runs.csv")) == len(runs)  # nothing of the broken run was added


def test_a_submission_does_not_replace_the_leaderboards_own_runs(run_dir, tmp_path, capsys):
    root = tmp_path / "sweep"
    shutil.copytree(run_dir, root / "c1" / "random-search" / "seed0")
    results = tmp_path / "results"
    assert main(["score", str(root), "--results", str(results)]) == 0
    assert main(["submit", str(run_dir), "--results", str(results)]) == 2  # named random-search by default
    assert "already hold the leaderboard's own runs" in capsys.readouterr().err
    assert main(["submit", str(run_dir), "--learner", "mine", "--results", str(results)]) == 0


def test_a_moiim_run_is_named_by_its_preset_and_a_variant_must_be_named(tmp_path, capsys):
    tuned, variant = tmp_path / "tuned", tmp_path / "variant"
    spec = LEARNERS["moiim-tuned"]
    spec.train(spec.preset("c1", total_frames=1500), tuned, progress=False)
    spec.train(spec.preset("c1", total_frames=1500, immigrants=2), variant, progress=False)
    results = tmp_path / "results"
    assert main(["submit", str(variant), "--results", str(results)]) == 2
    assert "is no learner's preset" in capsys.readouterr().err
    assert main(["submit", str(tuned), "--results", str(results)]) == 0
    assert "moiim-tuned" in set(pd.read_csv(results / "runs.csv")["learner"])


def test_score_figures_and_build_from_a_sweep_root(run_dir, tmp_path):
    root = tmp_path / "sweep"
    shutil.copytree(run_dir, root / "c1" / "random-search" / "seed0")
    results = tmp_path / "results"
    assert main(["score", str(root), "--results", str(results)]) == 0
    assert pd.read_csv(results / "runs.csv")["learner"].tolist() == ["greedy-reactive", "planner", "random-search"]
    assert main(["figures", "--results", str(results)]) == 0
    assert sorted(p.name for p in (results / "figures").glob("*.png")) == ["c1_refined.png"]
    assert main(["build", "--results", str(results), "--markdown", str(tmp_path / "LEADERBOARD.md"),
                 "--site", str(tmp_path / "site")]) == 0
    assert "random-search" in (tmp_path / "LEADERBOARD.md").read_text()
