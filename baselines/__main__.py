"""Command line: ``python -m baselines train LEARNER --preset P --seed S --frames F --out DIR [--resume]`` (spec 4.0).

``LEARNER`` is any learner of the registry (``baselines.learners``): the baselines, MOI-IM (``moiim``,
``moiim-tuned``, ...) and the reference ``random-search``. ``--preset`` names the environment preset
(``mining_env.config.PRESETS``: ``c1`` to ``c4``, ``c1-wholemap`` to ``c4-wholemap``). Every learner writes the run
directory of ``moiim.run.directory``, so that one reader serves every run. ``--env FIELD=VALUE`` overrides a field
of the environment's config and ``--set FIELD=VALUE`` one of the learner's config (both repeatable; values are
read as JSON, anything else as a string). ``--resume`` continues the run in ``--out`` as its ``config.json`` says;
only ``--frames`` and the checkpoint options may change (``moiim.run.cli``).
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import sys
import textwrap
from pathlib import Path

from baselines.learners import LEARNERS, learner_spec
from mining_env.config import PRESETS as ENV_PRESETS
from moiim.run import cli
from moiim.run.config import RunConfig, field_docs
from moiim.run.directory import read_final_mu


def _mu(text: str) -> tuple[float, float, float]:
    try:
        weights = tuple(float(p) for p in text.split(","))
    except ValueError:
        weights = ()
    if len(weights) != 3 or min(weights) < 0 or not sum(weights) > 0 or not all(w < float("inf") for w in weights):
        raise argparse.ArgumentTypeError(f"--mu {text!r}: expected three non-negative weights p0,p1,p2 (rover, "
                                         "excavator, refiner), e.g. 0.4,0.3,0.3")
    return tuple(w / sum(weights) for w in weights)  # type: ignore[return-value]


def _fields_help(config: type, skip: set[str]) -> list[str]:
    docs, lines = field_docs(config), []
    for f in dataclasses.fields(config):
        if f.name in skip:
            continue
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        lines += textwrap.wrap(f"{f.name} = {default!r}: {docs.get(f.name, '')}", 108, initial_indent="    ",
                               subsequent_indent="        ")
    return lines


def _epilog() -> str:
    common = {f.name for f in dataclasses.fields(RunConfig)}
    lines = [*textwrap.wrap("learners, their config fields (--set FIELD=VALUE), and how a run ends; every learner "
                            f"plays every environment preset (--preset: {', '.join(ENV_PRESETS)}):", 110), ""]
    shown: set[type] = set()
    for name, spec in LEARNERS.items():
        end = "ends at the end of the generation that reaches --frames" if spec.whole_generations else \
            "ends exactly at --frames, rounded down to whole episodes"
        lines += textwrap.wrap(f"{name}: {spec.summary}; a run {end}", 110, initial_indent="  ",
                               subsequent_indent="    ")
        if spec.config not in shown:
            shown.add(spec.config)
            lines += [f"    {spec.config.__name__}:", *_fields_help(spec.config, common)]
        lines.append("")
    lines += ["  every learner's config also has:", *_fields_help(RunConfig, set()), ""]
    return "\n".join(lines)


def _mu_changes(parser: argparse.ArgumentParser, args: argparse.Namespace, name: str) -> dict:
    """``--mu`` and ``--mu-from`` as the changes of the config's ``mu`` and ``mu_from``."""
    if args.mu is None and args.mu_from is None:
        return {}
    if not learner_spec(name).has_mu:
        parser.error(f"--mu and --mu-from apply to the learners that play a drawn composition "
                     f"({', '.join(n for n, s in LEARNERS.items() if s.has_mu)}), not to {name}")
    if args.mu is not None:
        return {"mu": args.mu, "mu_from": ""}
    try:
        mu = read_final_mu(args.mu_from)
    except ValueError as error:
        parser.error(str(error))
    return {"mu": tuple(p / sum(mu) for p in mu), "mu_from": str(args.mu_from)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m baselines", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser("train", help="train a learner and write its run directory",
                              description=__doc__, epilog=_epilog(),
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    run.add_argument("learner", choices=list(LEARNERS), metavar="LEARNER", help=f"one of {', '.join(LEARNERS)}")
    cli.add_run_arguments(run, "the environment preset (default: c3)")
    mu = run.add_mutually_exclusive_group()
    mu.add_argument("--mu", type=_mu, default=None, metavar="P0,P1,P2",
                    help="nsga2, spea2: draw each slot's class once per run from these weights (rover, excavator, "
                         "refiner; normalised) instead of the preset's composition")
    mu.add_argument("--mu-from", type=Path, default=None, metavar="RUN_DIR",
                    help="nsga2, spea2: as --mu, with the final mu of that run's metrics.csv (e.g. a MOI-IM run)")
    args = parser.parse_args(argv)
    cli.set_threads(run, args)
    spec = learner_spec(args.learner)
    config = cli.config_from_args(run, args, spec.algorithm, spec.config, spec.preset, "c3",
                                  extra=_mu_changes(run, args, args.learner),
                                  extra_fields=("mu", "mu_from") if spec.has_mu else ())
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    metrics = cli.train_or_exit(run, spec.learner, config, args)
    ends = "a run ends at a whole generation" if spec.whole_generations else "whole episodes"
    print(cli.report(args.out, args.learner, metrics, config, ends))
    return 0


if __name__ == "__main__":
    sys.exit(main())
