"""The analysis scripts behind docs/findings.md stay runnable: each on a tiny budget, on real short runs, with the
known answers of the findings where a tiny budget still gives them."""

import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from moiim.__main__ import main as moiim_main

ROOT = Path(__file__).resolve().parents[2]
ANALYSIS = ROOT / "docs" / "analysis"
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}
pytestmark = pytest.mark.xdist_group("analysis")  # one worker makes the runs once (make test: --dist loadgroup)


def script(name: str, *args, cwd: Path) -> str:
    """Run ``docs/analysis/<name>.py`` with ``args``; its standard output."""
    done = subprocess.run([sys.executable, str(ANALYSIS / f"{name}.py"), *map(str, args)], cwd=cwd, env=ENV,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Two seeds of the tuned-c1 preset, long enough for one migration period (its island diagnostics)."""
    root = tmp_path_factory.mktemp("runs")
    for seed in (0, 1):
        assert moiim_main(["train", "--preset", "tuned-c1", "--seed", str(seed), "--frames", "25000", "--quiet",
                           "--out", str(root / "tuned-c1" / f"seed{seed}")]) == 0
    return root


def test_the_ablation_table_finds_the_preset_a_variant_changes(runs, tmp_path):
    script("ablation", "--runs", runs, "--out", tmp_path / "ablation.csv",
           "--bases", ROOT / "docs/findings/moiim_ladder.csv", cwd=tmp_path)
    table = pd.read_csv(tmp_path / "ablation.csv")
    tuned = table[table["variant"] == "tuned-c1"]
    assert tuned["seed"].tolist() == [0, 1] and set(tuned["base"]) == {"paper-c1"}
    assert set(tuned["changes"]) == {"progress_bonus=0.01 immigrants=5 ddpg.action_l2=1.0"}


def test_the_moiim_ladder_names_a_run_by_its_preset_and_writes_its_curves(runs, tmp_path):
    script("moiim_ladder", "--runs", runs, "--out", tmp_path / "moiim_ladder.csv", "--ladder", ROOT / "docs/ladder.csv",
           cwd=tmp_path)
    table = pd.read_csv(tmp_path / "moiim_ladder.csv")
    assert table[table["preset"] == "tuned-c1"]["seed"].tolist() == [0, 1]
    assert (tmp_path / "moiim_ladder_c1.png").stat().st_size > 0
    assert set(pd.read_csv(tmp_path / "moiim_operators.csv")["class"]) == {"rover", "excavator", "refiner"}


def test_convoys_group_a_runs_best_team(runs, tmp_path):
    out = script("convoys", runs / "tuned-c1" / "seed0", cwd=tmp_path)
    assert "refines" in out and "of 8" in out and "full" in out


def test_ddpg_utility_scores_the_runs_and_fresh_actors(runs, tmp_path):
    for flags in ([], ["--fresh", "--exploratory"]):
        out = script("ddpg_utility", runs / "tuned-c1" / "seed0", "--updates", "5", *flags, cwd=tmp_path)
        assert "go-to-ore" in out and "random" in out


def test_es_landscape_plays_perturbations_and_climbs(runs, tmp_path):
    script("es_landscape", runs / "tuned-c1" / "seed0", "--draws", "1", "--pairs", "1", "--sigmas", "0.02",
           "--climb-steps", "1", "--populations", "2", "--out", tmp_path / "es.csv", cwd=tmp_path)
    table = pd.read_csv(tmp_path / "es.csv")
    assert set(table["class"]) == {"rover", "excavator", "refiner"} and (table["sigma"].dropna() == 0.02).all()
    assert len(pd.read_csv(tmp_path / "es_climb.csv")) and (tmp_path / "es.png").stat().st_size > 0


def test_same_distribution_compares_two_sets_of_runs(runs, tmp_path):
    script("same_distribution", "--before", runs / "tuned-c1" / "seed0", "--after", runs / "tuned-c1" / "seed1",
           "--frames", "2e4", "--out", tmp_path / "same.csv", cwd=tmp_path)
    table = pd.read_csv(tmp_path / "same.csv")
    assert "best_refined_fraction" in set(table["metric"]) and table["p_mannwhitney"].between(0, 1).all()


def test_the_convoy_tour_of_c1_layout_0_refines_7_of_its_8_ores(tmp_path):
    assert "[7] of 8 ores refined" in script("convoy_tour", "--preset", "c1", "--seeds", "0", cwd=tmp_path)


def test_the_best_straight_path_on_c1_layout_0_passes_4_of_its_8_ores(tmp_path):
    out = script("straight_path_bound", "--preset", "c1", "--seeds", "0", "--reach", "0", cwd=tmp_path)
    assert "layouts [0]: [4] of 8" in out


def test_distill_reactive_runs_a_dagger_iteration(tmp_path):
    out = script("distill_reactive", "--preset", "c1", "--seeds", "0", "--iterations", "1", "--episodes", "2",
                 "--fit-steps", "5", cwd=tmp_path)
    assert "c1 layout 0 iteration 1: teacher 0.7500" in out  # the teacher is the ladder's reactive, best headings


def test_first_success_and_random_actor_motion_run(tmp_path):
    assert "0.0050" in script("first_success", "--preset", "paper-c1", "--seeds", "0", "--scales", "1", "--teams", "200",
                              cwd=tmp_path)
    assert "init_scale 1: mean |move| 0.08" in script("random_actor_motion", "--preset", "c1", "--scales", "1",
                                                       "--teams", "4", cwd=tmp_path)


def test_the_marl_scripts_read_how_far_a_runs_episodes_get(tmp_path):
    pytest.importorskip("benchmarl", reason="the marl extra (pip install -e '.[marl]')")
    from baselines.learners import LEARNERS
    from moiim.run.loop import train

    for utility_coef in (0.0, 0.01):
        config = LEARNERS["ippo"].preset("c1", n_envs=2, weights=((0.5, 0.5),), total_frames=300,
                                         utility_coef=utility_coef)  # two iterations of 2 episodes
        train(LEARNERS["ippo"].learner, config, tmp_path / f"u{utility_coef}" / "seed0", progress=False)
    stages = script("marl_stages", tmp_path / "u0.0" / "seed0", cwd=tmp_path).splitlines()
    header = stages[2].split()
    rows = [dict(zip(header, line.split())) for line in stages[3:]]
    assert "ores_refined" in header and "refiner_scale" in header and len(rows) == 1
    row = rows[0]  # one iteration of 2 episodes, each of whose 8 ores is at one stage at the end
    assert float(row["rover_loc_max"]) >= float(row["rover_loc"]) and float(row["rover_log_prob_min"]) < 0
    assert (int(row["weight"]), int(row["episodes"])) == (0, 2)
    assert sum(int(row[f"ores_{name}"]) for name in ("unmarked", "marked", "extracted", "refined")) == 2 * 8
    assert "iterations collected an episode that refines" in script("marl_exploration", tmp_path / "u0.0", cwd=tmp_path)
    # the replay repeats the run's generations; no update of so short a run turns non-finite, so TorchRL's gives the same
    replayed = script("marl_log_ratio", tmp_path / "u0.0" / "seed0", "--generations", 2, cwd=tmp_path).splitlines()
    assert [line.split()[:2] for line in replayed[2:]] == [["1", "150"], ["2", "300"]]
    assert all(line.endswith(" -") and "(0.5, 0.5)" in line for line in replayed[2:])
    torchrl = script("marl_log_ratio", tmp_path / "u0.0" / "seed0", "--generations", 2, "--torchrl", cwd=tmp_path)
    assert torchrl.splitlines()[2:] == replayed[2:]
    refused = subprocess.run([sys.executable, str(ANALYSIS / "marl_exploration.py"), str(tmp_path / "u0.01")],
                             cwd=tmp_path, env=ENV, capture_output=True, text=True, timeout=300)
    assert refused.returncode != 0 and "utility_coef > 0" in refused.stderr


def test_action_noise_odds_fall_along_the_chain_of_stages(tmp_path):
    laws = ["uniform", "normal:2", "actor:0.5", "actor-he:0.5", "tanh64:0.5", "actor:0"]
    out = script("action_noise_odds", "--preset", "c1", "--episodes", "512", "--laws", *laws, cwd=tmp_path)
    rows = [line.split() for line in out.splitlines()[1:]]
    assert [row[1] for row in rows] == laws
    for row in rows[:-1]:  # an ore is extracted only once marked, refined only once extracted
        marked, extracted, refined, iron, calcite = map(float, row[2:7])
        assert 1 >= marked >= extracted >= refined > 0  # on c1 (coupling 1) random actions refine now and then
        assert max(iron, calcite) <= refined <= iron + calcite
        assert row[7:] == ["1", "of", "1"]  # the one batch of 512 episodes refines
    # a fresh network's deterministic team barely moves (its means are about 0.08), so it marks nothing on this layout
    assert rows[-1][2:] == ["0.0000"] * 5 + ["0", "of", "1"]
    for bad in ("normal:0", "actor:-1", "sign:2", "gamma:1"):
        refused = subprocess.run([sys.executable, str(ANALYSIS / "action_noise_odds.py"), "--laws", "uniform", bad],
                                 cwd=tmp_path, env=ENV, capture_output=True, text=True, timeout=300)
        assert refused.returncode != 0 and f"--laws {bad!r} is unknown" in refused.stderr
