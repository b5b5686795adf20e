"""Property tests (hypothesis) over random small worlds and action sequences.

Invariants: stages never go back and advance at most once per step, Phi stays within its bounds, observations
are finite, non-negative and inside the observation space, every episode runs to truncation at step 50 with
rewards summing to Phi. And the env equals a dense, pymunk-free reading of docs/rules.md (every agent against every
agent and ore), so pymunk's candidate queries never miss a pair.
"""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from mining_env import CooperativeMiningEnv, make_config
from mining_env.config import fitness_bounds, team_fitness


@st.composite
def worlds(draw):
    map_size = draw(st.sampled_from([15.0, 30.0, 100.0]))
    composition = draw(st.tuples(*[st.integers(1, 4)] * 3))
    n_iron = draw(st.integers(0, 4))
    config = make_config(
        "c3", map_size=map_size, start_region=(0.0, map_size), composition=composition, n_iron=n_iron,
        n_calcite=draw(st.integers(1 if n_iron == 0 else 0, 4)), coupling=draw(st.integers(1, 2)),
        presence_only=draw(st.booleans()), stage_aware_utility=draw(st.booleans()),
        phi1_value_weighted=draw(st.booleans()), reward_mode=draw(st.sampled_from(["sparse", "increments"])),
        psi=draw(st.sampled_from([1.0, 8.0])), layout_seed=draw(st.integers(0, 2**31 - 1)),
        allow_unreachable=True)  # a class of 1 under coupling 2 refines nothing, but every invariant holds there
    policy = draw(st.sampled_from(["random", "seek"]))
    scale = draw(st.sampled_from([0.5, 1.0, 4.0]))  # 4: most actions out of range, clipped
    return config, policy, scale, draw(st.integers(0, 2**31 - 1))


def seek_actions(snapshot, layout, rng, scale):
    """The whole team heads for the first ore not yet refined and works there: a policy that refines ores."""
    open_ores = np.flatnonzero(snapshot["stages"] < 3)
    pos = snapshot["positions"]
    target = layout.ore_positions[open_ores[0]] if len(open_ores) else pos.mean(axis=0)
    direction = (target - pos) / 2.0 + rng.normal(0.0, 0.1, pos.shape)
    return np.column_stack([scale * direction, rng.uniform(-0.2, 1.0, len(pos))])


def dense_rules(layout, config, pos, stages, actions):
    """One step of docs/rules.md on full matrices: new positions, stages, observations and utilities."""
    a = np.clip(actions, -1.0, 1.0)
    pos = np.clip(pos + config.max_speed * a[:, :2], 0.0, config.map_size)
    working = np.ones(len(a), bool) if config.presence_only else a[:, 2] > config.work_threshold
    to_ore = layout.ore_positions[None, :, :] - pos[:, None, :]  # (S, K, 2)
    in_ore = np.hypot(to_ore[..., 0], to_ore[..., 1]) <= layout.ore_radii[None, :]
    right_class = layout.agent_classes[:, None] == stages[None, :]
    advance = (stages < 3) & ((in_ore & right_class & working[:, None]).sum(axis=0) >= config.coupling)
    stages = stages + advance
    return pos, stages, dense_observations(layout, config, pos, stages), dense_utilities(layout, config, in_ore,
                                                                                          stages)


def dense_observations(layout, config, pos, stages):
    s = len(pos)
    obs = np.zeros((s, 20))
    hit = np.zeros((s, 20), bool)
    objects = [(pos, np.ones(s), 4 * layout.agent_classes, np.arange(s)),
               (layout.ore_positions, layout.ore_values, 12 + 4 * layout.ore_types, np.full(len(stages), -1))]
    for i in range(s):
        for positions, weights, base, ident in objects:
            for k in range(len(positions)):
                if ident[k] == i or (ident[k] == -1 and stages[k] == 3):
                    continue
                dx, dy = positions[k] - pos[i]
                d = np.hypot(dx, dy)
                if d <= layout.obs_radii[i]:
                    q = min(int(np.mod(np.arctan2(dy, dx), 2 * np.pi) // (np.pi / 2)), 3)
                    obs[i, base[k] + q] += weights[k] / max(d, config.distance_floor)
                    hit[i, base[k] + q] = True
    return np.where(hit, obs, config.empty_quadrant_value)


def dense_utilities(layout, config, in_ore, stages):
    counted = in_ore & (stages < 3)[None, :]
    if config.stage_aware_utility:
        counted &= stages[None, :] == layout.agent_classes[:, None]
    lam = np.asarray(config.utility_weights)[layout.agent_classes]
    per_type = [(counted * layout.ore_values * (layout.ore_types == o)).sum(axis=1) for o in (0, 1)]
    return lam[:, 0] * per_type[0] + lam[:, 1] * per_type[1]


@settings(max_examples=40, deadline=None)
@given(worlds())
def test_invariants_and_the_dense_rules_over_whole_episodes(world):
    config, policy, scale, seed = world
    env = CooperativeMiningEnv(config)
    layout, rng = env.layout, np.random.default_rng(seed)
    bound = fitness_bounds(layout, config)
    env.reset(seed=seed)
    space = env.observation_space(env.possible_agents[0])
    prev, total, steps = env.snapshot(), np.zeros(2), 0
    while env.agents:
        if policy == "random":
            a = rng.uniform(-scale, scale, (layout.n_agents, 3))
        else:
            a = seek_actions(prev, layout, rng, scale)
        obs, rewards, terminations, truncations, infos = env.step(dict(zip(env.agents, a.astype(np.float32))))
        steps += 1
        snap = env.snapshot()

        step = snap["stages"] - prev["stages"]
        assert ((step == 0) | (step == 1)).all()
        phi = snap["team_fitness"]
        assert np.array_equal(phi, team_fitness(snap["stages"] == 3, layout, config))
        assert (phi >= 0).all() and (phi <= bound + 1e-12).all()
        for agent, o in obs.items():
            assert np.isfinite(o).all() and (o >= 0).all() and space.contains(o)
        assert not any(terminations.values()) and all(v == (steps == 50) for v in truncations.values())
        total += rewards[env.possible_agents[0]]

        pos, stages, dense_obs, dense_util = dense_rules(layout, config, prev["positions"], prev["stages"],
                                                         a.astype(np.float32).astype(np.float64))
        assert np.array_equal(snap["positions"], pos)
        assert np.array_equal(snap["stages"], stages)
        np.testing.assert_allclose(snap["observations"], dense_obs, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(snap["utilities"], dense_util, rtol=1e-12, atol=1e-12)
        prev = snap
    assert steps == 50 and env.agents == []
    np.testing.assert_allclose(total, prev["team_fitness"], rtol=1e-12, atol=1e-12)
    assert infos[env.possible_agents[0]]["ores_refined"] == int((prev["stages"] == 3).sum())
