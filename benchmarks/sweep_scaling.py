"""How a local sweep scales with its workers: the same runs with one worker, then with ``--workers`` of them.

    python benchmarks/sweep_scaling.py [--learner moiim] [--preset c3] [--frames 150000] [--workers 2]

``W`` runs (seeds ``0 .. W-1``) of ``leaderboard.sweep`` into a fresh directory, first one at a time, then ``W`` at
a time, each run on one torch thread in its own process as every sweep runs them. It prints the sweep's frames per
second both ways and their ratio (the target of a two-core machine: 1.8 or more), and each run's own training
seconds both ways: if the runs themselves slow down side by side, the cores share something (memory bandwidth,
caches, a turbo budget); if they do not, the gap is the start-up of the worker processes. Run it on an otherwise
idle machine: anything else running takes cores from the parallel half only.
"""

from __future__ import annotations

import argparse
import tempfile
import time

from leaderboard.sweep import LEARNERS, grid, sweep


def timed_sweep(learner: str, preset: str, frames: int, runs: int, workers: int) -> tuple[float, list[float]]:
    """Wall seconds of the whole sweep, and each run's own training seconds."""
    with tempfile.TemporaryDirectory() as root:
        started = time.perf_counter()
        results = sweep(grid([learner], [preset], range(runs), frames), root, workers=workers, progress=False)
        return time.perf_counter() - started, [result["seconds"] for result in results]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--learner", choices=LEARNERS, default="moiim")
    parser.add_argument("--preset", default="c3")
    parser.add_argument("--frames", type=int, default=150_000, help="frames per run")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()

    rows = {}
    for workers in (1, args.workers):
        wall, seconds = timed_sweep(args.learner, args.preset, args.frames, args.workers, workers)
        rows[workers] = wall
        print(f"{workers} worker(s): {args.workers} runs of {args.frames:,} frames in {wall:6.1f} s = "
              f"{args.workers * args.frames / wall:7,.0f} frames/s; each run's training "
              + ", ".join(f"{s:.1f}" for s in seconds) + " s")
    print(f"scaling, {args.workers} workers against 1: {rows[1] / rows[args.workers]:.2f}x "
          f"(ideal {args.workers}x)")


if __name__ == "__main__":
    main()
