"""Command line of the harness (spec 6): ``python -m leaderboard {sweep,score,figures,build,submit}``.

    python -m leaderboard sweep --presets c3 --seeds 0 1 2 3 4 --frames 1.5e6 --workers 2   # runs/sweep/...
    python -m leaderboard sweep ... --ray auto                  # the same grid as Ray tasks on a cluster
    python -m leaderboard score runs/sweep                      # leaderboard/results/*.csv
    python -m leaderboard score runs/wm10 --label 10M --learners ippo-curriculum   # those runs only, as LEARNER@10M
    python -m leaderboard figures                               # leaderboard/results/figures/*.png
    python -m leaderboard build                                 # LEADERBOARD.md and site/index.html
    python -m leaderboard submit RUN_DIR... --learner NAME      # validate and replay outside runs, add them
"""

from __future__ import annotations

import argparse
import logging
import re
import sys
from pathlib import Path

from moiim.run.cli import parse_frames


def _sweep(args: argparse.Namespace) -> int:
    from leaderboard.sweep import grid, sweep

    specs = grid(args.learners, args.presets, args.seeds, args.frames, args.checkpoint_every)
    results = sweep(specs, args.root, workers=args.workers, ray_address=args.ray, progress=not args.quiet)
    ran = [r for r in results if r["status"] == "done"]
    print(f"{args.root}: {len(results)} runs, {len(ran)} run now, {len(results) - len(ran)} already done")
    return 0


def _score(args: argparse.Namespace) -> int:
    from leaderboard.score import labelled, score_runs, sweep_runs, write_results

    runs = [(run_dir, labelled(learner, args.label))
            for root in args.roots for run_dir, learner in sweep_runs(root)
            if args.learners is None or learner in args.learners]
    if not runs:
        of = f" of {', '.join(args.learners)}" if args.learners else ""
        print(f"no finished runs{of} under {', '.join(map(str, args.roots))} (expected "
              f"ROOT/<preset>/<learner>/seed<k>)")
        return 1
    stored = write_results(score_runs(runs), args.results)
    print(f"{args.results}: scored {len(runs)} runs; {len(stored.runs)} rows stored")
    return 0


def _figures(args: argparse.Namespace) -> int:
    from leaderboard.figures import paper_figures

    for path in paper_figures(args.results):
        print(path)
    return 0


SUBMITTED_NAME = re.compile(r"[a-z0-9][a-z0-9._-]{0,63}")
"""A submission's learner name: lower case letters, digits, ``.``, ``_`` and ``-``, at most 64 characters."""


def _submit(args: argparse.Namespace) -> int:
    from baselines.learners import LEARNERS
    from leaderboard.score import BUDGETS, REFERENCES, labelled, score_runs, write_results
    from leaderboard.validate import SubmissionError, validate_run

    def refuse(message: str) -> int:
        print(f"submission refused: {message}", file=sys.stderr)
        return 2

    name = args.learner
    if not SUBMITTED_NAME.fullmatch(name):
        return refuse(f"--learner {name[:64]!r}: expected a name of lower case letters, digits, '.', '_' and '-' "
                      "(at most 64), starting with a letter or digit")
    if name in LEARNERS or name in REFERENCES:
        return refuse(f"--learner {name!r} is the name of one of the package's own rows (its learners: "
                      f"{', '.join(LEARNERS)}; references: {', '.join(REFERENCES)}); a submission enters under a name "
                      "of its own")
    label = labelled(name, args.label)
    max_budget = None if args.label else max(BUDGETS.values())  # a longer run enters only under a label of its own
    seen: dict[tuple[str, int], Path] = {}
    validated = []
    for run_dir in args.run_dirs:
        try:
            run = validate_run(run_dir, max_budget)
        except SubmissionError as error:
            return refuse(str(error))
        key = (run.env_preset, run.seed)
        if key in seen:
            return refuse(f"{run_dir} and {seen[key]} are both runs of preset {key[0]} seed {key[1]}; expected one "
                          "run per preset and seed under one name")
        seen[key] = Path(run_dir)
        validated.append(run)
    stored = write_results(score_runs([(run.path, label) for run in validated], source="submitted",
                                      checks={run.path: run.replayed for run in validated}), args.results)
    print(f"{args.results}: added {len(validated)} runs as {label} (submitted); {len(stored.runs)} rows stored")
    return 0


def main(argv: list[str] | None = None) -> int:
    from leaderboard import build
    from leaderboard.score import RESULTS_DIR
    from baselines.learners import LEARNERS

    parser = argparse.ArgumentParser(prog="python -m leaderboard", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    commands = parser.add_subparsers(dest="command", required=True)
    results = dict(type=Path, default=RESULTS_DIR, help="the stored results (default: leaderboard/results)")

    run = commands.add_parser("sweep", help="train a grid of learners x presets x seeds (skips finished runs)")
    run.add_argument("--learners", nargs="+", default=list(LEARNERS), choices=LEARNERS, metavar="LEARNER",
                     help=f"default: all of {', '.join(LEARNERS)}")
    run.add_argument("--presets", nargs="+", default=["c3"])
    run.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    run.add_argument("--frames", type=parse_frames, default=1_500_000, help="frames per run (default 1.5e6)")
    run.add_argument("--checkpoint-every", type=int, metavar="GENERATIONS",
                     help="generations between checkpoints (default: each learner preset's)")
    run.add_argument("--root", type=Path, default=Path("runs/sweep"), help="ROOT/<preset>/<learner>/seed<k>")
    run.add_argument("--workers", type=int, default=1, help="local processes, one run each (default 1)")
    run.add_argument("--ray", metavar="ADDRESS", help="run as Ray tasks: 'auto', a cluster address, or 'local'")
    run.add_argument("--quiet", action="store_true")
    run.set_defaults(handler=_sweep)

    score = commands.add_parser("score", help="score finished runs into the stored results")
    score.add_argument("roots", nargs="*", type=Path, default=[Path("runs/sweep")], help="sweep roots")
    score.add_argument("--label", help="appended to these runs' learner names as LEARNER@LABEL, e.g. 7M for runs "
                       "that go on past the budget of the main table")
    score.add_argument("--learners", nargs="+", choices=LEARNERS, metavar="LEARNER",
                       help="score only these learners' runs (default: every run under the roots), e.g. a "
                            "curriculum's runs past the budget and not the lower-rung runs it started from")
    score.add_argument("--results", **results)
    score.set_defaults(handler=_score)

    figures = commands.add_parser("figures", help="draw the paper's figures 3 to 6 from the stored results")
    figures.add_argument("--results", **results)
    figures.set_defaults(handler=_figures)

    page = commands.add_parser("build", help="write LEADERBOARD.md and site/index.html from the stored results")
    build.add_arguments(page)
    page.set_defaults(handler=build.run)

    submit = commands.add_parser("submit", help="validate outside run directories, replay their teams and add them to "
                                                "the results as submitted rows")
    submit.add_argument("run_dirs", nargs="+", type=Path, metavar="RUN_DIR")
    submit.add_argument("--learner", required=True, help="the name on the leaderboard: a name of its own, not one "
                        "of the package's learners or references (the page marks the row submitted)")
    submit.add_argument("--label", help="runs past the 1.5 M-frame budget enter as LEARNER@LABEL, e.g. 7M")
    submit.add_argument("--results", **results)
    submit.set_defaults(handler=_submit)

    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    return args.handler(args)


if __name__ == "__main__":
    sys.exit(main())
