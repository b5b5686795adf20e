"""Command line: ``python -m moiim train --preset paper-c3 --seed 0 --frames 1.5e6 --out runs/x [--resume]``;
``python -m moiim diagnose RUN_DIR...`` prints whether each island operator does its job in those runs.

``--env presence_only=true`` (repeatable) overrides a field of the environment's config for the run
(``TrainConfig.env_overrides``); ``--set progress_bonus=0.01`` (repeatable) a field of the preset's
``TrainConfig``, ``--set ddpg.action_l2=1`` one of a nested config, for ablations (``moiim.run.cli``).
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from moiim.config import PRESETS, TrainConfig, preset_config
from moiim.diagnostics import operator_checks, operator_summary
from moiim.run import cli
from moiim.train import MOIIM


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m moiim", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser("train", help="train MOI-IM and write a run directory")
    cli.add_run_arguments(run, f"one of {', '.join(sorted(PRESETS))} (default: paper-c3)")
    diagnose = commands.add_parser("diagnose", help="print whether each island operator does its job, per run "
                                                    "and class (moiim.diagnostics.operator_summary)")
    diagnose.add_argument("runs", type=Path, nargs="+", help="run directories")
    diagnose.add_argument("--frames", type=float, default=None,
                          help="only the generations within this many frames (default: the whole run)")
    args = parser.parse_args(argv)
    if args.command == "diagnose":
        summary = operator_summary(args.runs, args.frames)
        print(summary.to_string(index=False, float_format=lambda x: f"{x:.3f}"))
        print()
        print(operator_checks(summary).to_string(index=False))
        return 0
    cli.set_threads(run, args)
    config = cli.config_from_args(run, args, MOIIM.ALGORITHM, TrainConfig, preset_config, "paper-c3")
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    metrics = cli.train_or_exit(run, MOIIM, config, args)
    print(cli.report(args.out, MOIIM.ALGORITHM, metrics, config, "a run ends at a whole generation"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
