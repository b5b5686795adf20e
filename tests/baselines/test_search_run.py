"""random-search as a run (spec 4.4 on the protocol of 4.0): it is baselines.random_search, a row per batch."""

import numpy as np
import pandas as pd
import pytest
import torch

from baselines.random_search import random_search
from moiim.run.loop import train
from baselines.search import RandomSearchLearner, RandomSearchRunConfig
from mining_env.config import layout_for_seed
from moiim.evaluation import TeamEvaluator

SCORING = (("coupling", 1), ("presence_only", True))
T = 50


def tiny(**changes):
    return RandomSearchRunConfig(**{"batch_size": 8, "init_scale": 10.0, "env_overrides": SCORING,
                                    "checkpoint_every": 1, "total_frames": 21 * 100 + 40, **changes})


@pytest.mark.parametrize("shared", [False, True])
def test_the_run_is_random_search_one_batch_a_row(tmp_path, shared):
    config = tiny(shared_class_policy=shared)
    metrics = train(RandomSearchLearner, config, tmp_path, progress=False)
    env = config.env_config()
    reference = random_search(env, layout_for_seed(env), config.search_config())
    columns = ["frames", "best_refined_fraction", "best_phi0_normalised", "best_phi1_normalised", "hypervolume"]
    pd.testing.assert_frame_equal(metrics[columns], reference.curve[columns], check_dtype=False)
    assert metrics["best_refined_fraction"].iloc[-1] > 0
    front = pd.read_csv(tmp_path / "pareto_front.csv")
    assert np.array_equal(front[["phi0_norm", "phi1_norm", "phi0", "phi1"]].to_numpy(), reference.front.to_numpy())


def test_frames_are_the_budget_in_whole_episodes_exactly(tmp_path, episodes_played):
    played = episodes_played
    metrics = train(RandomSearchLearner, tiny(), tmp_path, progress=False)  # 2,140 frames: 42 whole episodes
    assert played == [8 * T] * 5 + [2 * T]
    assert metrics["frames"].tolist() == np.cumsum(played).tolist() and metrics["frames"].iloc[-1] == 2100
    with pytest.raises(ValueError, match="at least one episode"):
        RandomSearchRunConfig(total_frames=T - 1)


def test_the_front_holds_the_weights_of_the_teams_it_lists(tmp_path):
    config = tiny(total_frames=3 * 8 * T)
    train(RandomSearchLearner, config, tmp_path, progress=False)
    front = pd.read_csv(tmp_path / "pareto_front.csv")
    teams = torch.load(tmp_path / "pareto_teams.pt", weights_only=True)
    assert teams["vectors"].shape[:2] == (len(front), 16)
    assert (teams["classes"].numpy() == [0] * 6 + [1] * 5 + [2] * 5).all()
    env = config.env_config()
    replay = TeamEvaluator(env, layout_for_seed(env)).evaluate(teams["classes"].numpy(),
                                                             teams["vectors"].reshape(len(front) * 16, -1))
    assert np.array_equal(replay.phi, front[["phi0", "phi1"]].to_numpy())


@pytest.mark.parametrize("field, value, words", [
    ("batch_size", 0, "integer >= 1"), ("batch_size", 2.0, "integer >= 1"), ("shared_class_policy", 1, "True or False"),
    ("init_scale", 0, "> 0"), ("init_scale", float("inf"), "finite"), ("seed", -2, "integer >= 0"),
    ("env_preset", "nope", "expected one of")])
def test_bad_config_values_are_clear_errors(field, value, words):
    with pytest.raises(ValueError, match=rf"RandomSearchRunConfig\.{field}=.*{words}"):
        RandomSearchRunConfig(**{field: value})
