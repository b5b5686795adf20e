"""Speed of the pymunk reference env, the baseline the batched engine must beat.

    python benchmarks/reference_env.py [--episodes 20]

Steps whole episodes of each preset one team at a time, (1) with uniform random actions and (2) with 16 (c3) or
18 (c4) per-agent MLP policies (``moiim.policy.Actor``, 20-64-64-64-3), each called on its own agent's
observation one after the other, as a user stepping this env would. Prints env steps (team steps) per second.
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np
import torch

from mining_env import parallel_env
from moiim.policy import Actor


def random_policy(env, seed):
    rng = np.random.default_rng(seed)
    return lambda obs: {a: rng.uniform(-1, 1, 3).astype(np.float32) for a in obs}


def mlp_policy(env, seed):
    torch.manual_seed(seed)
    actors = {a: Actor() for a in env.possible_agents}

    @torch.no_grad()
    def act(obs):
        return {a: actors[a](torch.from_numpy(o)).numpy() for a, o in obs.items()}

    return act


def steps_per_second(preset: str, make_policy, episodes: int) -> float:
    env = parallel_env(preset)
    policy = make_policy(env, seed=0)
    obs, _ = env.reset(seed=0)
    env.step(policy(obs))  # warm up
    steps, start = 0, time.perf_counter()
    for episode in range(episodes):
        obs, _ = env.reset(seed=episode)
        while env.agents:
            obs, *_ = env.step(policy(obs))
            steps += 1
    return steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=20, help="episodes per measurement (50 steps each)")
    args = parser.parse_args()
    torch.set_num_threads(1)  # one core, as benchmarks/engine.py measures the batched engine
    print(f"pymunk reference env, one team at a time; {platform.processor() or platform.machine()}, "
          f"torch {torch.__version__} with {torch.get_num_threads()} thread(s); {args.episodes} episodes each\n")
    print("| preset | actions | env steps / s | agent steps / s | ms / env step |")
    print("|---|---|---:|---:|---:|")
    for preset in ("c3", "c4"):
        n_agents = len(parallel_env(preset).possible_agents)
        for name, make_policy in (("random", random_policy), (f"{n_agents} per-agent MLPs", mlp_policy)):
            rate = steps_per_second(preset, make_policy, args.episodes)
            print(f"| {preset} | {name} | {rate:,.0f} | {rate * n_agents:,.0f} | {1000 / rate:.3f} |")


if __name__ == "__main__":
    main()
