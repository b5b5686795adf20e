"""IPPO's training speed on the batched engine, against the PettingZoo path and against the engine's own rollouts.

    python benchmarks/marl.py [--preset c3] [--iterations 4] [--n-envs 128] [--device cpu]

Three rates and a bound, measured in one run on one torch thread, each after a warm-up iteration, on ``--device``
(any torch device; the reference env of the PettingZoo path steps on the CPU whatever it is):

* IPPO on ``mining_env.torchrl_env.MiningTorchRLEnv`` (``baselines.marl.IPPOLearner`` with one weight vector,
  ``n_envs`` episodes per iteration): frames per second with collection and BenchMARL's PPO updates, as a run
  plays them (the deterministic team's evaluation episode included);
* the same BenchMARL IPPO (same config) on the PettingZoo path: the reference env (``mining_env.parallel_env``,
  its rewards scalarised to ``w . dPhi_norm``) through TorchRL's ``PettingZooWrapper``, ``--pz-envs`` of them in a
  ``SerialEnv`` (BenchMARL's way with an env that is not vectorised);
* the engine's own rollout rate with three class policies: ``mining_env.engine.rollout`` of ``n_envs`` teams whose
  agents play their class's random actor (``moiim.policy.GroupedPolicyStack``: each actor once, all its rows in one
  product), no learning.

And a bound: PPO's arithmetic alone, the forward and backward passes of IPPO's updates in plain torch (each class's
actor and critic of the same sizes, over the same agent-steps, epochs and minibatches, a Gaussian's clipped ratio
and the value's squared error, Adam), without collection, advantages or TorchRL: no IPPO with these settings
learns faster on this machine, so its rate over the engine's bounds what any PPO here leaves of the engine's.

It prints each rate and three ratios: IPPO batched over IPPO through PettingZoo (what the batched engine buys a deep
MARL learner; the aim is at least 10), over the engine's rollouts (what PPO's updates leave of the engine's rate;
the aim is at least 0.3), and the bound's over the engine's.
"""

from __future__ import annotations

import argparse
import copy
import time

import numpy as np
import torch
from benchmarl.environments.pettingzoo.common import PettingZooClass
from pettingzoo.utils import BaseParallelWrapper
from torch import nn
from torchrl.envs import PettingZooWrapper
from torchrl.modules import MLP

from baselines.marl import MARLConfig, IPPOLearner
from mining_env import parallel_env
from mining_env.config import ACT_DIM, CLASS_NAMES, OBS_DIM, fitness_bounds, layout_for_seed, make_config
from mining_env.engine import BatchedMiningEngine, rollout
from moiim.policy import HIDDEN_SIZES, GroupedPolicyStack, random_vectors


class ScalarReward(BaseParallelWrapper):
    """The reference env's 2-vector increments as the scalar ``w . dPhi_norm`` BenchMARL needs."""

    def __init__(self, env, weights):
        super().__init__(env)
        layout, config = env.unwrapped.layout, env.unwrapped.config
        bounds = fitness_bounds(layout, config)
        self.scale = np.where(bounds > 0, np.asarray(weights) / np.where(bounds > 0, bounds, 1.0), 0.0)

    def step(self, actions):
        observations, rewards, terminations, truncations, infos = super().step(actions)
        return observations, {a: float(np.dot(r, self.scale)) for a, r in rewards.items()}, terminations, \
            truncations, infos


class PettingZooPath(PettingZooClass):
    """BenchMARL's PettingZoo task class over the reference env of a preset."""

    def get_env_fun(self, num_envs, continuous_actions, seed, device):
        preset = self.config["preset"]
        return lambda: PettingZooWrapper(ScalarReward(parallel_env(preset, reward_mode="increments"), (0.5, 0.5)),
                                         categorical_actions=False, device=device, use_mask=False)

    def supports_continuous_actions(self) -> bool:
        return True

    def supports_discrete_actions(self) -> bool:
        return False

    def has_state(self) -> bool:
        return False

    def has_render(self, env) -> bool:
        return False

    def max_steps(self, env) -> int:
        return make_config(self.config["preset"]).max_steps


def synchronize(device: torch.device) -> None:
    """Wait for ``device``'s queued work, so that a timer read after it counts it."""
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def ippo_rate(learner: IPPOLearner, iterations: int) -> float:
    learner.step()  # warm-up: the first collection builds the buffers
    device = torch.device(learner.config.device)
    synchronize(device)
    started, frames = time.perf_counter(), learner.frames
    for _ in range(iterations):
        learner.step()
    synchronize(device)
    return (learner.frames - frames) / (time.perf_counter() - started)


def pettingzoo_rate(config: MARLConfig, envs: int, iterations: int) -> float:
    """The same experiment settings as ``IPPOLearner``'s, on the PettingZoo path, its BenchMARL loop iterated."""
    learner = IPPOLearner(config.replace(n_envs=envs))
    template = learner.experiments[0]
    from benchmarl.experiment import Experiment

    settings = copy.deepcopy(template.config)
    settings.__dict__.update(parallel_collection=False)
    experiment = Experiment(task=PettingZooPath(name="cooperative_mining", config={"preset": config.env_preset}),
                            algorithm_config=template.algorithm_config, model_config=template.model_config,
                            critic_model_config=template.critic_model_config, seed=0, config=settings)
    batches = iter(experiment.collector)
    learner._iteration(experiment, batches)  # warm-up
    started = time.perf_counter()
    for _ in range(iterations):
        learner._iteration(experiment, batches)
    return iterations * envs * make_config(config.env_preset).max_steps / (time.perf_counter() - started)


def engine_rate(preset: str, n_envs: int, rollouts: int, device: torch.device) -> float:
    config = make_config(preset)
    layout = layout_for_seed(config)
    engine = BatchedMiningEngine(config, layout, batch_size=n_envs, device=device)
    vectors = random_vectors(len(CLASS_NAMES), torch.Generator().manual_seed(0))
    slots = np.tile(np.asarray(layout.agent_classes), n_envs)  # every agent plays its class's actor
    stack = GroupedPolicyStack(vectors[slots].to(device))
    rollout(engine, stack.act_teams)
    synchronize(device)
    started = time.perf_counter()
    for _ in range(rollouts):
        rollout(engine, stack.act_teams)
    synchronize(device)
    return rollouts * n_envs * config.max_steps / (time.perf_counter() - started)


def ppo_arithmetic_rate(config: MARLConfig, iterations: int) -> float:
    """The bound of the module docstring: frames per second of PPO's update passes alone, IPPO's networks and
    settings, on random observations (the arithmetic does not depend on their values)."""
    env = config.env_config()
    layout = layout_for_seed(env)
    frames = config.n_envs * env.max_steps
    device = torch.device(config.device)
    generator = torch.Generator().manual_seed(0)
    groups = []
    for c in sorted(set(layout.agent_classes)):
        rows = frames * list(layout.agent_classes).count(c)
        actor = MLP(in_features=OBS_DIM, out_features=2 * ACT_DIM, num_cells=list(HIDDEN_SIZES),
                    activation_class=nn.ReLU)
        critic = MLP(in_features=OBS_DIM, out_features=1, num_cells=list(config.critic_hidden),
                     activation_class=nn.ReLU)
        actor, critic = actor.to(device), critic.to(device)
        parameters = [*actor.parameters(), *critic.parameters()]
        data = [torch.randn(rows, n, generator=generator).to(device) for n in (OBS_DIM, ACT_DIM, 1, 1, 1)]
        groups.append((actor, critic, parameters, torch.optim.Adam(parameters), data))

    def update() -> None:
        for actor, critic, parameters, optimizer, (obs, action, old_log_prob, advantage, value_target) in groups:
            for _ in range(config.ppo_epochs):
                for rows in torch.randperm(len(obs), generator=generator).to(device).chunk(config.minibatches):
                    mean, log_std = actor(obs[rows]).chunk(2, dim=-1)
                    log_prob = torch.distributions.Normal(mean, log_std.exp()).log_prob(action[rows]).sum(-1,
                                                                                                     keepdim=True)
                    ratio = (log_prob - old_log_prob[rows]).exp()
                    clipped = ratio.clamp(1 - config.clip_epsilon, 1 + config.clip_epsilon)
                    loss = -torch.minimum(ratio * advantage[rows], clipped * advantage[rows]).mean() \
                        + (critic(obs[rows]) - value_target[rows]).square().mean()
                    optimizer.zero_grad()
                    loss.backward()
                    nn.utils.clip_grad_norm_(parameters, config.max_grad_norm)
                    optimizer.step()

    update()  # warm-up
    synchronize(device)
    started = time.perf_counter()
    for _ in range(iterations):
        update()
    synchronize(device)
    return iterations * frames / (time.perf_counter() - started)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", default="c3")
    parser.add_argument("--iterations", type=int, default=4)
    parser.add_argument("--n-envs", type=int, default=MARLConfig().n_envs)
    parser.add_argument("--pz-envs", type=int, default=4, help="reference envs in the PettingZoo path's SerialEnv")
    parser.add_argument("--device", default="cpu", help="the torch device of every part but the reference env")
    args = parser.parse_args()
    torch.set_num_threads(1)
    config = MARLConfig(env_preset=args.preset, n_envs=args.n_envs, weights=((0.5, 0.5),), device=args.device)
    batched = ippo_rate(IPPOLearner(config), args.iterations)
    through_pettingzoo = pettingzoo_rate(config, args.pz_envs, max(1, args.iterations // 2))
    engine = engine_rate(args.preset, args.n_envs, 10, torch.device(args.device))
    arithmetic = ppo_arithmetic_rate(config, args.iterations)
    print(f"{args.preset}, {args.device}, one torch thread, IPPO with {args.n_envs} episodes an iteration, "
          f"{config.ppo_epochs} epochs of {config.minibatches} minibatches")
    print(f"IPPO on the batched engine (MiningTorchRLEnv):         {batched:>9,.0f} frames/s")
    print(f"IPPO through PettingZooWrapper ({args.pz_envs} reference envs):     {through_pettingzoo:>9,.0f} frames/s")
    print(f"the engine's rollouts, three class policies, B = {args.n_envs}: {engine:>9,.0f} frames/s")
    print(f"PPO's update arithmetic alone (plain torch, same networks): {arithmetic:>9,.0f} frames/s")
    print(f"batched / PettingZoo path = {batched / through_pettingzoo:.1f}x (target >= 10); "
          f"batched / engine rollouts = {batched / engine:.2f} (target >= 0.3); "
          f"update arithmetic alone / engine rollouts = {arithmetic / engine:.2f} (a bound on the last)")


if __name__ == "__main__":
    main()
