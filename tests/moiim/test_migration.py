"""moiim.migration: the elites stay, the rest is sampled from the elite archives' pools with mu."""

import numpy as np
import pytest
import torch
from scipy.stats import chisquare

from moiim.archives import EliteArchive, NoveltyArchive
from moiim.composition import softmax, update_weights
from moiim.mainland import next_generation
from moiim.migration import migrate
from moiim.registry import PolicyRegistry
from moiim.sampling import sample_parent
from moiim.teams import Teams, sample_teams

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


def test_shared_migrants_play_one_policy_per_class_and_the_elites_are_kept():
    teams = _population(200)
    out = migrate(teams, 3, POOLS, np.ones(3) / 3, np.random.default_rng(1), shared=True)
    assert np.array_equal(out.ids[:3], teams.ids[:3])
    for ids, classes in zip(out.ids[3:], out.classes[3:]):
        assert (ids // 100 - 1 == classes).all()
        assert all(len(np.unique(ids[classes == c])) == 1 for c in np.unique(classes))


def test_migration_is_seeded_and_validates_the_elite_count():
    teams = _population(10)
    a = migrate(teams, 2, POOLS, np.ones(3) / 3, np.random.default_rng(5))
    b = migrate(teams, 2, POOLS, np.ones(3) / 3, np.random.default_rng(5))
    assert np.array_equal(a.ids, b.ids)
    assert np.array_equal(migrate(teams, 10, POOLS, np.ones(3) / 3, np.random.default_rng(0)).ids, teams.ids)
    for bad in (-1, 11, 2.0):
        with pytest.raises(ValueError, match="n_elites"):
            migrate(teams, bad, POOLS, np.ones(3) / 3, np.random.default_rng(0))


def _cycle(seed):
    """Two periods of alg. 2 on a toy fitness, with every bookkeeping piece: mainland generations, elite and
    novelty archives, a chi draw and an island product, the mu update, migration."""
    d, rng, gen = 8, np.random.default_rng(seed), torch.Generator().manual_seed(seed)
    reg = PolicyRegistry(d)
    pools = [reg.add(torch.randn(6, d, generator=gen), c, "init", 0) for c in range(3)]
    w = np.zeros(3)
    teams = sample_teams(8, 6, softmax(w), pools, rng)

    def describe(ids):  # a stand-in encoder: the first two weights
        return reg.vectors(ids)[:, :2]

    elite = [EliteArchive(c, 2) for c in range(3)]
    novelty = [NoveltyArchive(2) for _ in range(3)]
    g = 0
    for _ in range(2):
        for _ in range(3):
            phi = reg.vectors(teams.ids.ravel()).reshape(8, 6, d)[..., :2].mean(1).abs().double().numpy()
            reg.record_evaluations(teams, phi)
            for c in range(3):
                novelty[c].add(teams.policies_of_class(c), describe)
            g += 1
            out = next_generation(teams, phi, reg, rng, g, n_elites=2)
            teams = out.teams
        for c in range(3):
            elite[c].refresh(teams[:2], phi[out.elites], out.rank[out.elites] == 0, describe)
            if len(elite[c]):
                parent = sample_parent(elite[c], "biased", rng, (0.5, 0.5))
                (product,) = reg.add(reg.vectors([parent]) + 0.01, c, "es", g, [(parent,)])
                elite[c].add([product], describe)
                novelty[c].add([product], describe)
        credits = np.abs(phi).sum(axis=0).tolist() + [0.5]
        w = update_weights(w, np.array(credits))
        teams = migrate(teams, 2, [e.ids for e in elite], softmax(w), rng)
    return teams, reg, elite, novelty


def test_a_seeded_bookkeeping_cycle_is_bit_identical_and_the_archives_follow_their_rules():
    (t1, r1, e1, n1), (t2, r2, e2, n2) = _cycle(3), _cycle(3)
    assert np.array_equal(t1.ids, t2.ids) and r1.lineage().equals(r2.lineage())
    for a, b in zip(e1 + n1, e2 + n2):
        assert np.array_equal(a.ids, b.ids) and np.array_equal(a.descriptors, b.descriptors)
    for c in range(3):
        last_period = max(r1.generation(i) for i in range(len(r1)))
        new_products = [i for i in e1[c].ids if r1.origin(i) == "es" and r1.generation(i) == last_period]
        assert len(new_products) <= 1 and all(r1.classes(e1[c].ids) == c)  # older products may still be elite
        assert set(e1[c].ids.tolist()) <= set(n1[c].ids.tolist())  # what is elite has played or is a product
    played = set(np.flatnonzero(r1.n_teams(np.arange(len(r1))) > 0).tolist())
    assert set(np.concatenate([n.ids for n in n1]).tolist()) - played <= {
        i for i in range(len(r1)) if r1.origin(i) == "es"}  # the novelty archives hold players and products
