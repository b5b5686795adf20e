"""moiim.migration: the elites stay, the rest is sampled from the elite archives' pools with mu."""

import numpy as np
import pytest
from scipy.stats import chisquare

from moiim.migration import migrate
from moiim.teams import Teams

P_MIN = 1e-4  # seeded draws: a fixed outcome; a correct sampler passes far above this, a wrong one far below
POOLS = [np.array([100, 101]), np.array([200, 201, 202]), np.array([300])]


def _population(n_teams):
    """Teams of ids 0..: nothing in them comes from POOLS, so every migrant is recognisable."""
    classes = np.tile([0, 0, 1, 1, 2, 2], (n_teams, 1))
    return Teams(np.arange(6 * n_teams).reshape(n_teams, 6), classes)


def test_elites_are_kept_and_the_rest_is_sampled_with_mu():
    teams = _population(3000)
    mu = np.array([0.6, 0.1, 0.3])
    out = migrate(teams, 4, POOLS, mu, np.random.default_rng(0))
    assert len(out) == 3000 and out.team_size == 6
    assert np.array_equal(out.ids[:4], teams.ids[:4]) and np.array_equal(out.classes[:4], teams.classes[:4])
    migrants, classes = out.ids[4:], out.classes[4:]
    assert (migrants // 100 - 1 == classes).all()  # every migrant comes from its own class's pool
    counts = np.bincount(classes.ravel(), minlength=3)
    assert chisquare(counts, mu * counts.sum()).pvalue > P_MIN
    assert chisquare(counts).pvalue < 1e-12  # far from uniform: the test has power
    excavators = migrants[classes == 1]
    assert chisquare([(excavators == pid).sum() for pid in POOLS[1]]).pvalue > P_MIN


def test_migration_is_seeded_and_validates_the_elite_count():
    teams = _population(10)
    a = migrate(teams, 2, POOLS, np.ones(3) / 3, np.random.default_rng(5))
    b = migrate(teams, 2, POOLS, np.ones(3) / 3, np.random.default_rng(5))
    assert np.array_equal(a.ids, b.ids)
    assert np.array_equal(migrate(teams, 10, POOLS, np.ones(3) / 3, np.random.default_rng(0)).ids, teams.ids)
    for bad in (-1, 11, 2.0):
        with pytest.raises(ValueError, match="n_elites"):
            migrate(teams, bad, POOLS, np.ones(3) / 3, np.random.default_rng(0))
