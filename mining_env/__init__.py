"""Cooperative mining: a multi-objective benchmark for coordination between asymmetric agents.

* :class:`CooperativeMiningEnv` / :func:`parallel_env` -- the PettingZoo ``ParallelEnv`` (pymunk reference).
* ``gym.make("mining_env/CooperativeMiningC3-v0")`` (and ``C4``) -- the Gymnasium centralised team view,
  registered on import, also reachable as ``"mining_env:mining_env/CooperativeMiningC3-v0"`` with no import.
* :mod:`mining_env.config` -- configs, presets, layouts and the team objectives.
"""

from mining_env.config import PRESETS, Layout, MiningConfig, make_config, sample_layout
from mining_env.cooperative_mining import CooperativeMiningEnv, parallel_env

__all__ = ["CooperativeMiningEnv", "parallel_env", "MiningConfig", "Layout", "PRESETS", "make_config",
           "sample_layout"]
