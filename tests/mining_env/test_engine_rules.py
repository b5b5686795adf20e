"""The batched engine on explicit scenarios with known answers, its batch semantics, and its bad input."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from mining_env.config import Layout, make_config, sample_layout, team_fitness
from mining_env.cooperative_mining import quadrant as reference_quadrant
from mining_env.engine import BatchedMiningEngine, _quadrant, rollout


def _layout(ores, agents, obs_radius=20.0) -> Layout:
    """``ores``: (x, y, type, value, radius) rows; ``agents``: (x, y, class) rows."""
    ores, agents = np.asarray(ores, float), np.asarray(agents, float)
    return Layout(ores[:, :2], ores[:, 2].astype(int), ores[:, 3], ores[:, 4], agents[:, 2].astype(int),
                  agents[:, :2], np.full(len(agents), obs_radius))


def _engine(layout, dtype=torch.float64, **overrides) -> BatchedMiningEngine:
    """These scenarios isolate a rule with a partial team (two rovers, one excavator), which can never refine an
    ore: they ask for that with ``allow_unreachable``."""
    return BatchedMiningEngine(make_config("c3", allow_unreachable=True, **overrides), layout, dtype=dtype)


def _act(*rows) -> torch.Tensor:
    return torch.tensor([rows], dtype=torch.float64)


def test_quadrant_axes_and_origin_follow_the_atan2_rule():
    # +x, +y, -x, -y axes, the origin, and one vector inside each quadrant.
    dx = torch.tensor([1.0, 0.0, -1.0, 0.0, 0.0, 1.0, -1.0, -1.0, 1.0], dtype=torch.float64)
    dy = torch.tensor([0.0, 1.0, 0.0, -1.0, 0.0, 1.0, 1.0, -1.0, -1.0], dtype=torch.float64)
    assert _quadrant(dx, dy).tolist() == [0, 1, 2, 3, 0, 0, 1, 2, 3]
    assert _quadrant(dx, dy).tolist() == reference_quadrant(np.stack([dx.numpy(), dy.numpy()], 1)).tolist()


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_quadrant_equals_reference_on_random_and_axis_aligned_offsets(seed):
    rng = np.random.default_rng(seed)
    delta = rng.uniform(-50, 50, (500, 2))
    delta[rng.uniform(size=500) < 0.2, 0] = 0.0  # exact zeros: the cases where only the rule decides
    delta[rng.uniform(size=500) < 0.2, 1] = 0.0
    got = _quadrant(torch.as_tensor(delta[:, 0]), torch.as_tensor(delta[:, 1])).numpy()
    np.testing.assert_array_equal(got, reference_quadrant(delta))


def test_coupled_workers_advance_one_stage_per_step_and_credit_their_class():
    # One iron ore (value 4, radius 5) at the centre; coupling 2. Two rovers and two excavators on the ore,
    # a refiner far away.
    layout = _layout([(50, 50, 0, 4.0, 5.0)],
                     [(50, 50, 0), (52, 50, 0), (50, 52, 1), (48, 50, 1), (90, 90, 2)])
    engine = _engine(layout, coupling=2)
    work = (0.0, 0.0, 1.0)
    obs, reward, utility, truncated = engine.step(_act(work, work, work, work, work))
    assert engine.stages.tolist() == [[1]]  # marked by the rovers; the excavators must wait for the next step
    assert engine.class_credits.tolist() == [[4.0, 0.0, 0.0]]
    # u = lambda_class[iron] * 4 for agents on the ore, 0 for the refiner far away.
    assert utility.tolist() == [[0.7 * 4, 0.7 * 4, 0.2 * 4, 0.2 * 4, 0.0]]
    obs, reward, utility, truncated = engine.step(_act(work, work, work, work, work))
    assert engine.stages.tolist() == [[2]]
    assert engine.class_credits.tolist() == [[4.0, 4.0, 0.0]]
    assert engine.t.tolist() == [2] and truncated.tolist() == [False]
    assert reward.tolist() == [[0.0, 0.0]]


def test_idle_workers_or_too_few_do_nothing_unless_presence_only():
    layout = _layout([(50, 50, 1, 3.0, 5.0)], [(50, 50, 0), (51, 50, 0), (80, 80, 1)])
    idle, work = (0.0, 0.0, -0.5), (0.0, 0.0, 0.5)
    engine = _engine(layout, coupling=2)
    engine.step(_act(work, idle, work))
    assert engine.stages.tolist() == [[0]]
    engine = _engine(layout, coupling=2, work_threshold=0.6)
    engine.step(_act(work, work, work))  # 0.5 is not > 0.6
    assert engine.stages.tolist() == [[0]]
    engine = _engine(layout, coupling=2, presence_only=True)
    engine.step(_act(idle, idle, idle))
    assert engine.stages.tolist() == [[1]]


def test_radius_is_inclusive_and_positions_are_clamped_to_the_map():
    layout = _layout([(10, 50, 0, 2.0, 5.0)], [(98, 50, 0), (15, 50, 0)])
    engine = _engine(layout, coupling=1, max_speed=5.0)
    engine.step(_act((1.0, 3.0, 1.0), (0.0, 0.0, 1.0)))  # the first hits x = 100 and moves y by 5, not 15
    assert engine.positions.tolist() == [[[100.0, 55.0], [15.0, 50.0]]]
    assert engine.stages.tolist() == [[1]]  # agent 2 at exactly r = 5 from the ore counts


def test_observation_densities_by_class_type_and_quadrant():
    # Sensing agent 0 (rover) at (50, 50): an excavator at (53, 54) (d = 5, quadrant 0), a refiner at
    # (50, 49.5) (d = 0.5 floored to 1, quadrant 3), an iron ore of value 6 at (40, 50) (d = 10, quadrant 2),
    # a calcite ore of value 2 at (50, 90) out of the radius 20.
    layout = _layout([(40, 50, 0, 6.0, 1.0), (50, 90, 1, 2.0, 1.0)],
                     [(50, 50, 0), (53, 54, 1), (50, 49.5, 2)], obs_radius=20.0)
    obs = _engine(layout).reset()[0, 0]
    want = torch.zeros(20, dtype=torch.float64)
    want[4 * 1 + 0] = 1 / 5.0
    want[4 * 2 + 3] = 1 / 1.0
    want[12 + 0 + 2] = 6.0 / 10.0
    torch.testing.assert_close(obs, want, rtol=0, atol=1e-15)
    # empty_quadrant_value fills only the sensors with no object.
    obs = _engine(layout, empty_quadrant_value=-1.0).reset()[0, 0]
    torch.testing.assert_close(obs, torch.where(want > 0, want, -1.0), rtol=0, atol=1e-15)


def test_refined_ores_leave_the_sensors_and_the_utility_and_set_phi():
    layout = _layout([(50, 50, 1, 5.0, 5.0), (30, 30, 0, 7.0, 2.0)], [(50, 50, 0), (50, 51, 1), (51, 50, 2)])
    engine = _engine(layout, coupling=1, reward_mode="increments", psi=8.0)
    work = (0.0, 0.0, 1.0)
    rewards = [engine.step(_act(work, work, work))[1] for _ in range(3)]
    assert engine.stages.tolist() == [[3, 0]]
    phi1 = 1 * math.exp(-1 / 8.0)
    torch.testing.assert_close(engine.team_fitness, torch.tensor([[0.0, phi1]], dtype=torch.float64))
    torch.testing.assert_close(sum(rewards), engine.team_fitness)
    obs, _, utility, _ = engine.step(_act(work, work, work))
    assert utility.tolist() == [[0.0, 0.0, 0.0]]  # the only ore in range is refined
    assert obs[0, :, 16:].abs().sum() == 0  # and no calcite is sensed
    weighted = _engine(layout, coupling=1, phi1_value_weighted=True)
    for _ in range(3):
        weighted.step(_act(work, work, work))
    torch.testing.assert_close(weighted.team_fitness, torch.tensor([[0.0, 5.0 * math.exp(-1 / 8.0)]],
                                                                   dtype=torch.float64))


def test_stage_aware_utility_counts_only_ores_at_the_agents_stage():
    layout = _layout([(50, 50, 0, 4.0, 5.0), (52, 50, 1, 2.0, 5.0)], [(51, 50, 0), (51, 50, 1), (90, 90, 0)])
    engine = _engine(layout, coupling=5, stage_aware_utility=True)  # coupling 5: nothing advances
    _, _, utility, _ = engine.step(_act((0, 0, 1), (0, 0, 1), (0, 0, 1)))
    # Both ores are unmarked (stage 0): the rover counts both, the excavator none.
    torch.testing.assert_close(utility, torch.tensor([[0.7 * 4 + 0.3 * 2, 0.0, 0.0]], dtype=torch.float64))


def test_sparse_reward_is_phi_on_the_last_step_only_and_truncation_at_max_steps():
    layout = _layout([(50, 50, 0, 4.0, 5.0)], [(50, 50, 0), (50, 50, 1), (50, 50, 2)])
    engine = _engine(layout, coupling=1, max_steps=4)
    out = [engine.step(_act((0, 0, 1), (0, 0, 1), (0, 0, 1))) for _ in range(4)]
    assert [o[1].tolist() for o in out] == [[[0.0, 0.0]]] * 3 + [[[4.0, 0.0]]]
    assert [o[3].item() for o in out] == [False, False, False, True]


def test_stepping_an_ended_episode_raises_until_it_is_reset():
    config = make_config("c3", max_steps=2)
    engine = BatchedMiningEngine(config, _random_layouts(config, 3, 0))
    actions = torch.zeros(3, 16, 3)
    for _ in range(2):
        engine.step(actions)
    stages = engine.stages.clone()
    engine.reset(torch.tensor([False, True, False]))
    with pytest.raises(RuntimeError, match=re.escape("step() on episode(s) [0, 2] that already reached "
                                                     "max_steps=2; reset them first")):
        engine.step(actions)
    assert engine.t.tolist() == [2, 0, 2] and torch.equal(engine.stages[[0, 2]], stages[[0, 2]])  # untouched
    engine.reset(torch.tensor([True, False, True]))
    engine.step(actions)
    assert engine.t.tolist() == [1, 1, 1]


def _random_layouts(config, n, seed):
    rng = np.random.default_rng(seed)
    return [sample_layout(config, rng) for _ in range(n)]


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 2**31 - 1), st.sampled_from(["c3", "c4"]))
def test_episodes_of_a_batch_are_independent(seed, preset):
    """A batch of B layouts steps exactly like B engines of one layout each."""
    config = make_config(preset, coupling=1, presence_only=True)
    layouts = _random_layouts(config, 3, seed)
    batch = BatchedMiningEngine(config, layouts, dtype=torch.float64)
    singles = [BatchedMiningEngine(config, layout, dtype=torch.float64) for layout in layouts]
    gen = torch.Generator().manual_seed(seed)
    for _ in range(10):
        actions = torch.rand(3, config.n_agents, 3, generator=gen, dtype=torch.float64) * 2 - 1
        got = batch.step(actions)
        for i, single in enumerate(singles):
            want = single.step(actions[i:i + 1])
            for g, w in zip(got, want):
                assert torch.equal(g[i:i + 1], w)


def test_reset_mask_restarts_only_the_selected_episodes():
    config = make_config("c3", coupling=1, presence_only=True)
    engine = BatchedMiningEngine(config, _random_layouts(config, 3, 0), dtype=torch.float64)
    first_obs = engine.reset()
    actions = torch.full((3, 16, 3), 0.7, dtype=torch.float64)
    for _ in range(5):
        obs = engine.step(actions)[0]
    before = {name: getattr(engine, name).clone() for name in ("positions", "stages", "t", "class_credits")}
    mask = torch.tensor([True, False, True])
    after_obs = engine.reset(mask)
    assert torch.equal(after_obs[mask], first_obs[mask]) and torch.equal(after_obs[1], obs[1])
    assert engine.t.tolist() == [0, 5, 0]
    assert torch.equal(engine.positions[mask], engine.agent_starts[mask])
    for name, value in before.items():
        assert torch.equal(getattr(engine, name)[1], value[1]), name
    assert engine.class_credits[mask].abs().sum() == 0 and engine.stages[mask].sum() == 0


def test_set_layouts_replaces_a_subset():
    config = make_config("c3")
    a, b, c = _random_layouts(config, 3, 1)
    engine = BatchedMiningEngine(config, [a, a, a], dtype=torch.float64)
    engine.set_layouts([b, c], index=[2, 0])
    engine.reset()
    fresh = BatchedMiningEngine(config, [c, a, b], dtype=torch.float64)
    assert torch.equal(engine.reset(), fresh.reset())
    for name in ("ore_positions", "ore_values", "agent_classes", "obs_radii"):
        assert torch.equal(getattr(engine, name), getattr(fresh, name)), name


def test_rollout_records_consistent_trajectories_and_rewards_sum_to_phi():
    config = make_config("c3", coupling=1, presence_only=True, reward_mode="increments", max_steps=12)
    engine = BatchedMiningEngine(config, _random_layouts(config, 4, 3), dtype=torch.float64)
    gen = torch.Generator().manual_seed(0)
    rewards = []

    def policy(obs):
        assert obs.shape == (4, 16, 20)
        return torch.rand(obs.shape[:-1] + (3,), generator=gen, dtype=obs.dtype) * 2.4 - 1.2

    result = rollout(engine, policy, record=True)
    assert result.frames == 4 * 12
    assert result.obs.shape == (4, 12, 16, 20) and result.next_obs.shape == (4, 12, 16, 20)
    assert result.actions.shape == (4, 12, 16, 3) and result.utility.shape == (4, 12, 16)
    assert torch.equal(result.obs[:, 1:], result.next_obs[:, :-1])
    # Replaying the recorded actions reproduces every recorded transition and the final state.
    replay = BatchedMiningEngine(config, [sample_layout(config, np.random.default_rng(9))] * 4,
                                 dtype=torch.float64)
    replay.set_layouts(_random_layouts(config, 4, 3))
    assert torch.equal(replay.reset(), result.obs[:, 0])
    for t in range(12):
        obs, reward, utility, _ = replay.step(result.actions[:, t])
        rewards.append(reward)
        assert torch.equal(obs, result.next_obs[:, t]) and torch.equal(utility, result.utility[:, t])
    assert torch.equal(replay.team_fitness, result.team_fitness)
    torch.testing.assert_close(sum(rewards), result.team_fitness)
    assert torch.equal(result.ores_refined, (replay.stages == 3).sum(1))
    torch.testing.assert_close(result.refined_fraction, result.ores_refined.double() / 16)
    assert torch.equal(result.class_credits, replay.class_credits)
    without = rollout(engine, policy)
    assert without.obs is None and without.utility is None


def test_float32_is_the_default_dtype():
    config = make_config("c3")
    engine = BatchedMiningEngine(config, _random_layouts(config, 1, 0)[0], batch_size=5)
    obs = engine.reset()
    assert obs.dtype == torch.float32 and obs.shape == (5, 16, 20)
    assert engine.step(torch.zeros(5, 16, 3))[1].dtype == torch.float32


@pytest.mark.parametrize("kwargs, match", [
    (dict(dtype=torch.float16), "dtype"),
    (dict(batch_size=0), "batch_size"),
    (dict(config="c3"), "config"),
])
def test_bad_constructor_arguments_raise(kwargs, match):
    config = make_config("c3")
    args = dict(config=config, layouts=_random_layouts(config, 1, 0)[0])
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        BatchedMiningEngine(**args)


def test_a_team_short_of_the_coupling_is_rejected_unless_allowed():
    c3 = make_config("c3")
    good = _random_layouts(c3, 1, 0)[0]
    two_rovers = Layout(good.ore_positions, good.ore_types, good.ore_values, good.ore_radii,
                        np.repeat([0, 1, 2], [2, 7, 7]), good.agent_starts, good.obs_radii)
    message = re.escape("Layout.agent_classes is invalid ('composition (2, 7, 7)'): class rover has 2 agent(s), "
                        "fewer than coupling=3")
    with pytest.raises(ValueError, match=message):
        BatchedMiningEngine(c3, [good, two_rovers])
    engine = BatchedMiningEngine(c3, [good, good])
    with pytest.raises(ValueError, match=message):
        engine.set_layouts([two_rovers], index=[1])
    sampled = BatchedMiningEngine(c3.replace(allow_unreachable=True), [good, two_rovers])
    assert sampled.agent_classes[1].bincount().tolist() == [2, 7, 7]


def test_bad_layouts_actions_and_masks_raise():
    c3, c4 = make_config("c3"), make_config("c4")
    l3, l4 = _random_layouts(c3, 1, 0)[0], _random_layouts(c4, 1, 0)[0]
    with pytest.raises(ValueError, match="S=16 agents"):
        BatchedMiningEngine(c3, [l3, l4])
    with pytest.raises(ValueError, match="batch_size"):
        BatchedMiningEngine(c3, [l3, l3], batch_size=3)
    with pytest.raises(ValueError, match="map_size"):
        BatchedMiningEngine(c3.replace(map_size=50.0), l3)
    engine = BatchedMiningEngine(c3, [l3, l3])
    with pytest.raises(ValueError, match=r"expected \(2, 16, 3\)"):
        engine.step(torch.zeros(2, 16, 2))
    with pytest.raises(ValueError, match="NaN"):
        engine.step(torch.full((2, 16, 3), float("nan")))
    with pytest.raises(ValueError, match="mask"):
        engine.reset(torch.tensor([True]))
    with pytest.raises(ValueError, match="episode indices"):
        engine.set_layouts([l3], index=[2])
    with pytest.raises(ValueError, match="2 selected episodes"):
        engine.set_layouts([l3], index=[0, 1])


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), preset=st.sampled_from(["c3", "c4"]), coupling=st.integers(1, 3),
       presence=st.booleans(), weighted=st.booleans(), mode=st.sampled_from(["sparse", "increments"]))
def test_invariants_over_whole_episodes(seed, preset, coupling, presence, weighted, mode):
    """Stages only rise, by at most one per step; credits are the values of the stages passed; Phi is the
    config's team fitness of the refined ores; rewards sum to Phi; sensors and utilities are non-negative."""
    config = make_config(preset, coupling=coupling, presence_only=presence, phi1_value_weighted=weighted,
                         reward_mode=mode, max_steps=20)
    layouts = _random_layouts(config, 4, seed)
    engine = BatchedMiningEngine(config, layouts, dtype=torch.float64)
    gen = torch.Generator().manual_seed(seed)
    values = engine.ore_values
    total_reward = torch.zeros(4, 2, dtype=torch.float64)
    # Agents gather on one ore per episode so that stages do advance.
    goal = engine.ore_positions[:, :1]
    for _ in range(config.max_steps):
        before = engine.stages.clone()
        move = (goal - engine.positions) / config.max_speed + torch.randn(4, config.n_agents, 2, generator=gen,
                                                                          dtype=torch.float64) * 0.3
        work = torch.rand(4, config.n_agents, 1, generator=gen, dtype=torch.float64) * 2 - 0.5
        obs, reward, utility, truncated = engine.step(torch.cat([move, work], dim=2))
        step = engine.stages - before
        assert ((step == 0) | (step == 1)).all() and (engine.stages <= 3).all()
        assert (obs >= 0).all() and (utility >= 0).all()
        total_reward += reward
    credits = torch.stack([(values * (engine.stages > c)).sum(1) for c in range(3)], dim=1)
    torch.testing.assert_close(engine.class_credits, credits)
    for i, layout in enumerate(layouts):
        want = team_fitness(engine.stages[i].numpy() == 3, layout, config)
        np.testing.assert_allclose(engine.team_fitness[i].numpy(), want, rtol=0, atol=1e-12)
    torch.testing.assert_close(total_reward, engine.team_fitness)
    assert truncated.all()
