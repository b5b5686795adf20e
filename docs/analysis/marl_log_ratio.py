"""How far PPO's ratio strays in an IPPO or MAPPO run: replay its generations and print, per generation, the largest
log-ratio ``log pi_new(a) - log pi_old(a)`` any minibatch of any weight's experiment met, where, and which class
updates were redone with the log-ratio capped (``baselines.marl.MAX_LOG_RATIO``).

    python docs/analysis/marl_log_ratio.py runs/wm_c1/c3-wholemap/ippo-ladder-entropy1e-4/seed2 --generations 16
    python docs/analysis/marl_log_ratio.py RUN --generations 16 --torchrl    # TorchRL's update as it is, no redo

A replay starts from the run's start (a curriculum run's ``init_from`` run must be on disk) and repeats the run's
generations bit for bit. A policy whose mean before ``tanh`` saturates float32's ``tanh`` stores actions far in the
Gaussian's tail, and their log-ratio can reach the hundreds; past about 88 float32's ``exp`` overflows and TorchRL's update leaves NaN parameters. With ``--torchrl``
the replay ends there, at the ``FloatingPointError`` the run met before the learner redid such updates.
"""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path

import torch

from baselines import marl


def replay(run: Path, generations: int, torchrl: bool) -> None:
    try:
        learner = marl.learner_of_run(run)
    except ValueError as error:
        raise SystemExit(str(error))
    plain, _ = marl._ratio_capped_loss()
    largest: dict[tuple[int, str], float] = {}
    log_weight = plain._log_weight

    def recording(loss, tensordict, adv_shape):  # every loss's log-ratio before any cap, by weight and class
        out = log_weight(loss, tensordict, adv_shape)
        key = (loss.weight_index, loss.group)
        largest[key] = max(largest.get(key, -float("inf")), float(out[0].detach().max()))
        return out

    plain._log_weight = recording
    for i, experiment in enumerate(learner.experiments):
        for group, loss in experiment.losses.items():
            loss.weight_index, loss.group = i, group
    if torchrl:
        learner._update = lambda experiment, group: learner._ppo_passes(experiment, group)
    print(f"{run}\n{'generation':>10} {'frames':>9} {'largest log-ratio':>17}  {'where':<24} redone")
    for _ in range(generations):
        largest.clear()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", RuntimeWarning)
            try:
                learner.step()
                ended = ""
            except FloatingPointError:
                ended = "  NaN parameters: the run ends here"
        # "ippo: generation 15, weights (1.0, 0.0), excavator's update left non-finite parameters; redone ..."
        redone = [str(w.message).split("weights ")[1].split("'s update")[0] for w in caught
                  if w.category is RuntimeWarning]
        (weight, group), value = max(largest.items(), key=lambda item: item[1])
        where = f"{learner.config.weights[weight]} {group}"
        print(f"{learner.generation + bool(ended):>10} {learner.frames:>9} {value:>17.1f}  {where:<24} "
              f"{', '.join(redone) or '-'}{ended}")
        if ended:
            break


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run", type=Path, help="a run directory of ippo or mappo")
    parser.add_argument("--generations", type=int, default=10, help="generations to replay (default 10)")
    parser.add_argument("--torchrl", action="store_true", help="TorchRL's update as it is: no update is redone")
    args = parser.parse_args()
    torch.set_num_threads(1)
    replay(args.run, args.generations, args.torchrl)


if __name__ == "__main__":
    main()
