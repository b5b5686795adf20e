"""The batched engine as a Gymnasium ``VectorEnv``: ``num_envs`` team views stepped as one tensor program.

    envs = gym.make_vec("mining_env/CooperativeMiningC3-v0", num_envs=64, vectorization_mode="vector_entry_point")
    obs, infos = envs.reset(seed=0)                  # (64, S, 20) float32
    obs, rewards, terminations, truncations, infos = envs.step(actions)  # actions (64, S, 3)

Each sub-env is the centralised team view of :mod:`mining_env.team_env` (same spaces): observation
``Box(S, 20)``, action ``Box(-1, 1, (S, 3))``, reward the team's 2-vector, so ``rewards`` is ``(num_envs, 2)``
float64. ``reward_space`` (also ``single_reward_space``) is one sub-env's ``Box((2,))``, as in MO-Gymnasium's
``MOSyncVectorEnv``, so that its vector wrappers (``MORecordEpisodeStatistics``) apply. ``terminations`` is always
false; every episode is truncated after ``max_steps``.

``infos["utility"]`` is the ``(num_envs, S)`` class utility of every step. When episodes end, ``infos`` also
holds ``team_fitness (num_envs, 2)``, ``ores_refined``, ``ores_refined_fraction`` and ``class_credits
(num_envs, 3)``, each with its Gymnasium mask (``infos["_team_fitness"]``, ...) marking the episodes that ended.

Autoreset (``metadata["autoreset_mode"]``): ``NEXT_STEP`` by default, Gymnasium's default. The step that
truncates an episode returns its last observation; the next ``step`` ignores that episode's action, resets it
and returns its first observation with reward 0 and ``truncation`` false. ``autoreset_mode=SAME_STEP``
resets in the truncating step instead: it returns the new episode's first observation, and the last one is in
``infos["final_obs"]`` (with ``infos["final_info"]`` holding the end-of-episode values). ``DISABLED``: nothing
is reset; call ``reset(options={"reset_mask": mask})`` before stepping again (stepping an ended sub-env raises).

Layouts: the fixed layout of ``layout_seed`` (or ``layout=``) in every sub-env; with ``randomize_layout=True``
every reset of sub-env ``i`` draws a fresh layout from its own RNG, seeded by ``reset(seed=s)`` with
``s + i``. Keyword arguments: those of ``gym.make`` for this id (``preset``, ``layout``, any
:class:`~mining_env.config.MiningConfig` field), plus ``device`` and ``dtype`` of the engine.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from mining_env.config import Layout, sample_layout
from mining_env.engine import BatchedMiningEngine
from mining_env.team_env import CooperativeMiningTeamEnv


_END_KEYS = ("team_fitness", "ores_refined", "ores_refined_fraction", "class_credits")


class MiningVectorEnv(VectorEnv):
    """``num_envs`` cooperative-mining team views on one :class:`~mining_env.engine.BatchedMiningEngine`."""

    def __init__(self, num_envs: int = 1, preset: str = "c3", layout: Layout | None = None,
                 render_mode: str | None = None, device: str | torch.device = "cpu",
                 dtype: torch.dtype = torch.float32, autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                 **config_overrides: Any):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs={num_envs!r} is invalid: expected an integer >= 1")
        if render_mode is not None:
            raise ValueError(f"render_mode={render_mode!r} is invalid: the vector env does not render; render "
                             f"one episode with gym.make(...) instead")
        try:
            autoreset_mode = AutoresetMode(autoreset_mode)
        except ValueError:
            raise ValueError(f"autoreset_mode={autoreset_mode!r} is invalid: expected one of "
                             f"{[m.value for m in AutoresetMode]}") from None
        # The single team view defines the config and the spaces; it is not stepped.
        single = CooperativeMiningTeamEnv(preset, layout=layout, **config_overrides)
        self.config = single.config
        self.num_envs = int(num_envs)
        self.metadata = {"autoreset_mode": autoreset_mode}
        self.render_mode = None
        self.single_observation_space = single.observation_space
        self.single_action_space = single.action_space
        self.single_reward_space = single.reward_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        # MO-Gymnasium's vector envs keep one sub-env's reward space: its wrappers read the number of objectives
        # as reward_space.shape[0].
        self.reward_space = self.single_reward_space
        # The fixed layout (explicit or of layout_seed); with randomize_layout every reset replaces it.
        self.engine = BatchedMiningEngine(self.config, single.parallel.layout, batch_size=self.num_envs,
                                          device=device, dtype=dtype)
        single.close()
        self._rngs = [seeding.np_random(None)[0] for _ in range(self.num_envs)]
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._started = False

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
        """Reset every sub-env (or ``options["reset_mask"]``'s); ``seed``: an int (sub-env ``i`` gets
        ``seed + i``) or one seed per sub-env."""
        super().reset(seed=seed if seed is None or isinstance(seed, (int, np.integer)) else None)
        if seed is not None:
            seeds = [seed + i for i in range(self.num_envs)] if isinstance(seed, (int, np.integer)) else seed
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed has {len(seeds)} entries; expected one per sub-env ({self.num_envs})")
            self._rngs = [seeding.np_random(s)[0] for s in seeds]
        mask = np.ones(self.num_envs, dtype=bool)
        if options and "reset_mask" in options:
            mask = np.asarray(options["reset_mask"], dtype=bool)
            if mask.shape != (self.num_envs,):
                raise ValueError(f"options['reset_mask'] has shape {mask.shape}; expected ({self.num_envs},)")
            if not self._started and not mask.all():
                raise ValueError("the first reset must reset every sub-env")
        obs = self._reset_episodes(mask)
        self._started = True
        self._autoreset &= ~mask
        return obs.cpu().numpy().astype(np.float32), {}

    def _reset_episodes(self, mask: np.ndarray) -> torch.Tensor:
        if self.config.randomize_layout:
            rows = np.flatnonzero(mask)
            self.engine.set_layouts([sample_layout(self.config, self._rngs[i]) for i in rows], index=rows)
        return self.engine.reset(torch.as_tensor(mask, device=self.engine.device))

    def step(self, actions):
        if not self._started:
            raise RuntimeError("step() called before reset()")
        actions = torch.as_tensor(np.asarray(actions), device=self.engine.device)
        if actions.shape != self.action_space.shape:
            raise ValueError(f"actions has shape {tuple(actions.shape)}; expected {self.action_space.shape} = "
                             f"(num_envs, agents, (dx, dy, work))")
        mode = self.metadata["autoreset_mode"]
        # NEXT_STEP: the episodes that ended in the last step restart in this one, ignoring their actions.
        starting = self._autoreset if mode == AutoresetMode.NEXT_STEP else np.zeros(self.num_envs, dtype=bool)
        if starting.any():
            # The engine refuses to step an ended episode: rewind these so that the step is legal; what it does
            # to them is discarded, and they are reset again (a fresh layout under randomize_layout) below.
            self.engine.reset(torch.as_tensor(starting, device=self.engine.device))
        obs, reward, utility, truncated = self.engine.step(actions)
        rewards = reward.double().cpu().numpy()
        truncations = truncated.cpu().numpy().copy()
        infos: dict[str, Any] = {"utility": utility.double().cpu().numpy()}
        ended = (self.engine.t == self.config.max_steps).cpu().numpy() & ~starting  # this step ended them
        if ended.any():
            self._end_of_episode_infos(infos, ended)
        observations = obs.cpu().numpy().astype(np.float32)
        if mode == AutoresetMode.NEXT_STEP:
            if starting.any():
                observations[starting] = self._reset_episodes(starting).cpu().numpy()[starting]
                rewards[starting] = 0.0
                truncations[starting] = False
                infos["utility"][starting] = 0.0
            self._autoreset = truncations.copy()
        elif mode == AutoresetMode.SAME_STEP and ended.any():
            infos["final_obs"] = np.array([observations[i] if e else None for i, e in enumerate(ended)],
                                          dtype=object)
            infos["_final_obs"] = ended.copy()
            infos["final_info"] = {key: value for key, value in infos.items() if key.lstrip("_") in _END_KEYS}
            infos["_final_info"] = ended.copy()
            observations[ended] = self._reset_episodes(ended).cpu().numpy()[ended]
        terminations = np.zeros(self.num_envs, dtype=bool)
        return observations, rewards, terminations, truncations, infos

    def _end_of_episode_infos(self, infos: dict, ended: np.ndarray) -> None:
        engine = self.engine
        refined = (engine.stages == 3).sum(dim=1).cpu().numpy()
        values = (engine.team_fitness.double().cpu().numpy(), refined, refined / engine.n_ores,
                  engine.class_credits.double().cpu().numpy())
        for key, value in zip(_END_KEYS, values):
            value = value.copy()
            value[~ended] = 0
            infos[key], infos[f"_{key}"] = value, ended.copy()
