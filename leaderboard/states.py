"""The benchmark state sets of expected action variance (spec 5): fixed observations per preset and layout.

Every learner's policies are compared on the same states, so that their diversity scores can be ranked. A set is
``STATES_PER_SET`` observations, half from planner teams (``baselines.planner``: states a team that refines
visits, late in the episode included) and half from random teams (the actor's own initialisation: states near
the start, where every learner begins), each half drawn uniformly over the steps and agents of its episodes.
They are generated once, stored under ``leaderboard/states/`` as ``<preset>/layout<seed>.v<N>.npz`` (``float32``
arrays, read with ``allow_pickle=False``) and versioned: a change to how they are drawn bumps
``STATES_VERSION`` and writes new files beside the old, so that scores computed on the old ones stay
reproducible.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import torch

from baselines.planner import plan
from mining_env import ENV_IDS
from mining_env.config import Layout, MiningConfig, layout_for_seed, make_config
from mining_env.engine import OBS_DIM, BatchedMiningEngine, rollout
from moiim.evaluation import TeamEvaluator
from moiim.policy import random_vectors
from moiim.run.storage import write_bytes_atomic

STATES_VERSION = 1
"""Bumped whenever the states drawn for a (preset, layout) change."""
STATES_PER_SET = 2000
RANDOM_TEAMS = 16
"""Random teams played for the random half: enough episodes that 1,000 draws rarely repeat a state."""
STATES_DIR = Path(__file__).parent / "states"


def states_path(preset: str, layout_seed: int, root: str | Path = STATES_DIR) -> Path:
    return Path(root) / preset / f"layout{layout_seed}.v{STATES_VERSION}.npz"


def _planner_observations(config: MiningConfig, layout: Layout) -> torch.Tensor:
    actions = torch.as_tensor(plan(config, layout).actions, dtype=torch.float64)
    engine = BatchedMiningEngine(layout.config_for(config), layout, dtype=torch.float64)
    steps = iter(actions[:, None])
    return rollout(engine, lambda obs: next(steps), record=True).obs.reshape(-1, OBS_DIM)


def _random_observations(config: MiningConfig, layout: Layout, seed: int) -> torch.Tensor:
    classes = np.tile(np.asarray(layout.agent_classes, dtype=np.int64), (RANDOM_TEAMS, 1))
    vectors = random_vectors(classes.size, torch.Generator().manual_seed(seed))
    evaluation = TeamEvaluator(config, layout).evaluate(classes, vectors, record=True)
    return evaluation.rollout.obs.reshape(-1, OBS_DIM)


def generate_states(preset: str, layout_seed: int) -> np.ndarray:
    """``(STATES_PER_SET, 20)`` float32 observations on the layout of ``preset`` with ``layout_seed``
    (deterministic: the planner and the random teams are seeded by the layout seed)."""
    config = make_config(preset, layout_seed=layout_seed)
    layout = layout_for_seed(config)
    rng = np.random.default_rng((STATES_VERSION, layout_seed))
    half = STATES_PER_SET // 2
    pools = (_planner_observations(config, layout), _random_observations(config, layout, layout_seed))
    drawn = [pool[rng.choice(len(pool), size=n, replace=len(pool) < n)].to(torch.float32).numpy()
             for pool, n in zip(pools, (half, STATES_PER_SET - half))]
    return np.concatenate(drawn)


def load_states(preset: str, layout_seed: int, root: str | Path = STATES_DIR, create: bool = True) -> np.ndarray:
    """The stored state set of ``(preset, layout_seed)``; generated and stored first if ``create`` and absent."""
    if preset not in ENV_IDS:
        raise ValueError(f"preset={preset!r} is unknown; expected one of {sorted(ENV_IDS)}")
    path = states_path(preset, layout_seed, root)
    if not path.exists():
        if not create:
            raise FileNotFoundError(f"{path} does not exist; `python -m leaderboard score` generates it")
        buffer = io.BytesIO()
        np.savez_compressed(buffer, obs=generate_states(preset, layout_seed),
                            env_id=np.array(ENV_IDS[preset]), version=np.array(STATES_VERSION))
        write_bytes_atomic(path, buffer.getvalue())
    with np.load(path, allow_pickle=False) as stored:
        if str(stored["env_id"]) != ENV_IDS[preset]:
            raise ValueError(f"{path} holds states of {stored['env_id']}, not {ENV_IDS[preset]}")
        return stored["obs"]
