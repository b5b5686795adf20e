"""moiim.teams: the Teams container and team sampling from mu (spec 3: class ~ Categorical(mu), then a uniform
policy of that class)."""

import numpy as np
import pytest
from scipy.stats import chisquare

from moiim.teams import Teams, sample_teams

POOLS = [np.array([10, 11, 12]), np.array([20, 21, 22, 23, 24]), np.array([30, 31])]
P_MIN = 1e-4  # seeded draws: a fixed outcome; a correct sampler passes far above this, a wrong one far below


def _class_of(ids):
    return ids // 10 - 1


def test_teams_known_answer():
    teams = Teams.from_unsorted([[30, 10, 20, 10], [21, 22, 31, 11]], [[2, 0, 1, 0], [1, 1, 2, 0]])
    assert teams.classes.tolist() == [[0, 0, 1, 2], [0, 1, 1, 2]]
    assert teams.ids.tolist() == [[10, 10, 20, 30], [11, 21, 22, 31]]
    assert teams.composition().tolist() == [[2, 1, 1], [1, 2, 1]]
    assert teams.policies_of_class(0).tolist() == [10, 11]
    assert len(teams) == 2 and teams.team_size == 4
    assert teams[1].ids.tolist() == [[11, 21, 22, 31]]
    assert Teams.concatenate([teams[1], teams[:1]]).ids.tolist() == [[11, 21, 22, 31], [10, 10, 20, 30]]
    with pytest.raises(ValueError):
        teams.ids[0, 0] = 5  # read-only


@pytest.mark.parametrize("ids, classes, match", [
    ([[1, 2]], [[1, 0]], "sorted by class"),
    ([[1, 2]], [[0, 3]], "classes"),
    ([[1, -2]], [[0, 1]], "negative"),
    ([[1, 2]], [[0, 1, 1]], "shape"),
    ([1, 2], [0, 1], "shape"),
])
def test_bad_teams_raise(ids, classes, match):
    with pytest.raises(ValueError, match=match):
        Teams(ids, classes)


def test_slot_classes_follow_mu():
    mu = np.array([0.5, 0.3, 0.2])
    teams = sample_teams(4000, 16, mu, POOLS, np.random.default_rng(0))
    assert (np.diff(teams.classes, axis=1) >= 0).all()
    assert (_class_of(teams.ids) == teams.classes).all()  # every policy comes from its class's pool
    counts = np.bincount(teams.classes.ravel(), minlength=3)
    assert chisquare(counts, mu * counts.sum()).pvalue > P_MIN
    # the same counts are firmly rejected against a wrong mu: the test has power
    assert chisquare(counts, np.full(3, counts.sum() / 3)).pvalue < 1e-12


def test_shared_teams_give_every_slot_of_a_class_one_policy_drawn_uniformly_per_team():
    mu = np.array([0.5, 0.3, 0.2])
    teams = sample_teams(3000, 16, mu, POOLS, np.random.default_rng(3), shared=True)
    assert (_class_of(teams.ids) == teams.classes).all()
    counts = np.bincount(teams.classes.ravel(), minlength=3)
    assert chisquare(counts, mu * counts.sum()).pvalue > P_MIN  # classes still follow mu slot by slot
    for c, pool in enumerate(POOLS):
        per_team = [np.unique(row[cls == c]) for row, cls in zip(teams.ids, teams.classes) if (cls == c).any()]
        assert all(len(ids) == 1 for ids in per_team)  # one policy per class per team
        drawn = np.array([ids[0] for ids in per_team])
        assert chisquare([(drawn == pid).sum() for pid in pool]).pvalue > P_MIN
    per_slot = sample_teams(3000, 16, mu, POOLS, np.random.default_rng(3))
    assert any(len(np.unique(row[cls == 1])) > 1 for row, cls in zip(per_slot.ids, per_slot.classes))


def test_a_fixed_composition_gives_every_team_those_classes_and_draws_no_class():
    layout = np.array([0, 0, 1, 1, 2, 2])
    teams = sample_teams(500, 6, np.array([0.9, 0.05, 0.05]), POOLS, np.random.default_rng(4), classes=layout)
    assert (teams.classes == layout).all()  # whatever mu says
    assert (_class_of(teams.ids) == teams.classes).all()
    for c, pool in enumerate(POOLS):
        drawn = teams.ids[teams.classes == c]
        assert chisquare([(drawn == pid).sum() for pid in pool]).pvalue > P_MIN
    with pytest.raises(ValueError, match=r"classes=\[0, 1\] is invalid: expected 6 class indices"):
        sample_teams(2, 6, np.ones(3) / 3, POOLS, np.random.default_rng(0), classes=np.array([0, 1]))
    empty = [POOLS[0], np.array([], dtype=np.int64), POOLS[2]]
    with pytest.raises(ValueError, match=r"whose pools hold a policy \(pool sizes \[3, 0, 2\]\)"):
        sample_teams(2, 6, np.ones(3) / 3, empty, np.random.default_rng(0), classes=layout)


def test_policies_are_uniform_within_their_class_pool():
    teams = sample_teams(3000, 16, np.ones(3) / 3, POOLS, np.random.default_rng(1))
    for c, pool in enumerate(POOLS):
        drawn = teams.ids[teams.classes == c]
        counts = np.array([(drawn == pid).sum() for pid in pool])
        assert counts.sum() == len(drawn)
        assert chisquare(counts).pvalue > P_MIN


def test_a_class_with_an_empty_pool_is_never_drawn_and_mu_is_conditioned():
    pools = [POOLS[0], np.array([], dtype=np.int64), POOLS[2]]
    teams = sample_teams(2000, 16, np.array([0.25, 0.5, 0.25]), pools, np.random.default_rng(2))
    counts = np.bincount(teams.classes.ravel(), minlength=3)
    assert counts[1] == 0
    assert chisquare(counts[[0, 2]]).pvalue > P_MIN  # mu conditioned on {0, 2}: one half each
    with pytest.raises(ValueError, match="no class with mu > 0"):
        sample_teams(1, 4, np.array([0.0, 1.0, 0.0]), pools, np.random.default_rng(0))


def test_same_seed_same_teams():
    a = sample_teams(50, 16, np.array([0.2, 0.3, 0.5]), POOLS, np.random.default_rng(7))
    b = sample_teams(50, 16, np.array([0.2, 0.3, 0.5]), POOLS, np.random.default_rng(7))
    assert np.array_equal(a.ids, b.ids) and np.array_equal(a.classes, b.classes)


@pytest.mark.parametrize("kwargs, match", [
    (dict(mu=np.array([0.5, 0.5, 0.5])), "mu"),
    (dict(mu=np.array([1.2, -0.2, 0.0])), "mu"),
    (dict(mu=np.array([0.5, 0.5])), "mu"),
    (dict(pools=POOLS[:2]), "pools"),
    (dict(n_teams=-1), "n_teams"),
    (dict(team_size=0), "team_size"),
])
def test_bad_sampling_arguments_raise(kwargs, match):
    args = dict(n_teams=3, team_size=4, mu=np.ones(3) / 3, pools=POOLS, rng=np.random.default_rng(0)) | kwargs
    with pytest.raises(ValueError, match=match):
        sample_teams(**args)
