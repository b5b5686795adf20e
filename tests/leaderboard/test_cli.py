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
    assert main(["submit", str(broken), "--learner", "my-method", "--results", str(results)]) == 2
    assert "c9" in capsys.readouterr().err
    assert len(pd.read_csv(results / "runs.csv")) == len(runs)  # nothing of the broken run was added


def test_a_submission_enters_under_a_name_of_its_own_and_never_joins_a_package_row(run_dir, tmp_path, capsys):
    root = tmp_path / "sweep"
    shutil.copytree(run_dir, root / "c1" / "random-search" / "seed0")
    results = tmp_path / "results"
    assert main(["score", str(root), "--results", str(results)]) == 0
    for name in ("random-search", "moiim-tuned", "planner"):  # a package learner's, a reference's
        assert main(["submit", str(run_dir), "--learner", name, "--results", str(results)]) == 2
        assert "the name of one of the package's own rows" in capsys.readouterr().err
    with pytest.raises(SystemExit) as stop:
        main(["submit", str(run_dir), "--results", str(results)])  # a name is required
    assert stop.value.code == 2
    assert main(["submit", str(run_dir), "--learner", "Mine!", "--results", str(results)]) == 2
    assert "expected a name of lower case letters" in capsys.readouterr().err
    assert main(["submit", str(run_dir), "--learner", "mine", "--results", str(results)]) == 0
    runs = pd.read_csv(results / "runs.csv").set_index("learner")
    assert runs.loc["random-search", "source"] == "sweep" and runs.loc["mine", "source"] == "submitted"
    assert "replayed" in runs.loc["mine", "check"]
    summary = pd.read_csv(results / "summary.csv")
    assert set(summary[summary["learner"] == "mine"]["kind"]) == {"submitted"}
    assert main(["build", "--results", str(results), "--markdown", str(tmp_path / "LEADERBOARD.md"),
                 "--site", str(tmp_path / "site")]) == 0
    assert "| mine (submitted: its front and best team replayed) |" in (tmp_path / "LEADERBOARD.md").read_text()


def test_score_figures_and_build_from_a_sweep_root(run_dir, tmp_path):
    root = tmp_path / "sweep"
    shutil.copytree(run_dir, root / "c1" / "random-search" / "seed0")
    results = tmp_path / "results"
    assert main(["score", str(root), "--results", str(results), "--learners", "ippo"]) == 1  # none of its runs
    assert not (results / "runs.csv").exists()
    assert main(["score", str(root), "--results", str(results), "--learners", "random-search"]) == 0
    assert pd.read_csv(results / "runs.csv")["learner"].tolist() == ["greedy-reactive", "planner", "random-search"]
    assert main(["figures", "--results", str(results)]) == 0
    assert sorted(p.name for p in (results / "figures").glob("*.png")) == ["c1_refined.png"]
    assert main(["build", "--results", str(results), "--markdown", str(tmp_path / "LEADERBOARD.md"),
                 "--site", str(tmp_path / "site")]) == 0
    assert "random-search" in (tmp_path / "LEADERBOARD.md").read_text()
