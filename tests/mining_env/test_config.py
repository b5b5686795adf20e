import math
import pickle

import numpy as np
import pytest

from mining_env.config import (Layout, fitness_bounds, layout_for_seed, make_config, normalise_fitness,
                               sample_layout, team_fitness)


def test_a_layout_stays_read_only_after_a_pickle_round_trip():
    layout = pickle.loads(pickle.dumps(layout_for_seed(make_config("c3"))))
    with pytest.raises(ValueError, match="read-only"):
        layout.ore_values[0] = 1.0


def test_sampled_layouts_follow_the_config():
    config = make_config("c4", layout_seed=3)
    a, b = layout_for_seed(config), sample_layout(config, np.random.default_rng(3))
    assert all(np.array_equal(getattr(a, f), getattr(b, f)) for f in ("ore_positions", "ore_radii", "obs_radii"))
    assert a.composition == (6, 6, 6) and list(a.agent_classes) == sorted(a.agent_classes)
    iron = a.ore_types == 0
    assert iron.sum() == 8 and np.all((a.ore_radii[iron] >= 8) & (a.ore_radii[iron] <= 12))
    assert np.all((a.ore_radii[~iron] >= 4) & (a.ore_radii[~iron] <= 8))
    assert np.all((a.agent_starts >= 40) & (a.agent_starts <= 60)) and np.all((a.ore_values >= 2) & (a.ore_values <= 8))


def test_fitness_bounds_and_normalisation_known_answers():
    layout = Layout(ore_positions=[(10, 10)] * 4, ore_types=[0, 0, 1, 1], ore_values=[2.0, 3.0, 4.0, 6.0],
                    ore_radii=[5.0] * 4, agent_classes=[0], agent_starts=[(50, 50)], obs_radii=[12.0])
    config = make_config("c3", psi=8.0)
    # phi_0's bound is all the iron, phi_1's is max over n in {0, 1, 2} of n exp(-n / 8): n = 2.
    np.testing.assert_allclose(fitness_bounds(layout, config), [5.0, 2 * math.exp(-2 / 8)])
    weighted = config.replace(phi1_value_weighted=True)  # the best n most valuable calcite ores: both, 10 e^-1/4
    np.testing.assert_allclose(fitness_bounds(layout, weighted), [5.0, 10 * math.exp(-2 / 8)])
    phi = team_fitness(np.array([True, False, True, False]), layout, config)
    np.testing.assert_allclose(phi, [2.0, math.exp(-1 / 8)])
    np.testing.assert_allclose(normalise_fitness(phi, fitness_bounds(layout, config)),
                               [0.4, math.exp(-1 / 8) / (2 * math.exp(-2 / 8))])
    assert normalise_fitness(np.array([1.0, 1.0]), np.array([0.0, 2.0])).tolist() == [0.0, 0.5]


def test_the_whole_map_family_is_its_rung_with_every_agent_sensing_every_object():
    from mining_env import ENV_IDS, parallel_env
    from mining_env.config import PRESETS, RUNGS, WHOLE_MAP_OBS_RADIUS, rung_of

    for rung in RUNGS:
        spec_radius, whole_map = PRESETS[rung], PRESETS[f"{rung}-wholemap"]
        assert whole_map == spec_radius.replace(obs_radius_range=(WHOLE_MAP_OBS_RADIUS, WHOLE_MAP_OBS_RADIUS))
        assert WHOLE_MAP_OBS_RADIUS > math.hypot(whole_map.map_size, whole_map.map_size)
        assert rung_of(f"{rung}-wholemap") == rung_of(rung) == rung
        assert ENV_IDS[f"{rung}-wholemap"] == f"mining_env/CooperativeMining{rung.upper()}WholeMap-v0"
        # the same seed draws the same world in both families: only the observation radii differ
        a, b = (layout_for_seed(make_config(p, layout_seed=4)) for p in (rung, f"{rung}-wholemap"))
        for name in ("ore_positions", "ore_types", "ore_values", "ore_radii", "agent_classes", "agent_starts"):
            assert np.array_equal(getattr(a, name), getattr(b, name))
        assert np.all(b.obs_radii == WHOLE_MAP_OBS_RADIUS) and np.all(a.obs_radii <= 14)
    # a rover in one corner senses the iron ore in the opposite one (distance 141) only with whole-map sensing
    layout = Layout(ore_positions=[(100, 100)], ore_types=[0], ore_values=[5.0], ore_radii=[8.0],
                    agent_classes=[0, 1, 2], agent_starts=[(0, 0)] * 3, obs_radii=[12.0] * 3)
    whole = Layout(**{**layout.to_dict(), "obs_radii": [WHOLE_MAP_OBS_RADIUS] * 3})
    for world, expected in ((layout, 0.0), (whole, 5.0 / math.hypot(100, 100))):
        env = parallel_env("c1", layout=world, allow_unreachable=True)
        observations, _ = env.reset(seed=0)
        np.testing.assert_allclose(observations["rover_0"][12], expected, rtol=1e-6)
    with pytest.raises(ValueError, match="preset='c5-wholemap' is unknown"):
        rung_of("c5-wholemap")
