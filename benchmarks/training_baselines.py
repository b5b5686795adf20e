"""Training throughput of every learner on one core: frames per second with learning, files and checkpoints.

(Not ``benchmarks/baselines.py``: a script of that name would shadow the ``baselines`` package.)

    python benchmarks/training_baselines.py [--preset c3] [--frames 30000]

Each learner of ``python -m baselines train`` runs ``baselines.run.train`` end to end on its preset for about
``--frames`` frames (whole generations) in a temporary directory, beside MOI-IM's ``moiim.train.train`` on
``paper-<preset>``; the table gives frames per second and the share of the wall time spent playing episodes
on the batched engine (``moiim.evaluation.TeamEvaluator.evaluate``; MOI-IM's island rollouts are not counted
there). ``moaim`` and ``mrl`` are listed once they are implemented.
"""

from __future__ import annotations

import argparse
import tempfile
import time

import torch

from baselines.learners import LEARNERS, make_config
from baselines.run import train
from moiim.evaluation import TeamEvaluator


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", default="c3", help="a preset every learner has (c3 or c4)")
    parser.add_argument("--frames", type=int, default=30_000)
    parser.add_argument("--learners", nargs="*", default=[*LEARNERS, "moiim"])
    args = parser.parse_args()
    torch.set_num_threads(1)

    playing = {"seconds": 0.0}
    evaluate = TeamEvaluator.evaluate

    def timed(self, *a, **k):
        started = time.perf_counter()
        out = evaluate(self, *a, **k)
        playing["seconds"] += time.perf_counter() - started
        return out

    TeamEvaluator.evaluate = timed
    rows = []
    for name in args.learners:
        playing["seconds"] = 0.0
        with tempfile.TemporaryDirectory() as out:
            started = time.perf_counter()
            if name == "moiim":
                from moiim.config import make_train_config
                from moiim.train import train as train_moiim

                config = make_train_config(f"paper-{args.preset}", total_frames=args.frames)
                metrics = train_moiim(config, out, progress=False)
                label = f"moiim (paper-{args.preset})"
            else:
                config = make_config(name, args.preset, total_frames=args.frames)
                metrics = train(LEARNERS[name].learner, config, out, progress=False)
                label = f"{name} ({args.preset})"
            wall = time.perf_counter() - started
        frames = int(metrics["frames"].iloc[-1])
        rows.append((label, frames, len(metrics), wall, playing["seconds"]))

    print(f"training on {args.preset}, 1 torch thread, about {args.frames:,} frames each, files and checkpoints "
          f"included")
    print(f"{'learner':<24}{'frames':>9}{'gens':>6}{'seconds':>9}{'frames/s':>10}{'playing':>9}")
    for label, frames, generations, wall, seconds in rows:
        print(f"{label:<24}{frames:>9,}{generations:>6}{wall:>9.1f}{frames / wall:>10,.0f}{seconds / wall:>9.0%}")


if __name__ == "__main__":
    main()
