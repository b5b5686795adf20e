"""Cooperative mining: a multi-objective benchmark for coordination between asymmetric agents.

* :class:`CooperativeMiningEnv` / :func:`parallel_env` -- the PettingZoo ``ParallelEnv`` (pymunk reference),
  also ``pettingzoo.make("parallel", "mining_env/CooperativeMiningC3-v0")`` where PettingZoo has a registry.
* ``gym.make("mining_env/CooperativeMiningC3-v0")`` (``C1`` to ``C4``, and ``C3WholeMap`` ... for the whole-map
  sensing family) -- the Gymnasium centralised team view
  (:class:`CooperativeMiningTeamEnv`), registered on import, also reachable as
  ``"mining_env:mining_env/CooperativeMiningC3-v0"`` with no import; :class:`LinearReward` scalarises it.
* :mod:`mining_env.config` -- configs, presets, layouts and the team objectives.
"""

import gymnasium as gym
import pettingzoo

from mining_env.config import PRESETS, WHOLE_MAP_SUFFIX, Layout, MiningConfig, make_config, sample_layout
from mining_env.cooperative_mining import CooperativeMiningEnv, parallel_env
from mining_env.team_env import CooperativeMiningTeamEnv, LinearReward

ENV_VERSION = "v0"
"""The environment's version: the suffix of every registered id, and the ``"env_version"`` of every run's
``config.json``. Bumped whenever a change to the rules changes what a team scores, so that runs played under other
rules are told apart (``leaderboard.validate`` refuses them)."""


def _env_id(preset: str) -> str:
    rung, whole_map = preset.removesuffix(WHOLE_MAP_SUFFIX), preset.endswith(WHOLE_MAP_SUFFIX)
    return f"mining_env/CooperativeMining{rung.upper()}{'WholeMap' if whole_map else ''}-{ENV_VERSION}"


ENV_IDS = {preset: _env_id(preset) for preset in PRESETS}
"""Registered id per preset, the same in Gymnasium's and PettingZoo's registries: ``CooperativeMiningC3-v0`` and,
for the whole-map sensing family, ``CooperativeMiningC3WholeMap-v0`` (a variant's own id, as Gymnasium names
``LunarLanderContinuous``)."""
DEFAULT_ENV_ID = f"mining_env/CooperativeMining-{ENV_VERSION}"
"""The spec's name for the default preset, ``c3``: registered as well, as an alias of ``ENV_IDS["c3"]``."""
TEAM_ENTRY_POINT = "mining_env.team_env:CooperativeMiningTeamEnv"
VECTOR_ENTRY_POINT = "mining_env.vector_env:MiningVectorEnv"


def register_envs() -> None:
    """Register every preset with Gymnasium (team view) and, if it has a registry, PettingZoo (parallel).

    Gymnasium's passive checker is off: its one finding would be the vector reward, which is the design (the
    tests run the full ``check_env``)."""
    for preset, env_id in [*ENV_IDS.items(), ("c3", DEFAULT_ENV_ID)]:
        if env_id not in gym.registry:
            gym.register(env_id, entry_point=TEAM_ENTRY_POINT, kwargs={"preset": preset}, disable_env_checker=True,
                         vector_entry_point=VECTOR_ENTRY_POINT)
        if hasattr(pettingzoo, "parallel_registry") and env_id not in pettingzoo.parallel_registry:
            pettingzoo.register("parallel", env_id, entry_point="mining_env.cooperative_mining:parallel_env",
                                kwargs={"preset": preset})


register_envs()

__all__ = ["CooperativeMiningEnv", "CooperativeMiningTeamEnv", "LinearReward", "parallel_env", "register_envs",
           "ENV_VERSION", "ENV_IDS", "DEFAULT_ENV_ID", "MiningConfig", "Layout", "PRESETS", "make_config",
           "sample_layout"]
