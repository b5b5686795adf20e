"""moiim.mainland: NSGA-II over evaluated teams (alg. 3). Sorting and crowding against pymoo and moocore on
random fronts, the maximisation sign, elite choice, tournament preference order, the crossover and mutation
operators, and whole generations (registration, alignment of slots, determinism)."""

import moocore
import scipy.stats
import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from pymoo.core.population import Population
from pymoo.core.problem import Problem
from pymoo.operators.survival.rank_and_crowding import RankAndCrowding
from scipy.stats import chisquare

from moiim.mainland import (crowded_tournament, mutate, next_generation, one_point_crossover, progress_shaped,
                            rank_and_crowding, select_elites)
from moiim.registry import PolicyRegistry
from moiim.teams import Teams

P_MIN = 1e-4  # seeded draws: a fixed outcome; a correct operator passes far above this, a wrong one far below
fronts = arrays(np.float64, st.tuples(st.integers(1, 30), st.just(2)),
                elements=st.integers(0, 6).map(float))  # small integers: many ties and duplicates


def test_known_front_is_sorted_for_maximisation():
    phi = np.array([[1, 1], [2, 2], [0, 3], [3, 0], [1, 0]], dtype=float)
    rank, crowding = rank_and_crowding(phi)
    assert rank.tolist() == [1, 0, 0, 0, 2]  # (2,2), (0,3), (3,0) dominate; (1,0) is below (1,1)
    # front 0 sorted on phi_0 is (0,3), (2,2), (3,0): the middle point's gaps are 3/3 and 3/3, over 2 objectives
    assert crowding[[2, 3]].tolist() == [np.inf, np.inf] and crowding[1] == pytest.approx(1.0)
    assert sorted(select_elites(rank, crowding, 4, np.random.default_rng(0))[:2].tolist()) == [2, 3]  # both inf
    assert select_elites(rank, crowding, 4, np.random.default_rng(0))[2:].tolist() == [1, 0]


@settings(max_examples=60, deadline=None)
@given(fronts)
def test_ranks_agree_with_moocore(phi):
    rank, _ = rank_and_crowding(phi)
    assert rank.tolist() == moocore.pareto_rank(phi, maximise=True).tolist()


def _reference_crowding(points):
    """Deb et al. 2002, eq. in section III-B, divided by the number of objectives (pymoo's normalisation)."""
    n, m = points.shape
    if n <= 2:
        return np.full(n, np.inf)
    d = np.zeros(n)
    for j in range(m):
        order = np.argsort(points[:, j], kind="mergesort")
        span = points[order[-1], j] - points[order[0], j]
        d[order[0]] = d[order[-1]] = np.inf
        for a, i, b in zip(order[:-2], order[1:-1], order[2:]):
            d[i] += (points[b, j] - points[a, j]) / span if span > 0 else 0.0
    return d / m


def test_crowding_agrees_with_the_textbook_definition_on_random_fronts():
    rng = np.random.default_rng(0)
    for _ in range(50):
        phi = rng.uniform(0, 10, size=(rng.integers(3, 40), 2))
        rank, crowding = rank_and_crowding(phi)
        for r in np.unique(rank):
            front = np.flatnonzero(rank == r)
            np.testing.assert_allclose(crowding[front], _reference_crowding(phi[front]), rtol=1e-12)


def _pymoo_survival(phi, n_survive):
    """pymoo's NSGA-II survival on the minimisation problem ``-Phi``."""
    pop = Population.new("F", -phi, "index", np.arange(len(phi)))
    return RankAndCrowding().do(Problem(n_var=1, n_obj=2), pop, n_survive=n_survive,
                                random_state=np.random.default_rng(0))


def test_rank_and_crowding_equal_pymoos_on_minus_phi():
    rng = np.random.default_rng(2)
    for _ in range(30):
        phi = rng.uniform(0, 10, size=(rng.integers(1, 40), 2))
        survivors = _pymoo_survival(phi, len(phi))
        index = survivors.get("index").astype(int)
        rank, crowding = rank_and_crowding(phi)
        assert rank[index].tolist() == survivors.get("rank").astype(int).tolist()
        assert crowding[index].tolist() == survivors.get("crowding").tolist()


def test_elites_agree_with_pymoo_rank_and_crowding_survival_on_minus_phi():
    rng = np.random.default_rng(1)
    for _ in range(50):
        m = int(rng.integers(4, 40))
        phi = rng.uniform(0, 10, size=(m, 2))
        e = int(rng.integers(1, m))
        rank, crowding = rank_and_crowding(phi)
        ours = select_elites(rank, crowding, e, rng)
        survivors = _pymoo_survival(phi, e)
        theirs = survivors.get("index").astype(int)
        # pymoo breaks exact ties at random: compare the (rank, crowding) profiles, and the sets when untied
        ours_key = sorted(zip(rank[ours], crowding[ours]))
        theirs_key = sorted(zip(survivors.get("rank").astype(int), survivors.get("crowding")))
        assert ours_key == theirs_key
        order = np.lexsort((-crowding, rank))
        if e == m or (rank[order[e - 1]], crowding[order[e - 1]]) != (rank[order[e]], crowding[order[e]]):
            assert set(ours.tolist()) == set(theirs.tolist())


def test_fully_tied_teams_are_drawn_as_elites_at_random():
    # Before any ore is refined every team has Phi = 0: every team must have its chance to be an elite.
    rank, crowding = rank_and_crowding(np.zeros((20, 2)))
    rng = np.random.default_rng(0)
    counts = np.bincount(np.concatenate([select_elites(rank, crowding, 5, rng) for _ in range(2000)]),
                         minlength=20)
    assert scipy.stats.chisquare(counts).pvalue > P_MIN  # uniform: each team 500 times in expectation


def test_progress_shaping_orders_teams_that_refine_the_same_ores_and_keeps_every_other_order():
    # Three teams with Phi (0, 0): nothing refined. Team 1 discovered ores worth 6 and excavated 2; team 2
    # discovered 3; team 0 nothing. The layout's ores are worth 20, so progress is 8 / 60 and 3 / 60.
    phi = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [2.0, 0.5]])
    credits = np.array([[0.0, 0, 0], [6, 2, 0], [3, 0, 0], [0, 0, 0]])
    shaped = progress_shaped(phi, credits, total_value=20.0, bonus=0.01)
    np.testing.assert_allclose(shaped[:3, 0], [0.0, 0.01 * 8 / 60, 0.01 * 3 / 60], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(shaped[:, 0] - phi[:, 0], shaped[:, 1] - phi[:, 1])
    rank, _ = rank_and_crowding(shaped)
    assert rank.tolist() == [3, 1, 2, 0]  # the team that refined stays first; the ties are broken by progress
    assert rank_and_crowding(phi)[0].tolist() == [1, 1, 1, 0]
    with pytest.raises(ValueError, match="class_credits has shape"):
        progress_shaped(phi, credits[:, :2], 20.0, 0.01)
    with pytest.raises(ValueError, match="total_value=0.0"):
        progress_shaped(phi, credits, 0.0, 0.01)


@settings(max_examples=60, deadline=None)
@given(fronts, st.integers(0, 2**32 - 1))
def test_progress_below_the_smallest_step_orders_each_objective_by_phi_then_progress(phi, seed):
    credits = np.random.default_rng(seed).uniform(0, 10, (len(phi), 3))
    shaped = progress_shaped(phi, credits, total_value=10.0, bonus=0.5)  # Phi's steps here are 1 > 0.5
    progress = credits.sum(axis=1)
    for i in range(2):
        by_phi = np.sign(phi[:, None, i] - phi[None, :, i])
        lexicographic = np.where(by_phi != 0, by_phi, np.sign(progress[:, None] - progress[None]))
        assert np.array_equal(np.sign(shaped[:, None, i] - shaped[None, :, i]), lexicographic)


def test_tournament_preference_order():
    """Five candidates strictly ordered by (rank, -crowding): in a tournament of two distinct uniform draws the
    i-th best (0-based) of n wins with probability 2 (n - 1 - i) / (n (n - 1))."""
    rank = np.array([1, 0, 2, 0, 1, 9])
    crowding = np.array([0.5, 0.1, 3.0, np.inf, 2.0, 0.0])
    candidates = np.array([0, 1, 2, 3, 4])  # best to worst: 3 (0, inf), 1 (0, .1), 4 (1, 2), 0 (1, .5), 2
    rng = np.random.default_rng(0)
    wins = np.bincount([crowded_tournament(rank, crowding, candidates, rng) for _ in range(20000)], minlength=6)
    assert wins[5] == 0  # never a non-candidate
    n, best_first = 5, [3, 1, 4, 0, 2]
    expected = np.array([2 * (n - 1 - i) / (n * (n - 1)) for i in range(n)]) * 20000
    assert wins[best_first[-1]] == 0  # the worst never wins
    assert chisquare(wins[best_first[:-1]], expected[:-1]).pvalue > P_MIN
    # a full tie is a fair coin
    tie = np.bincount([crowded_tournament(np.zeros(2, int), np.ones(2), np.arange(2), rng) for _ in range(4000)])
    assert chisquare(tie).pvalue > P_MIN


def test_one_point_crossover_takes_a_head_from_one_parent_and_the_tail_from_the_other():
    a, b = torch.zeros(5), torch.ones(5)
    rng = np.random.default_rng(0)
    outcomes = []
    for _ in range(8000):
        child = one_point_crossover(a, b, rng)
        cut = int(np.flatnonzero(child != child[0])[0])  # both parents always contribute
        assert torch.equal(child[:cut], torch.full((cut,), child[0].item()))
        assert torch.equal(child[cut:], torch.full((5 - cut,), 1 - child[0].item()))
        outcomes.append(2 * (cut - 1) + int(child[0].item()))
    # cut uniform on 1..4, head from either parent: 8 equally likely children
    assert chisquare(np.bincount(outcomes, minlength=8)).pvalue > P_MIN
    with pytest.raises(ValueError, match="same length"):
        one_point_crossover(torch.zeros(4), torch.zeros(5), rng)


def test_mutation_perturbs_the_fraction_with_noise_proportional_to_each_weight():
    rng = np.random.default_rng(0)
    w = torch.from_numpy(rng.uniform(0.5, 2.0, size=2000) * rng.choice([-1, 1], size=2000))
    ratios = []
    for _ in range(50):
        out = mutate(w, rng, fraction=0.15, std_scale=0.1)
        changed = out != w
        assert int(changed.sum()) == 300  # round(0.15 * 2000) distinct weights
        ratios.append(((out - w)[changed] / w[changed].abs()).numpy())
    ratios = np.concatenate(ratios)  # (w' - w) / |w| ~ N(0, 0.1^2): 15000 draws
    assert abs(ratios.mean()) < 0.005 and abs(ratios.std() - 0.1) < 0.005
    zero = torch.zeros(10)
    assert torch.equal(mutate(zero, rng, fraction=1.0), zero)  # MERL's rule: zero weights never move
    assert w.dtype == mutate(w, rng).dtype


# -- whole generations ----------------------------------------------------------------------------------------
D = 6


def _population(seed=0, n_policies=12):
    """A registry of ``n_policies`` per class and 6 teams of 6 slots with mixed compositions."""
    reg = PolicyRegistry(D)
    gen = torch.Generator().manual_seed(seed)
    for c in range(3):
        reg.add(torch.randn(n_policies, D, generator=gen), c, "init", 0)
    rng = np.random.default_rng(seed)
    classes = np.sort(rng.integers(0, 3, size=(6, 6)), axis=1)
    ids = classes * n_policies + rng.integers(0, n_policies, size=(6, 6))
    return reg, Teams(ids, classes)


def test_generation_keeps_elites_and_registers_every_new_policy_with_its_parents():
    reg, teams = _population()
    phi = np.array([[5, 0], [0, 5], [1, 1], [2, 2], [0, 0], [3, 3]], dtype=float)  # front: 0, 1, 5 > 3 > 2 > 4
    before = len(reg)
    out = next_generation(teams, phi, reg, np.random.default_rng(0), generation=7, n_elites=2)
    assert out.rank.tolist() == [0, 0, 2, 1, 3, 0]
    assert sorted(out.elites.tolist()) == [0, 1]  # front 0 crowding: both extremes inf (a tie), (3,3) finite
    assert np.array_equal(out.teams.ids[:2], teams.ids[out.elites])
    assert np.array_equal(out.teams.classes[:2], teams.classes[out.elites])
    assert len(out.teams) == 6 and out.teams.team_size == 6
    non_elite_layouts = {tuple(r) for r in teams.classes[2:]}
    elite_ids = set(teams.ids[:2].ravel().tolist())
    for child_ids, child_classes in zip(out.teams.ids[2:], out.teams.classes[2:]):
        assert tuple(child_classes) in non_elite_layouts  # the new team has a non-elite team's slots
        for pid, cls in zip(child_ids, child_classes):
            assert reg.classes([pid])[0] == cls
            if pid >= before:
                assert reg.generation(pid) == 7
                parents = reg.parents(pid)
                assert all(reg.classes([p])[0] == cls for p in parents)
                if reg.origin(pid).startswith("crossover"):
                    assert parents[1] in elite_ids and parents[0] != parents[1]


def test_slots_of_a_class_the_elite_lacks_keep_their_policy():
    reg = PolicyRegistry(D)
    reg.add(torch.randn(6, D, generator=torch.Generator().manual_seed(0)), [0, 0, 0, 1, 1, 2], "init", 0)
    teams = Teams([[0, 1, 2], [1, 3, 5], [2, 4, 5]], [[0, 0, 0], [0, 1, 2], [0, 1, 2]])
    phi = np.array([[9, 9], [0, 0], [0, 0]], dtype=float)  # team 0 (rovers only) is the one elite
    out = next_generation(teams, phi, reg, np.random.default_rng(0), 1, n_elites=1, mutation_prob=0.0)
    assert (out.teams.ids[1:, 0] >= 6).any()  # this seed crosses at least one rover
    for child in out.teams.ids[1:]:
        assert child[1] in (3, 4) and child[2] == 5  # excavator and refiner: no partner, kept as they are
        rover = int(child[0])
        if rover < 6:  # the elite partner drawn was the slot's own policy: nothing to cross
            assert rover in (1, 2)
            continue
        assert reg.origin(rover) == "crossover" and reg.parents(rover)[1] in (0, 1, 2)
        v, (own, partner) = reg.vectors([rover])[0], reg.vectors(list(reg.parents(rover)))
        assert bool(((v == own) | (v == partner)).all())  # every weight from one of the two parents


def test_a_policy_in_several_slots_becomes_one_new_policy_in_all_of_them():
    reg = PolicyRegistry(D)
    reg.add(torch.randn(6, D, generator=torch.Generator().manual_seed(1)), [0, 0, 0, 1, 1, 1], "init", 0)
    # shared teams: every slot of a class plays one policy
    teams = Teams([[0, 0, 3, 3, 3], [1, 1, 4, 4, 4], [2, 2, 5, 5, 5]], [[0, 0, 1, 1, 1]] * 3)
    phi = np.array([[9, 9], [0, 0], [0, 0]], dtype=float)
    for seed in range(5):
        out = next_generation(teams, phi, reg, np.random.default_rng(seed), 1, n_elites=1, mutation_prob=0.5)
        for child in out.teams.ids[1:]:
            assert child[0] == child[1] and child[2] == child[3] == child[4]
            assert child[0] >= 6 and child[2] >= 6  # crossed with the elite's policy: a new policy
    assert len(reg) == 6 + 5 * 2 * 2  # per generation: two children, one new policy per class each


def test_team_crossover_hands_a_contiguous_head_or_tail_of_whole_elite_policies_to_the_child():
    reg = PolicyRegistry(D)
    reg.add(torch.randn(12, D, generator=torch.Generator().manual_seed(2)), [0] * 4 + [1] * 4 + [2] * 4, "init", 0)
    elite = [0, 1, 4, 5, 8, 9]  # x: two policies per class
    teams = Teams([elite, [2, 3, 6, 7, 10, 11]], [[0, 0, 1, 1, 2, 2]] * 2)
    phi = np.array([[1.0, 1.0], [0.0, 0.0]])
    rng, sides = np.random.default_rng(0), set()
    for _ in range(200):
        out = next_generation(teams, phi, reg, rng, 1, n_elites=1, mutation_prob=0.0, crossover="team")
        child = out.teams.ids[1]
        assert len(reg) == 12  # no mutation: team crossover makes no new policy
        taken = np.array([pid not in (2, 3, 6, 7, 10, 11) for pid in child])
        for s, pid in enumerate(child):  # every slot holds a policy of its own class; a taken one, the elite's
            assert reg.classes([pid])[0] == out.teams.classes[1][s]
            assert not taken[s] or pid in elite
        assert 0 < taken.sum() < 6 and (taken[0] or taken[-1])
        assert (np.diff(taken.astype(int)) != 0).sum() == 1  # one cut: a head or a tail
        sides.add("head" if taken[0] else "tail")
    assert sides == {"head", "tail"}
    out = next_generation(teams, phi, reg, rng, 1, n_elites=1, mutation_prob=1.0, crossover="team")
    assert all(reg.origin(p) == "mutation" for p in out.teams.ids[1]) and len(reg) == 18
    parents = [reg.parents(p)[0] for p in out.teams.ids[1]]  # the policy perturbed: y's own or the elite's
    assert all(reg.classes([p])[0] == c for p, c in zip(parents, out.teams.classes[1]))
    from_elite = np.isin(parents, elite)
    assert 0 < from_elite.sum() < 6 and (np.diff(from_elite.astype(int)) != 0).sum() == 1


def test_mutation_probability_and_origins():
    reg, teams = _population(seed=3, n_policies=40)
    rng = np.random.default_rng(5)
    phi = rng.uniform(size=(6, 2))
    before = len(reg)
    origins = []
    for _ in range(40):
        out = next_generation(teams, phi, reg, rng, 1, n_elites=1, mutation_prob=0.3)
        origins += [reg.origin(p) if p >= before else "kept" for p in out.teams.ids[1:].ravel()]
    origins = np.array(origins)
    crossed = np.isin(origins, ["crossover", "crossover+mutation"])
    mutated = np.isin(origins, ["mutation", "crossover+mutation"])
    assert len(origins) == 40 * 5 * 6
    n, k = len(origins), int(mutated.sum())
    assert abs(k / n - 0.3) < 4 * np.sqrt(0.3 * 0.7 / n)  # binomial, 4 sigma, seeded
    assert crossed.any() and (origins == "kept").any()


def test_same_seed_same_generation():
    outs = []
    for _ in range(2):
        reg, teams = _population(seed=4)
        rng = np.random.default_rng(11)
        for g in range(3):
            teams = next_generation(teams, rng.uniform(size=(6, 2)), reg, rng, g + 1, n_elites=2).teams
        outs.append((teams.ids.copy(), reg.vectors(np.arange(len(reg)))))
    assert np.array_equal(outs[0][0], outs[1][0]) and torch.equal(outs[0][1], outs[1][1])


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 6))
def test_generation_invariants(seed, n_elites):
    reg, teams = _population(seed=seed % 50)
    rng = np.random.default_rng(seed)
    phi = rng.integers(0, 4, size=(6, 2)).astype(float)
    out = next_generation(teams, phi, reg, rng, 1, n_elites=n_elites)
    assert len(out.teams) == len(teams) and out.teams.team_size == teams.team_size
    assert np.array_equal(out.teams.ids[:n_elites], teams.ids[out.elites])
    keys = list(zip(out.rank[out.elites], -out.crowding[out.elites]))
    assert keys == sorted(keys)  # elites best first
    worst_elite = keys[-1]
    others = np.setdiff1d(np.arange(6), out.elites)
    assert all((out.rank[i], -out.crowding[i]) >= worst_elite for i in others)


@pytest.mark.parametrize("kwargs, match", [
    (dict(phi=np.zeros((5, 2))), "phi"),
    (dict(phi=np.zeros((6, 3))), "phi"),
    (dict(phi=np.full((6, 2), np.nan)), "NaN"),
    (dict(n_elites=0), "n_elites"),
    (dict(n_elites=7), "n_elites"),
    (dict(mutation_prob=1.5), "mutation_prob"),
    (dict(mutation_fraction=-0.1), "mutation_fraction"),
    (dict(crossover="uniform"), "crossover='uniform'"),
])
def test_bad_generation_arguments_raise(kwargs, match):
    reg, teams = _population()
    args = dict(teams=teams, phi=np.zeros((6, 2)), registry=reg, rng=np.random.default_rng(0), generation=1,
                n_elites=2) | kwargs
    with pytest.raises(ValueError, match=match):
        next_generation(**args)


def test_generations_climb_a_toy_bi_objective_problem():
    """Phi(team) = (mean of the first half of its policies' weights, mean of the second half): elitism keeps the
    front's extremes, crossover and mutation find better ones, so the front's hypervolume grows."""
    reg, teams = _population(seed=9)
    rng = np.random.default_rng(9)

    def evaluate(teams):
        w = reg.vectors(teams.ids.ravel()).reshape(len(teams), teams.team_size, D)
        return torch.stack([w[..., :D // 2].mean((1, 2)), w[..., D // 2:].mean((1, 2))], 1).double().numpy()

    phi = evaluate(teams)
    ref = phi.min(axis=0) - 1.0
    start = moocore.hypervolume(phi, ref=ref, maximise=True)
    best = phi.max(axis=0)
    for g in range(30):
        teams = next_generation(teams, phi, reg, rng, g + 1, n_elites=2).teams
        phi = evaluate(teams)
        assert (phi.max(axis=0) >= best).all()  # the elites hold the extremes of the front
        best = phi.max(axis=0)
    assert moocore.hypervolume(phi, ref=ref, maximise=True) > 1.5 * start  # seed 9: 2.30 -> 4.31
