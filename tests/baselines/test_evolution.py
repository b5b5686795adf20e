"""NSGA-II and SPEA2 over teams (spec 4.1): seeded bit-identity, frames, composition, the genome, bad configs."""

import numpy as np
import pandas as pd
import pytest
import torch

from baselines.evolution import NSGA2Config, NSGA2Learner, SPEA2Config, SPEA2Learner, draw_composition
from moiim.evaluation import TeamEvaluator
from moiim.policy import n_parameters, random_vectors
from moiim.run.directory import read_final_mu
from moiim.run.loop import train
from moiim.run.storage import load_checkpoint

# Coupling 1 and presence only: random teams refine ores, so that selection has fitness to work on.
SCORING = (("coupling", 1), ("presence_only", True))
LEARNERS = {"nsga2": (NSGA2Learner, NSGA2Config), "spea2": (SPEA2Learner, SPEA2Config)}
T = 50


def tiny(config_cls, **changes):
    return config_cls(**{"population_size": 4, "init_scale": 10.0, "env_overrides": SCORING, "checkpoint_every": 1,
                         "total_frames": 6 * 4 * T, **changes})


def comparable(metrics: pd.DataFrame) -> pd.DataFrame:
    return metrics.drop(columns=["wall_seconds"])


@pytest.mark.parametrize("name", LEARNERS)
def test_same_seed_same_run_bit_for_bit_and_another_seed_differs(tmp_path, name):
    learner, config_cls = LEARNERS[name]
    a = train(learner, tiny(config_cls), tmp_path / "a", progress=False)
    b = train(learner, tiny(config_cls), tmp_path / "b", progress=False)
    pd.testing.assert_frame_equal(comparable(a), comparable(b))
    assert a["best_refined_fraction"].max() > 0  # the test plays a task with fitness to select on
    pa, pb = (load_checkpoint(tmp_path / run / "checkpoint.pt")["learner"] for run in "ab")
    assert torch.equal(pa["X"], pb["X"]) and torch.equal(pa["F"], pb["F"])
    assert (tmp_path / "a" / "pareto_front.csv").read_bytes() == (tmp_path / "b" / "pareto_front.csv").read_bytes()
    train(learner, tiny(config_cls, seed=1), tmp_path / "c", progress=False)
    assert not torch.equal(pa["X"], load_checkpoint(tmp_path / "c" / "checkpoint.pt")["learner"]["X"])


def test_two_spea2_runs_in_one_process_do_not_share_state(tmp_path):
    """pymoo's SPEA2 default survival is one object for every instance, and it keeps normalisation bounds: runs
    stepped side by side would see each other's objectives unless each has its own."""
    from pymoo.algorithms.moo.spea2 import SPEA2

    assert SPEA2().survival is SPEA2().survival  # why the learner builds a fresh one
    alone = SPEA2Learner(tiny(SPEA2Config))
    alone.start()
    for _ in range(4):
        alone.step()
    first, second = SPEA2Learner(tiny(SPEA2Config)), SPEA2Learner(tiny(SPEA2Config, seed=3))
    first.start()
    second.start()
    for _ in range(4):
        first.step()
        second.step()
    assert np.array_equal(first.algorithm.pop.get("X"), alone.algorithm.pop.get("X"))
    assert np.array_equal(first.algorithm.pop.get("SPEA_F"), alone.algorithm.pop.get("SPEA_F"), equal_nan=True)
    assert first.metrics_row() == alone.metrics_row()


@pytest.mark.parametrize("name", LEARNERS)
def test_frames_count_every_episode_played(tmp_path, episodes_played, name):
    learner, config_cls = LEARNERS[name]
    played = episodes_played
    metrics = train(learner, tiny(config_cls, total_frames=5 * 4 * T + 1), tmp_path, progress=False)
    assert metrics["frames"].tolist() == np.cumsum(played).tolist()
    assert played == [4 * T] * 6  # the initial population, then 4 offspring a generation; the last passes the budget
    assert metrics["generation"].tolist() == list(range(1, 7))


@pytest.mark.parametrize("name", LEARNERS)
def test_the_genome_is_the_team_of_actors_from_their_own_initialisation(name):
    learner_cls, config_cls = LEARNERS[name]
    config = tiny(config_cls, seed=4)
    learner = learner_cls(config)
    learner.start()
    expected = random_vectors(4 * 16, torch.Generator().manual_seed(4), scale=10.0).double().reshape(4, -1)
    genomes = torch.from_numpy(learner.algorithm.pop.get("X"))
    assert genomes.shape == (4, 16 * n_parameters())
    assert sorted(map(tuple, genomes[:, :8].tolist())) == sorted(map(tuple, expected[:, :8].tolist()))
    team = int(np.flatnonzero((genomes[:, :8] == expected[0, :8]).all(axis=1))[0])
    assert torch.equal(genomes[team], expected[0])
    played = TeamEvaluator(config.env_config(), learner.layout).evaluate(
        learner.classes[None], expected[0].float().reshape(16, -1))
    assert np.array_equal(learner.algorithm.pop.get("phi")[team], played.phi[0])
    assert np.array_equal(learner.algorithm.pop.get("F")[team], -played.phi[0])


def test_composition_is_the_presets_or_drawn_once_per_run_from_mu(tmp_path):
    preset = NSGA2Learner(tiny(NSGA2Config))
    assert preset.classes.tolist() == [0] * 6 + [1] * 5 + [2] * 5
    mu = (0.2, 0.3, 0.5)
    drawn = NSGA2Learner(tiny(NSGA2Config, mu=mu, seed=5))
    assert drawn.classes.tolist() == draw_composition(mu, 16, np.random.default_rng((5, 1))).tolist()
    assert drawn.classes.tolist() != preset.classes.tolist() and (np.diff(drawn.classes) >= 0).all()
    metrics = train(NSGA2Learner, tiny(NSGA2Config, mu=mu, seed=5, total_frames=2 * 4 * T), tmp_path,
                    progress=False)
    assert (metrics[["mu_rover", "mu_excavator", "mu_refiner"]].to_numpy() == mu).all()
    front = pd.read_csv(tmp_path / "pareto_front.csv")
    counts = np.bincount(drawn.classes, minlength=3)
    assert (front[["n_rover", "n_excavator", "n_refiner"]].to_numpy() == counts).all()
    teams = torch.load(tmp_path / "pareto_teams.pt", weights_only=True)
    assert (teams["classes"].numpy() == drawn.classes).all()
    assert "mu_rover" not in train(NSGA2Learner, tiny(NSGA2Config, total_frames=4 * T), tmp_path / "p",
                                   progress=False)


def test_mu_from_reads_the_final_mu_of_a_run(tmp_path):
    pd.DataFrame({"frames": [1, 2], "mu_rover": [0.3, 0.5], "mu_excavator": [0.3, 0.25],
                  "mu_refiner": [0.4, 0.25]}).to_csv(tmp_path / "metrics.csv", index=False)
    assert read_final_mu(tmp_path) == (0.5, 0.25, 0.25)
    pd.DataFrame({"frames": [1]}).to_csv(tmp_path / "metrics.csv", index=False)
    with pytest.raises(ValueError, match="mu_rover"):
        read_final_mu(tmp_path)
    with pytest.raises(ValueError, match="does not exist"):
        read_final_mu(tmp_path / "nowhere")


@pytest.mark.parametrize("field, value, words", [
    ("population_size", 1, "integer >= 2"), ("population_size", 4.0, "integer >= 2"),
    ("variable_bound", 0, "> 0"), ("variable_bound", float("nan"), "finite"),
    ("variable_bound", 0.1, "above the initial weights"), ("init_scale", -1.0, "> 0"),
    ("mu", (0.5, 0.5), "3 probabilities"), ("mu", (0.5, 0.6, -0.1), "3 probabilities"),
    ("mu", (0.2, 0.2, 0.2), "sum to 1"), ("mu_from", "runs/x", "when mu is None"),
    ("seed", -1, "integer >= 0"), ("total_frames", 0, "integer >= 1"), ("env_preset", "c9", "expected one of"),
    ("env_overrides", (("no_such_field", 1),), "MiningConfig fields"),
    ("env_overrides", (("layout_seed", 1),), "fixed layout"), ("env_overrides", (("coupling", 0),), "integer >= 1"),
    ("checkpoint_minutes", -1, ">= 0"), ("checkpoint_every", 0, "integer >= 1"), ("device", "", "device")])
@pytest.mark.parametrize("config_cls", [NSGA2Config, SPEA2Config])
def test_bad_config_values_are_clear_errors(config_cls, field, value, words):
    with pytest.raises(ValueError, match=rf"(?s)({config_cls.__name__}\.{field}|MiningConfig\.\w+)=.*{words}"):
        config_cls(**{field: value})


@pytest.mark.parametrize("config_cls", [NSGA2Config, SPEA2Config])
def test_configs_round_trip_through_json(config_cls):
    import json

    config = config_cls(mu=(0.2, 0.3, 0.5), mu_from="runs/m", env_overrides=(("composition", (6, 6, 6)),), seed=3)
    again = config_cls.from_dict(json.loads(json.dumps(config.to_dict())))
    assert again == config and again.mu == (0.2, 0.3, 0.5)
    with pytest.raises(ValueError, match="no field"):
        config_cls.from_dict({"population": 3})
