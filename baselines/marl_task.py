"""BenchMARL's task for cooperative mining: its TorchRL env is ``mining_env.torchrl_env.MiningTorchRLEnv`` over the
batched engine, for one weight vector over the objectives (``baselines.marl``). A module of its own because
BenchMARL pickles the task (its ``config.pkl``), and imports BenchMARL, which ``baselines.marl`` does only when a run
starts."""

from __future__ import annotations

from benchmarl.environments.common import TaskClass
from torchrl.data import Composite

from mining_env.config import Layout, MiningConfig
from mining_env.torchrl_env import MiningTorchRLEnv


class CooperativeMiningTask(TaskClass):
    """One layout under one config, its team reward ``weights . dPhi_norm`` plus ``utility_coef`` times the class
    utility. Continuous actions only; the global state is MAPPO's critic input."""

    @classmethod
    def of(cls, env_config: MiningConfig, layout: Layout, weights: tuple[float, float], utility_coef: float
           ) -> "CooperativeMiningTask":
        return cls(name="cooperative_mining", config={"env_config": env_config, "layout": layout,
                                                      "weights": tuple(weights), "utility_coef": utility_coef})

    def get_env_fun(self, num_envs, continuous_actions, seed, device):
        config = self.config
        return lambda: MiningTorchRLEnv(config["env_config"], config["layout"], num_envs, config["weights"],
                                        config["utility_coef"], device=device)

    def supports_continuous_actions(self) -> bool:
        return True

    def supports_discrete_actions(self) -> bool:
        return False

    def max_steps(self, env) -> int:
        return self.config["env_config"].max_steps

    def has_render(self, env) -> bool:
        return False

    def group_map(self, env):
        return env.group_map

    def observation_spec(self, env) -> Composite:
        spec = env.full_observation_spec_unbatched.clone()
        del spec["state"]
        return spec

    def info_spec(self, env) -> None:
        return None

    def state_spec(self, env) -> Composite:
        return Composite(state=env.full_observation_spec_unbatched["state"].clone())

    def action_spec(self, env) -> Composite:
        return env.full_action_spec_unbatched

    def action_mask_spec(self, env) -> None:
        return None

    @staticmethod
    def env_name() -> str:
        return "cooperative_mining"
