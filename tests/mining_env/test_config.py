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
