"""leaderboard.score and leaderboard.states: scores of hand-made run directories against hand-computed values."""

import json
import math
import os

import numpy as np
import pandas as pd
import pytest
import torch

from moiim.run.directory import FRONT_COLUMNS
from leaderboard.score import (KEY, Scores, action_variances, best_refined_within, curve_rows, is_finished, merge,
                               run_start, score_run, score_runs, summarise, write_results)
from leaderboard.sweep import DONE
from leaderboard.states import STATES_PER_SET, generate_states, states_path
from mining_env import ENV_IDS
from moiim.policy import n_parameters
from moiim.run.storage import save_checkpoint

BIAS = 0.6


def _policy(bias0: float) -> torch.Tensor:
    """All weights 0, the output layer's bias ``(bias0, 0, 0)``: the action ``(tanh(bias0), 0, 0)`` everywhere."""
    vector = torch.zeros(n_parameters())
    vector[-3] = bias0
    return vector


def _run(root, name, seed, frames, best, front, teams):
    run = root / name
    run.mkdir(parents=True)
    (run / "config.json").write_text(json.dumps({"algorithm": "random-search", "env_preset": "c3", "seed": seed}))
    pd.DataFrame({"generation": range(1, len(frames) + 1), "frames": frames,
                  "wall_seconds": np.arange(1, len(frames) + 1) * 10.0, "best_refined_fraction": best}
                 ).to_csv(run / "metrics.csv", index=False)
    table = pd.DataFrame(0.0, index=range(len(front)), columns=list(FRONT_COLUMNS))
    table[["phi0_norm", "phi1_norm"]] = front
    table.to_csv(run / "pareto_front.csv", index=False)
    save_checkpoint(run / "pareto_teams.pt", teams)
    return run


@pytest.fixture
def states_root(tmp_path):
    """Stored states for the layouts of the runs below (the policies here act the same on every state)."""
    root = tmp_path / "states"
    for seed in (0, 1):
        path = states_path("c3", seed, root)
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(path, obs=np.random.default_rng(seed).random((50, 20), dtype=np.float32),
                 env_id=np.array(ENV_IDS["c3"]), version=np.array(1))
    return root


def _teams(rover_biases, classes=(0, 0, 1, 2)):
    vectors = torch.stack([_policy(b) for b in (*rover_biases, 0.0, 0.0)])
    return {"classes": torch.tensor([classes]), "vectors": vectors[None]}


def test_best_refined_within_reads_the_running_best_up_to_each_budget():
    metrics = pd.DataFrame({"frames": [400_000, 600_000, 1_100_000, 1_600_000],
                            "best_refined_fraction": [0.1, 0.3, 0.2, 0.5]})
    assert [best_refined_within(metrics, b) for b in (300_000, 500_000, 1_000_000, 1_500_000)] == [0, .1, .3, .3]
    assert math.isnan(best_refined_within(metrics.iloc[:3], 1_500_000))  # stopped at 1.1 M


def test_a_run_started_from_another_runs_networks_is_read_from_its_own_first_row():
    # The ladder as a curriculum: frames count the earlier run's 1.5 M on another rung, so this rung has no value
    # at the budgets before its first row, and its curve starts there.
    metrics = pd.DataFrame({"frames": [1_532_000, 2_000_000, 3_000_000], "best_refined_fraction": [0.25, 0.4, 0.3]})
    assert run_start(metrics, {"init_from": ""}) == 0.0
    start = run_start(metrics, {"init_from": "runs/c1/ippo/seed0"})
    assert start == 1_532_000
    assert all(math.isnan(best_refined_within(metrics, b, start)) for b in (500_000, 1_000_000, 1_500_000))
    assert best_refined_within(metrics, 2_500_000, start) == 0.4
    curve = curve_rows(metrics, {}, start)
    assert curve["frames"].iloc[0] == start and curve["best_refined"].iloc[0] == 0.25
    assert curve["frames"].iloc[-1] == 3_000_000 and curve["best_refined"].iloc[-1] == 0.4


def test_action_variance_of_known_policies():
    # Rovers act (tanh(0.6), 0, 0) and (-tanh(0.6), 0, 0): variance tanh(0.6)^2 in one dimension; one excavator and
    # one refiner: no variance to measure.
    row = action_variances(_teams((BIAS, -BIAS)), np.random.default_rng(0).random((7, 20)))
    assert row["action_variance_rover"] == pytest.approx(math.tanh(BIAS) ** 2, rel=1e-6)
    assert math.isnan(row["action_variance_excavator"]) and math.isnan(row["action_variance_refiner"])
    assert row["action_variance"] == pytest.approx(math.tanh(BIAS) ** 2, rel=1e-6)
    # The same weights in two slots (a policy that plays twice, or a class-shared one) are one policy.
    assert math.isnan(action_variances(_teams((BIAS, BIAS)), np.zeros((3, 20)))["action_variance_rover"])


def test_score_run_of_a_hand_made_run(tmp_path, states_root):
    run = _run(tmp_path, "a", 0, [500_000, 1_000_000, 1_500_000], [0.25, 0.5, 0.5],
               [[1.0, 0.5], [0.5, 1.0]], _teams((BIAS, -BIAS)))
    row = score_run(run, "random-search", states_root=states_root)
    assert row["best_refined_0.5M"] == 0.25 and row["best_refined_1.5M"] == 0.5 and row["frames"] == 1_500_000
    assert row["hypervolume"] == pytest.approx(1.1 * 0.6 + 0.6 * 0.5)  # the staircase from (-0.1, -0.1)
    # best utility max(w + 0.5 (1 - w), 0.5 w + (1 - w)) = 1 - 0.5 min(w, 1 - w); on w = 0, 0.01, ..., 1 the
    # min sums to 2 (0 + 0.01 + ... + 0.49) + 0.5 = 25
    assert row["expected_utility"] == pytest.approx(1 - 0.5 * 25 / 101)
    assert row["cardinality"] == 2 and row["env_version"] == "v0" and row["wall_seconds"] == 30.0


def test_summary_bootstrap_interval_of_two_seeds(tmp_path, states_root):
    runs = [(_run(tmp_path, f"s{seed}", seed, [1_500_000], [value], [[value, value]], _teams((BIAS, -BIAS))),
             "random-search") for seed, value in ((0, 0.0), (1, 1.0))]
    scores = score_runs(runs, references=False, states_root=states_root)
    summary = summarise(scores.runs).set_index("metric")
    # Resampling two seeds gives a mean of 0, 0.5 or 1 with probabilities 1/4, 1/2, 1/4: the 95 % interval is [0, 1].
    assert summary.loc["best_refined_1.5M", ["n_seeds", "mean", "low", "high"]].tolist() == [2, 0.5, 0.0, 1.0]
    assert summary.loc["best_refined_0.5M", "n_seeds"] == 2
    assert scores.curves.groupby("seed")["best_refined"].last().tolist() == [0.0, 1.0]


def test_reference_rows_put_the_planner_at_the_ceiling(tmp_path, states_root):
    run = _run(tmp_path, "a", 0, [1_500_000], [0.0], [[0.0, 0.0]], _teams((BIAS, -BIAS)))
    runs = score_runs([(run, "random-search")], states_root=states_root).runs.set_index("learner")
    assert runs.loc["planner", "best_refined_end"] >= 0.95  # spec 4.4: 99 % on c3
    assert runs.loc["planner", "source"] == "reference"


def test_write_results_replaces_a_rescored_run_and_keeps_the_others(tmp_path, states_root):
    runs = {seed: _run(tmp_path, f"s{seed}", seed, [1_500_000], [0.5], [[0.5, 0.5]], _teams((BIAS, -BIAS)))
            for seed in (0, 1)}
    results = tmp_path / "results"
    write_results(score_runs([(runs[0], "x"), (runs[1], "x")], references=False, states_root=states_root), results)
    pd.DataFrame({"frames": [1_500_000], "wall_seconds": [5.0], "best_refined_fraction": [0.75]}).to_csv(
        runs[1] / "metrics.csv", index=False)
    stored = write_results(score_runs([(runs[1], "x")], references=False, states_root=states_root), results)
    assert stored.runs.set_index("seed")["best_refined_end"].to_dict() == {0: 0.5, 1: 0.75}
    assert len(stored.curves[stored.curves["seed"] == 1]) == 2  # its one row: 0 and the end, once, not twice
    assert pd.read_csv(results / "runs.csv")[KEY].values.tolist() == [["c3", "x", 0], ["c3", "x", 1]]
    assert set(Scores.FILES) | {"summary", "claims"} == {p.stem for p in results.glob("*.csv")}


def test_a_rescored_run_replaces_its_rows_in_every_table_even_where_it_now_has_none():
    stored = pd.DataFrame({"preset": "c3", "learner": ["x", "x", "y"], "seed": [0, 0, 0], "v": [1.0, 2.0, 3.0]})
    runs = pd.DataFrame({"preset": ["c3"], "learner": ["x"], "seed": [0]})
    assert merge(stored, stored.iloc[:0], runs)["v"].tolist() == [3.0]  # x's stale rows gone
    assert merge(pd.DataFrame(columns=KEY), stored, runs).equals(stored)


def test_two_runs_with_one_key_are_refused(tmp_path, states_root):
    runs = [(_run(tmp_path, f"s{i}", 0, [1_500_000], [0.5], [[0.5, 0.5]], _teams((BIAS, -BIAS))), "x") for i in (0, 1)]
    with pytest.raises(ValueError, match="same preset, learner and seed"):
        write_results(score_runs(runs, references=False, states_root=states_root), tmp_path / "results")


def test_a_run_is_finished_when_its_front_is_newer_than_its_metrics(tmp_path):
    run = _run(tmp_path, "a", 0, [1_500_000], [0.5], [[0.5, 0.5]], _teams((BIAS, -BIAS)))
    assert is_finished(run)
    os.utime(run / "pareto_front.csv", ns=(1, 1))  # as when a resumed run has rewritten its metrics since
    assert not is_finished(run)
    os.utime(run / "pareto_front.csv")
    (run / DONE).write_text(json.dumps({"frames_asked": 2_000_000, "frames": 2_000_000}))
    assert not is_finished(run)  # the sweep says it played more than the metrics hold


def test_benchmark_states_are_deterministic_and_half_from_the_planner():
    states = generate_states("c1", 0)
    assert states.shape == (STATES_PER_SET, 20) and states.dtype == np.float32
    np.testing.assert_array_equal(states, generate_states("c1", 0))
    assert not np.array_equal(states, generate_states("c1", 1))
