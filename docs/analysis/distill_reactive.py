"""Can the learners' actor play the reactive team with chosen headings? Distil it into one actor per agent.

    python docs/analysis/distill_reactive.py --preset c3 --seeds 0 1 2 3 4
    python docs/analysis/distill_reactive.py --preset c1 --iterations 8
    python docs/analysis/distill_reactive.py --preset c3 --shared     # one actor per class, as shared-* plays

The ladder's ``reactive, best headings`` row (``baselines.reactive.best_heading_search``) is a memoryless team of
the 20 sensors, so an actor of MOI-IM's architecture (``moiim.policy.Actor``, ``20 -> 64 -> 64 -> 64 -> 3``)
could in principle play it; whether one can is what this script measures. Per layout, it finds the teacher's
headings, then runs DAgger (Ross et al. 2011) with noise injection: each iteration plays ``--episodes`` episodes
in which every agent either plays its student actor or the teacher with Gaussian noise on its moves (half the
episodes each), labels every state an agent met with the teacher's action there, adds them to that agent's data
and refits its actor (mean squared error, Adam); with ``--shared``, every agent of a class feeds and plays one
actor of the class (where the teacher is one convoy, its agents of a class differ only in where they are). It
prints, per layout, what the teacher and the student team refine, one deterministic episode each, after every
iteration. A student team that refines what its teacher does shows that the actor can express the team, and that
a learner that stops below the row stops in the search. The student's score is not monotone in the iterations: on
``c1``, whose teacher is two convoys, a student that played its teacher's 6 ores of layout 0 at iteration 6 fell to
1 at iteration 7 (docs/findings.md reports 4 iterations).
"""

from __future__ import annotations

import argparse

import torch

from baselines.reactive import best_heading_search, convoy_policy, convoys_affordable
from mining_env.config import layout_for_seed, make_config
from mining_env.engine import BatchedMiningEngine, rollout
from moiim.policy import Actor, PolicyStack


def per_agent(stack: PolicyStack):
    """``obs (B, S, 20) -> actions (B, S, 3)``, agent ``j`` of every episode playing row ``j`` of ``stack``."""
    return lambda obs: stack(obs.transpose(0, 1).contiguous()).transpose(0, 1)


def distil(preset: str, seed: int, iterations: int, episodes: int, noise: float, fit_steps: int, shared: bool
           ) -> None:
    config = make_config(preset, layout_seed=seed)
    layout = layout_for_seed(config)
    found = best_heading_search(config, layout, convoys_affordable(config))
    engine = BatchedMiningEngine(layout.config_for(config), layout, batch_size=episodes, dtype=torch.float32)
    single = BatchedMiningEngine(layout.config_for(config), layout, batch_size=1, dtype=torch.float32)
    teacher = convoy_policy(engine.agent_classes, found.headings, found.settle_density)
    n_agents = engine.n_agents
    owner = engine.agent_classes[0].tolist() if shared else list(range(n_agents))  # agent j plays actor owner[j]
    torch.manual_seed(seed)
    actors = [Actor() for _ in range(max(owner) + 1)]
    optimizers = [torch.optim.Adam(a.parameters(), lr=1e-3) for a in actors]
    data_obs: list[list[torch.Tensor]] = [[] for _ in actors]
    data_act: list[list[torch.Tensor]] = [[] for _ in actors]
    generator = torch.Generator().manual_seed(seed)
    student_episode = torch.arange(episodes) < episodes // 2  # the other half: the noisy teacher
    for iteration in range(iterations):
        stack = PolicyStack.from_actors([actors[k] for k in owner])

        def mixed(obs: torch.Tensor) -> torch.Tensor:
            label = teacher(obs)
            noisy = label.clone()
            noisy[..., :2] += noise * torch.randn(noisy[..., :2].shape, generator=generator)
            own = per_agent(stack)(obs) if iteration > 0 else noisy
            for j in range(n_agents):  # every agent's state, labelled with what the teacher does there
                data_obs[owner[j]].append(obs[:, j].clone())
                data_act[owner[j]].append(label[:, j].clone())
            return torch.where(student_episode[:, None, None], own, noisy).clamp(-1, 1)

        rollout(engine, mixed)
        for j, (actor, optimizer) in enumerate(zip(actors, optimizers)):
            x, y = torch.cat(data_obs[j]), torch.cat(data_act[j])
            for _ in range(fit_steps):
                idx = torch.randint(len(x), (256,), generator=generator)
                loss = torch.nn.functional.mse_loss(actor(x[idx]), y[idx])
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
        with torch.no_grad():
            student = PolicyStack.from_actors([actors[k] for k in owner])
            refined = float(rollout(single, per_agent(student)).refined_fraction[0])
        print(f"{preset} layout {seed}{' shared' if shared else ''} iteration {iteration + 1}: "
              f"teacher {found.refined_fraction:.4f}, student team {refined:.4f}", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="c3")
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    parser.add_argument("--iterations", type=int, default=4)
    parser.add_argument("--episodes", type=int, default=32)
    parser.add_argument("--noise", type=float, default=0.3, help="std of the teacher's move noise")
    parser.add_argument("--fit-steps", type=int, default=300, help="Adam steps per actor and iteration")
    parser.add_argument("--shared", action="store_true", help="one actor per class instead of one per agent")
    args = parser.parse_args()
    torch.set_num_threads(1)
    for seed in args.seeds:
        distil(args.preset, seed, args.iterations, args.episodes, args.noise, args.fit_steps, args.shared)


if __name__ == "__main__":
    main()
