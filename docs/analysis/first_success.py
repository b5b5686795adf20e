"""How often does a fresh random team get each stage done once? The odds a search starts from.

    python docs/analysis/first_success.py [--preset paper-c1] [--seeds 0 1 2 3 4] [--scales 1 10] [--teams 2000]

For each layout seed and initial weight scale (``TrainConfig.init_scale``), ``--teams`` teams of fresh random
per-slot policies (the preset's layout and composition, as its initial population draws them) play one episode
each. It prints the fraction of teams that refine at least one ore, and that give each class a credit (an ore
discovered, excavated, refined). A mainland whose offspring behave like their parents samples these odds only
with its first population; random search samples them with every team.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from mining_env.config import layout_for_seed
from moiim.config import PRESETS, preset_config
from moiim.evaluation import TeamEvaluator
from moiim.policy import random_vectors

BATCH = 200


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", choices=sorted(PRESETS), default="paper-c1")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--scales", type=float, nargs="+", default=[1.0, 10.0])
    parser.add_argument("--teams", type=int, default=2000, help="a multiple of 200")
    args = parser.parse_args()
    torch.set_num_threads(1)
    print("seed  scale  P(refine >= 1)  P(credit > 0): rover  excavator  refiner")
    for seed in args.seeds:
        env = preset_config(args.preset, seed=seed).env_config()
        layout = layout_for_seed(env)
        evaluator = TeamEvaluator(env, layout)
        classes = np.tile(np.asarray(layout.agent_classes), (BATCH, 1))
        for scale in args.scales:
            generator = torch.Generator().manual_seed(seed)
            refined, credited = 0, np.zeros(3)
            for _ in range(args.teams // BATCH):
                evaluation = evaluator.evaluate(classes, random_vectors(BATCH * layout.n_agents, generator,
                                                                        scale=scale))
                refined += int((evaluation.refined_fraction > 0).sum())
                credited += (evaluation.class_credits > 0).sum(axis=0)
            n = args.teams // BATCH * BATCH
            print(f"{seed:4d}  {scale:5g}  {refined / n:14.4f}  " + "  ".join(f"{p:.3f}" for p in credited / n))


if __name__ == "__main__":
    main()
