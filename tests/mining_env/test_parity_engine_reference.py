"""Parity: the batched torch engine against the pymunk reference env, driven by the same actions.

240 random cases (24 option sets x 10 layouts, both presets, every rule option) are played for whole
episodes. Each option set is one engine of 10 episodes whose layouts differ in ores, values, radii and in the
class of each agent slot; every episode is also played by its own reference env. After the reset and after
every step the float64 engine must match the reference on every observation, stage, utility, class credit,
``Phi``, reward and truncation flag to 1e-9.

float32 engine, two ways on the same cases:

* re-synchronised to the reference state before every step, so that the check is about one step's arithmetic:
  coordinates are <= 100 (float32 spacing <= 7.6e-6); a sensor is a sum of at most ~30 terms ``v / d <= 8``
  with relative error ~1e-7 each, and a position error of 1e-5 moves ``v / d`` by at most
  ``v / d^2 * 1e-5 <= 8e-5``. So observations agree to ``atol = 2e-4`` (+ ``rtol = 1e-5``); utilities, credits
  and ``Phi`` are sums of at most 16 values <= 8 (``atol = 1e-4``);
* free-running for whole episodes, as learners use it: position rounding compounds over ``T <= 50`` steps
  (<= 50 * 3.8e-6 ~ 2e-4 per coordinate), so observations agree to ``atol = 2e-3`` (8 / d^2 * 2e-4 at d = 1);
  measured on these cases: at most 1.4e-4, and ``Phi`` to 5e-6.

Stages and truncation must be equal in the re-synchronised engine. A radius decision flips only when a distance
lies within the position error of a radius, so the free-running engine may, rarely, take another discrete branch
there: that is the nature of float32, and why parity is stated in float64. Each stage that differs there must be
such a case (an agent of a class involved within ``F32_FREE_RADIUS_MARGIN`` of the ore's radius in the
reference), is counted, and the engine is re-synchronised so that one flip does not cascade; the count stays
within ``MAX_FREE_FLIPS`` per chunk (one in these 240 cases, 4e-6 from the radius, on an install of numpy 2.4.6
and pymunk 7.4.0; none on the installs before it).

Random actions alone almost never advance a stage, so the actions are biased: every class drifts towards the
first ore (in a per-episode order) at its own stage and works most of the time; coupling is drawn in 1..4 and
half of the option sets are ``presence_only``. The test asserts that stage advances, refinements and credits
of all three classes really happened in the data.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch

from mining_env import CooperativeMiningEnv
from mining_env.config import MIN_DISTANCE_FLOOR, REFINED, Layout, make_config, sample_layout
from mining_env.engine import BatchedMiningEngine

N_OPTION_SETS, N_LAYOUTS, N_CHUNKS = 24, 10, 4
F64_TOL = 1e-9
F32_OBS_ATOL, F32_RTOL, F32_ATOL = 2e-4, 1e-5, 1e-4
F32_FREE_OBS_ATOL = 2e-3
F32_FREE_RADIUS_MARGIN = 1e-3
"""Above the free-running position error (<= 2e-4 per coordinate, see above) by a factor of 3.5."""
MAX_FREE_FLIPS = 3


def _option_sets() -> list:
    """24 configs: 24 of the 32 combinations of preset and the boolean/reward options, with drawn scalars."""
    rng = np.random.default_rng(2024)
    combos = list(itertools.product(("c3", "c4"), (False, True), (False, True), (False, True),
                                    ("sparse", "increments")))
    rng.shuffle(combos)
    configs = []
    for i, (preset, presence, stage_aware, weighted, mode) in enumerate(combos[:N_OPTION_SETS]):
        configs.append(make_config(
            preset, presence_only=presence, stage_aware_utility=stage_aware, phi1_value_weighted=weighted,
            reward_mode=mode, coupling=int(rng.integers(1, 5)), max_steps=int(rng.choice([30, 50])),
            work_threshold=float(rng.choice([0.0, -0.3, 0.4])), distance_floor=float(rng.choice([1.0, 2.5])),
            empty_quadrant_value=float(rng.choice([0.0, 0.0, -1.0])), shared_radius=bool(i % 3 == 0),
            obs_radius_range=(10.0, 30.0) if i % 3 == 1 else (10.0, 14.0), psi=float(rng.choice([8.0, 3.0])),
            utility_weights=tuple((float(w), float(1 - w)) for w in rng.uniform(0, 1, 3)) if i % 2 else
            make_config(preset).utility_weights, layout_seed=i, allow_unreachable=True))
    return configs


def _layouts(config, rng: np.random.Generator) -> list[Layout]:
    """Layouts of ``config``'s sizes whose agent slots hold different classes (a random composition of the
    same team size, in a random slot order). A class may be short of the coupling (the option sets allow such
    teams): its ores still pass the stages that the other classes can do, and those must match too."""
    layouts = []
    s = config.n_agents
    for _ in range(N_LAYOUTS):
        cut = np.sort(rng.integers(1, s, size=2))
        composition = (int(cut[0]), int(cut[1] - cut[0]), int(s - cut[1]))
        if min(composition) == 0:
            composition = config.composition
        base = sample_layout(config.replace(composition=composition), rng)
        order = rng.permutation(s)
        layouts.append(Layout(base.ore_positions, base.ore_types, base.ore_values, base.ore_radii,
                              base.agent_classes[order], base.agent_starts[order], base.obs_radii[order]))
    return layouts


def _biased_actions(engine: BatchedMiningEngine, ore_order: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(B, S, 3) float32: each class heads for the first ore at its stage (in ``ore_order``) and mostly works."""
    pos = engine.positions.double().cpu().numpy()
    stages = engine.stages.cpu().numpy()
    classes = engine.agent_classes.cpu().numpy()
    ores = engine.ore_positions.double().cpu().numpy()
    b, s = classes.shape
    ordered_stages = np.take_along_axis(stages, ore_order, axis=1)  # (B, K)
    target = np.empty((b, s, 2))
    for c in range(3):  # three classes, not a loop over episodes or agents
        at_stage = ordered_stages == c
        first = np.where(at_stage.any(1), at_stage.argmax(1), 0)
        ore = np.take_along_axis(ore_order, first[:, None], axis=1)[:, 0]
        goal = np.where(at_stage.any(1)[:, None], ores[np.arange(b), ore], rng.uniform(0, 100, (b, 2)))
        target[classes == c] = np.repeat(goal[:, None], s, axis=1)[classes == c]
    move = (target - pos) / engine.config.max_speed + rng.normal(0.0, 0.4, (b, s, 2))
    work = np.where(rng.uniform(size=(b, s)) < 0.8, rng.uniform(0.5, 1.0, (b, s)), rng.uniform(-1, 1, (b, s)))
    actions = np.concatenate([move, work[..., None]], axis=2) * rng.choice([1.0, 1.5], size=(b, s, 1))
    return actions.astype(np.float32)


def _reference_step(env: CooperativeMiningEnv, action: np.ndarray):
    _, rewards, _, truncations, _ = env.step(dict(zip(env.possible_agents, action)))
    first = env.possible_agents[0]
    return env.snapshot(), rewards[first], truncations[first]


def _sync(engine32: BatchedMiningEngine, snaps: list[dict]) -> None:
    """Set the float32 engine's state to the reference's (rounded to float32)."""
    stack = lambda key: torch.as_tensor(np.stack([x[key] for x in snaps]))  # noqa: E731
    engine32.positions.copy_(stack("positions"))
    engine32.stages.copy_(stack("stages"))
    engine32.class_credits.copy_(stack("class_credits"))
    engine32.team_fitness = stack("team_fitness").to(engine32.device, engine32.dtype)
    engine32.t.copy_(torch.as_tensor([x["t"] for x in snaps]))


def _radius_margin(layout: Layout, ore: int, positions: np.ndarray, stage: int) -> float:
    """How near the decision "this agent is within the ore's radius" came to going the other way, for the agents
    of the classes that work at the ore's stages around ``stage``: the smallest ``| |p - o| - r |``."""
    classes = np.isin(layout.agent_classes, [max(stage - 1, 0), min(stage, 2)])
    distances = np.linalg.norm(positions[classes] - layout.ore_positions[ore], axis=1)
    return float(np.abs(distances - layout.ore_radii[ore]).min()) if classes.any() else np.inf


def _check(name: str, got: torch.Tensor, want: np.ndarray, atol: float, rtol: float = 0.0) -> None:
    got = got.double().cpu().numpy()
    np.testing.assert_allclose(got, want, rtol=rtol, atol=atol, err_msg=name)


def _play(config, layouts, device: str, stats: dict, rng: np.random.Generator) -> None:
    envs = [CooperativeMiningEnv(config, layout) for layout in layouts]
    engine = BatchedMiningEngine(config, layouts, device=device, dtype=torch.float64)
    engine32 = BatchedMiningEngine(config, layouts, device=device, dtype=torch.float32)
    free32 = BatchedMiningEngine(config, layouts, device=device, dtype=torch.float32)
    ore_order = np.stack([rng.permutation(layouts[0].n_ores) for _ in layouts])
    for env in envs:
        env.reset(seed=0)
    obs = engine.reset()
    snaps = [env.snapshot() for env in envs]
    _check("reset observations", obs, np.stack([x["observations"] for x in snaps]), F64_TOL)
    for _ in range(config.max_steps):
        actions = _biased_actions(engine, ore_order, rng)
        _sync(engine32, snaps)
        results = [_reference_step(env, a) for env, a in zip(envs, actions)]
        snaps = [r[0] for r in results]
        want = {key: np.stack([x[key] for x in snaps]) for key in
                ("observations", "stages", "utilities", "class_credits", "team_fitness", "positions")}
        want_reward = np.stack([r[1] for r in results])
        want_trunc = np.array([r[2] for r in results])
        step_actions = torch.as_tensor(actions, device=device)
        obs, reward, utility, truncated = engine.step(step_actions)
        for label, got, want_value in (("observations", obs, want["observations"]),
                                       ("utilities", utility, want["utilities"]), ("rewards", reward, want_reward),
                                       ("class_credits", engine.class_credits, want["class_credits"]),
                                       ("team_fitness", engine.team_fitness, want["team_fitness"]),
                                       ("positions", engine.positions, want["positions"])):
            _check(label, got, want_value, F64_TOL)
        np.testing.assert_array_equal(engine.stages.cpu().numpy(), want["stages"])
        np.testing.assert_array_equal(truncated.cpu().numpy(), want_trunc)

        obs32, reward32, utility32, truncated32 = engine32.step(step_actions)
        _check("float32 observations", obs32, want["observations"], F32_OBS_ATOL, F32_RTOL)
        _check("float32 utilities", utility32, want["utilities"], F32_ATOL, F32_RTOL)
        _check("float32 rewards", reward32, want_reward, F32_ATOL, F32_RTOL)
        _check("float32 team_fitness", engine32.team_fitness, want["team_fitness"], F32_ATOL, F32_RTOL)
        _check("float32 class_credits", engine32.class_credits, want["class_credits"], F32_ATOL, F32_RTOL)
        np.testing.assert_array_equal(engine32.stages.cpu().numpy(), want["stages"])
        np.testing.assert_array_equal(truncated32.cpu().numpy(), want_trunc)

        obs_free = free32.step(step_actions)[0]
        _check("free-running float32 observations", obs_free, want["observations"], F32_FREE_OBS_ATOL, F32_RTOL)
        flips = np.argwhere(free32.stages.cpu().numpy() != want["stages"])
        for b, k in flips:
            margin = _radius_margin(layouts[b], k, want["positions"][b], want["stages"][b, k])
            assert margin < F32_FREE_RADIUS_MARGIN, (f"free-running float32 stage of ore {k} in episode {b} "
                                                     f"differs {margin:.2e} away from any radius decision")
        if len(flips):
            stats["free_flips"] += len(flips)
            _sync(free32, snaps)
    _check("free-running float32 team_fitness", free32.team_fitness, want["team_fitness"], F32_ATOL, F32_RTOL)
    _check("free-running float32 class_credits", free32.class_credits, want["class_credits"], F32_ATOL, F32_RTOL)
    final = want["stages"]
    stats["cases"] += len(layouts)
    stats["advances"] += int(final.sum())
    stats["refined"] += int((final == REFINED).sum())
    stats["episodes_refining"] += int((final == REFINED).any(1).sum())
    stats["credited_classes"] |= set(np.flatnonzero(want["class_credits"].sum(0) > 0).tolist())
    stats["options"].add((config.presence_only, config.stage_aware_utility, config.phi1_value_weighted,
                          config.reward_mode, config.coupling))


def _run_chunk(chunk: int, device: str) -> dict:
    """Option sets ``chunk, chunk + N_CHUNKS, ...`` (chunks let pytest-xdist share the work)."""
    stats = {"cases": 0, "advances": 0, "refined": 0, "episodes_refining": 0, "credited_classes": set(),
             "options": set(), "free_flips": 0}
    for i, config in enumerate(_option_sets()):
        if i % N_CHUNKS == chunk:
            rng = np.random.default_rng(1000 + i)
            _play(config, _layouts(config, rng), device, stats, rng)
    # The data exercised what it is meant to: stage advances, refinements and credits of every class.
    assert stats["cases"] == N_LAYOUTS * N_OPTION_SETS // N_CHUNKS
    assert stats["credited_classes"] == {0, 1, 2}, stats
    assert stats["refined"] >= 25, stats
    assert stats["episodes_refining"] >= 10, stats
    assert stats["advances"] >= 250, stats
    assert stats["free_flips"] <= MAX_FREE_FLIPS, stats
    return stats


@pytest.mark.parametrize("chunk", range(N_CHUNKS))
def test_engine_matches_reference_cpu(chunk):
    _run_chunk(chunk, "cpu")


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
@pytest.mark.parametrize("chunk", range(N_CHUNKS))
def test_engine_matches_reference_cuda(chunk):
    _run_chunk(chunk, "cuda")


def test_option_sets_cover_every_option():
    configs = _option_sets()
    assert N_LAYOUTS * len(configs) >= 200
    for name in ("presence_only", "stage_aware_utility", "phi1_value_weighted", "shared_radius"):
        assert {getattr(c, name) for c in configs} == {False, True}, name
    assert {c.reward_mode for c in configs} == {"sparse", "increments"}
    assert {c.coupling for c in configs} == {1, 2, 3, 4}
    assert {c.n_agents for c in configs} == {16, 18}


def test_agents_and_ores_stacked_in_a_corner_at_the_smallest_floor_stay_finite_and_inside_the_space():
    """Every object at the sensing agent's own point is the largest reading there is (each term at its bound):
    both envs stay finite and inside the declared space, float32 rounding of the engine's sums included."""
    config = make_config("c3", distance_floor=MIN_DISTANCE_FLOOR)
    rng = np.random.default_rng(0)
    corner = np.zeros((1, 2))
    layouts = [Layout(np.repeat(corner, 16, 0), np.repeat([0, 1], 8), rng.uniform(2.0, 8.0, 16), np.full(16, 5.0),
                      np.repeat([0, 1, 2], [6, 5, 5]), np.repeat(corner, 16, 0), np.full(16, 12.0))
               for _ in range(100)]
    engine = BatchedMiningEngine(config, layouts, dtype=torch.float32)
    into_the_corner = torch.tensor([-1.0, -1.0, -1.0]).expand(len(layouts), 16, 3)  # clamped there, idle
    engine_obs = [engine.reset().numpy(), engine.step(into_the_corner)[0].numpy()]
    for i, layout in enumerate(layouts):
        env = CooperativeMiningEnv(config, layout)
        space = env.observation_space(env.possible_agents[0])
        reference_obs = [np.stack(list(env.reset(seed=0)[0].values())),
                         np.stack(list(env.step(dict.fromkeys(env.agents, np.array([-1.0, -1.0, -1.0],
                                                                                   np.float32)))[0].values()))]
        for obs in (*reference_obs, *(o[i] for o in engine_obs)):
            assert np.isfinite(obs).all() and obs.max() > 1e4  # the ore sensors read near their bound
            assert all(space.contains(row) for row in obs)
