"""Actors, their flat vectors and the stacked batched forward (moiim.policy)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from mining_env.config import make_config, sample_layout
from mining_env.engine import BatchedMiningEngine, rollout
from moiim.policy import (Actor, GroupedPolicyStack, PolicyStack, actor_to_vector, distinct_rows, n_parameters,
                          random_vectors, vector_to_actor)


def _vectors(n, seed=0, dtype=torch.float32):
    return random_vectors(n, torch.Generator().manual_seed(seed), dtype=dtype)


def test_parameter_count_matches_the_module():
    assert n_parameters() == sum(p.numel() for p in Actor().parameters()) == 20 * 64 + 64 + 2 * (64 * 64 + 64) \
        + 64 * 3 + 3
    assert n_parameters((8,)) == sum(p.numel() for p in Actor((8,)).parameters())


def test_module_vector_and_stack_row_round_trip_losslessly():
    actors = [Actor() for _ in range(3)]
    vectors = torch.stack([actor_to_vector(a) for a in actors])
    stack = PolicyStack.from_actors(actors)
    assert torch.equal(stack.vectors(), vectors)
    assert torch.equal(PolicyStack.from_vectors(vectors).vectors(), vectors)
    for i, actor in enumerate(actors):
        assert torch.equal(actor_to_vector(stack.actor(i)), vectors[i])
        assert torch.equal(actor_to_vector(vector_to_actor(vectors[i])), vectors[i])


@settings(max_examples=20, deadline=None)
@given(st.integers(1, 6), st.integers(1, 5), st.integers(0, 2**31 - 1), st.sampled_from([torch.float32,
                                                                                          torch.float64]))
def test_stacked_forward_equals_each_actor(p, n, seed, dtype):
    vectors = _vectors(p, seed, dtype)
    obs = torch.rand(p, n, 20, generator=torch.Generator().manual_seed(seed), dtype=dtype) * 5
    out = PolicyStack.from_vectors(vectors)(obs)
    tol = 1e-6 if dtype == torch.float32 else 1e-12
    for i in range(p):
        with torch.no_grad():
            want = vector_to_actor(vectors[i])(obs[i])
        torch.testing.assert_close(out[i], want, rtol=tol, atol=tol)
    assert out.abs().max() <= 1.0


def test_act_teams_is_team_major_and_a_rollout_policy():
    b, s = 2, 16
    vectors = _vectors(b * s, 1, torch.float64)
    stack = PolicyStack.from_vectors(vectors)
    obs = torch.rand(b, s, 20, dtype=torch.float64)
    out = stack.act_teams(obs)
    with torch.no_grad():
        for team in range(b):
            for j in range(s):
                want = vector_to_actor(vectors[team * s + j])(obs[team, j])
                torch.testing.assert_close(out[team, j], want, rtol=1e-12, atol=1e-12)
    # The same rollout with agents called one by one.
    config = make_config("c3", max_steps=5)
    layouts = [sample_layout(config, np.random.default_rng(i)) for i in range(b)]
    result = rollout(BatchedMiningEngine(config, layouts, dtype=torch.float64), stack.act_teams, record=True)
    engine = BatchedMiningEngine(config, layouts, dtype=torch.float64)
    obs = engine.reset()
    actors = [vector_to_actor(v) for v in vectors]
    for t in range(5):
        with torch.no_grad():
            actions = torch.stack([torch.stack([actors[team * s + j](obs[team, j]) for j in range(s)])
                                   for team in range(b)])
        torch.testing.assert_close(result.actions[:, t], actions, rtol=1e-12, atol=1e-12)
        obs = engine.step(actions)[0]
    torch.testing.assert_close(result.team_fitness, engine.team_fitness)


def test_random_vectors_are_seeded_and_follow_the_default_init_bounds():
    a, b = _vectors(4, 5), _vectors(4, 5)
    assert torch.equal(a, b) and not torch.equal(a, _vectors(4, 6))
    stack = PolicyStack.from_vectors(a)
    for w, n_in in zip(stack.weights, (20, 64, 64, 64)):
        assert w.abs().max() <= 1 / n_in ** 0.5


def test_bad_shapes_raise():
    with pytest.raises(ValueError, match="expected \\(P, 9859\\)"):
        PolicyStack.from_vectors(torch.zeros(3, 10))
    with pytest.raises(ValueError, match="9859 parameters"):
        vector_to_actor(torch.zeros(10))
    with pytest.raises(ValueError, match="teams \\* agents = 4"):
        PolicyStack.from_vectors(_vectors(4)).act_teams(torch.zeros(1, 3, 20))


def test_random_vectors_scale_multiplies_the_init_bounds():
    base = random_vectors(4, torch.Generator().manual_seed(0))
    assert torch.equal(random_vectors(4, torch.Generator().manual_seed(0), scale=1.0), base)
    torch.testing.assert_close(random_vectors(4, torch.Generator().manual_seed(0), scale=10.0), 10 * base)
    with pytest.raises(ValueError, match="scale=0"):
        random_vectors(4, torch.Generator().manual_seed(0), scale=0)


def test_distinct_rows_groups_equal_rows_within_segments_in_order_of_first_rows():
    a, b, c = _vectors(3, 4)
    vectors = torch.stack([a, b, a, c, b, b])
    inverse, first = distinct_rows(vectors)
    assert inverse.tolist() == [0, 1, 0, 2, 1, 1] and first.tolist() == [0, 1, 3]
    inverse, first = distinct_rows(vectors, segments=np.array([0, 0, 1, 1, 1, 0]))
    assert inverse.tolist() == [0, 1, 2, 3, 4, 1] and first.tolist() == [0, 1, 2, 3, 4]
    nearly_a = a.clone()
    nearly_a[-1] = torch.nextafter(a[-1], torch.tensor(2.0))  # one ulp away: another actor
    assert distinct_rows(torch.stack([a, nearly_a, a]))[0].tolist() == [0, 1, 0]


@settings(max_examples=25, deadline=None)
@given(st.lists(st.integers(0, 5), min_size=1, max_size=40), st.integers(0, 2**31 - 1))
def test_grouped_stack_acts_as_one_row_per_agent(actor_of_row, seed):
    """Any pattern of repeated actors: the same actions as one stack row per agent, to float rounding (a product
    of several rows may sum in another order), and exactly those where an actor has a single row (the same
    one-row product)."""
    actors = _vectors(6, seed)
    rows = torch.tensor(actor_of_row)
    obs = torch.rand(len(rows), 1, 20, generator=torch.Generator().manual_seed(seed)) * 5
    grouped = GroupedPolicyStack(actors[rows])
    assert grouped.n_actors == len(set(actor_of_row))
    want = PolicyStack.from_vectors(actors[rows]).act_teams(obs)
    got = grouped.act_teams(obs)
    torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-6)
    counts = np.bincount(actor_of_row)
    single = torch.from_numpy(counts[actor_of_row] == 1)
    assert torch.equal(got[single], want[single])
