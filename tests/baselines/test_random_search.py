"""baselines.random_search: exact frame accounting, seeded runs, the best-so-far curve, the class-shared actors,
and clear errors for bad settings (spec 4.4)."""

import numpy as np
import pandas as pd
import pytest
import torch

from baselines.random_search import RandomSearchConfig, _class_shared, random_search
from moiim.run.fronts import pareto_front
from mining_env.config import layout_for_seed, make_config
from moiim.policy import PolicyStack, random_vectors

CONFIG = make_config("c1", layout_seed=1, max_steps=20)
LAYOUT = layout_for_seed(CONFIG)
FOOTHOLD = make_config("c1", layout_seed=2)
"""A rung and layout where random teams refine something early: none of the first 32 teams, 2 of 8 ores later."""


def test_frames_are_whole_episodes_of_whole_teams_up_to_the_budget():
    curve = random_search(CONFIG, LAYOUT, RandomSearchConfig(frames=1010, batch_size=16)).curve
    assert curve.teams.tolist() == [16, 32, 48, 50]  # floor(1010 / 20) = 50 teams, the last batch cut to 2
    assert curve.frames.tolist() == [320, 640, 960, 1000]


def test_seeded_runs_are_identical_and_the_best_never_falls():
    search = RandomSearchConfig(frames=6400, seed=0, batch_size=32, init_scale=10.0)
    layout = layout_for_seed(FOOTHOLD)
    first, second = random_search(FOOTHOLD, layout, search), random_search(FOOTHOLD, layout, search)
    assert first.curve.best_refined_fraction.tolist() == [0.0, 0.25, 0.25, 0.25]
    pd.testing.assert_frame_equal(first.curve, second.curve)
    pd.testing.assert_frame_equal(first.front, second.front)
    best = first.curve[["best_refined_fraction", "best_phi0_normalised", "best_phi1_normalised", "hypervolume"]]
    assert (best.diff().dropna() >= 0).all().all()
    front = first.front[["phi0_normalised", "phi1_normalised"]].to_numpy()
    assert np.array_equal(pareto_front(front), front)
    assert first.curve.best_phi0_normalised.iloc[-1] == front[:, 0].max()


def test_a_class_shared_team_plays_its_class_actor_in_every_slot_of_that_class():
    classes = np.array(LAYOUT.agent_classes)  # rover, rover, excavator, excavator, refiner, refiner
    vectors = random_vectors(2 * 3, torch.Generator().manual_seed(0), scale=10.0)  # 2 teams x 3 classes
    obs = torch.rand(2, len(classes), 20, generator=torch.Generator().manual_seed(1))
    per_slot = vectors.reshape(2, 3, -1)[:, classes].reshape(2 * len(classes), -1)
    expected = PolicyStack.from_vectors(per_slot).act_teams(obs)
    assert torch.allclose(_class_shared(vectors, classes)(obs), expected, atol=1e-6)


@pytest.mark.parametrize("field, value", [
    ("frames", 0), ("frames", 1.5e6), ("seed", -1), ("batch_size", 0), ("shared_class_policy", "yes"),
    ("init_scale", 0.0), ("init_scale", float("inf")), ("init_scale", True), ("device", ""),
])
def test_bad_settings_name_the_field_and_the_value(field, value):
    with pytest.raises(ValueError, match=f"RandomSearchConfig.{field}={value!r} is invalid: expected"):
        RandomSearchConfig(**{field: value})


def test_a_budget_below_one_episode_is_an_error():
    with pytest.raises(ValueError, match="frames=19 is invalid: expected at least one episode"):
        random_search(CONFIG, LAYOUT, RandomSearchConfig(frames=19))
    with pytest.raises(ValueError, match="search="):
        random_search(CONFIG, LAYOUT, dict(frames=1000))
