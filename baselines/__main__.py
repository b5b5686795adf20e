"""Command line: ``python -m baselines train ALGO --preset P --seed S --frames F --out DIR [--resume]`` (SPEC 4.0).

Every learner writes the run directory of ``baselines.run`` (the files of MOI-IM's, wherever the learner has
the thing), so that one reader serves every run. ``--env FIELD=VALUE`` overrides a field of the environment's
config and ``--set FIELD=VALUE`` one of the learner's config (both repeatable; values are read as JSON, anything
else as a string). ``--resume`` continues the run in ``--out`` as its ``config.json`` says; only ``--frames`` and
the checkpoint options may change.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import sys
import textwrap
from pathlib import Path

import torch

from baselines.learners import ALGORITHMS, LEARNERS, LearnerSpec, learner_spec, make_config, train_learner
from baselines.run import RunConfig, field_docs, read_config, read_final_mu
from moiim.__main__ import parse_env_override, parse_frames
from moiim.config import RUN_CONTROL_FIELDS


def _mu(text: str) -> tuple[float, float, float]:
    try:
        weights = tuple(float(p) for p in text.split(","))
    except ValueError:
        weights = ()
    if len(weights) != 3 or min(weights) < 0 or not sum(weights) > 0 or not all(w < float("inf") for w in weights):
        raise argparse.ArgumentTypeError(f"--mu {text!r}: expected three non-negative weights p0,p1,p2 (rover, "
                                         "excavator, refiner), e.g. 0.4,0.3,0.3")
    return tuple(w / sum(weights) for w in weights)  # type: ignore[return-value]


def _field_override(text: str) -> tuple[str, object]:
    name, sep, _ = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"--set {text!r}: expected FIELD=VALUE, e.g. population_size=10")
    return parse_env_override(text)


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
    lines = [*textwrap.wrap("learners (ALGO), their presets (--preset; any mining_env preset also plays, with the "
                            "learner's defaults) and their config fields (--set FIELD=VALUE):", 110), ""]
    for name in ALGORITHMS:
        spec = LEARNERS[name]
        end = "ends at the end of the generation that reaches --frames" if spec.whole_generations else \
            "ends exactly at --frames, rounded down to whole episodes"
        lines += [*textwrap.wrap(f"{name}: {spec.summary}; presets {', '.join(spec.presets)}; a run {end}", 110,
                                 initial_indent="  ", subsequent_indent="    "),
                  f"    {spec.config.__name__}:", *_fields_help(spec.config, common), ""]
    lines += ["  every learner's config also has:", *_fields_help(RunConfig, set()), ""]
    return "\n".join(lines)


def _config(parser: argparse.ArgumentParser, args: argparse.Namespace, spec: LearnerSpec, base: RunConfig,
            run_control: dict) -> RunConfig:
    """``base`` with the flags of ``args`` applied; a value the config rejects is a usage error naming it."""
    changes: dict = {}
    if args.seed is not None:
        changes["seed"] = args.seed
    if args.device is not None:
        changes["device"] = args.device
    if args.env:
        changes["env_overrides"] = tuple({**dict(base.env_overrides), **dict(args.env)}.items())
    names = {f.name for f in dataclasses.fields(spec.config)}
    for name, value in args.set:
        if name not in names:
            parser.error(f"--set {name}: {spec.config.__name__} has no such field; fields: {', '.join(sorted(names))}")
        changes[name] = value
    if (args.mu is not None or args.mu_from is not None) and not spec.has_mu:
        parser.error(f"--mu and --mu-from apply to the learners that play a drawn composition "
                     f"({', '.join(n for n, s in LEARNERS.items() if s.has_mu)}), not to {args.algorithm}")
    if args.mu is not None:
        changes.update(mu=args.mu, mu_from="")
    if args.mu_from is not None:
        try:
            mu = read_final_mu(args.mu_from)
        except ValueError as error:
            parser.error(str(error))
        changes.update(mu=tuple(p / sum(mu) for p in mu), mu_from=str(args.mu_from))
    changes.update(run_control)
    try:
        return base.replace(**changes)
    except (ValueError, TypeError) as error:
        parser.error(str(error))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m baselines", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser("train", help="train a baseline and write its run directory",
                              description=__doc__, epilog=_epilog(),
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    run.add_argument("algorithm", choices=ALGORITHMS, metavar="ALGO", help=f"one of {', '.join(ALGORITHMS)}")
    run.add_argument("--preset", default=None, help="the learner's preset (c3, c4) or any mining_env preset "
                                                    "(default: c3)")
    run.add_argument("--seed", type=int, default=None, help="seeds the layout and the run (default: 0)")
    run.add_argument("--frames", type=parse_frames, default=None,
                     help="total environment steps (default: the preset's, 1.5e6); every learner but random-search "
                          "ends at the end of the generation that reaches them, so it may run up to one generation "
                          "past")
    run.add_argument("--device", default=None, help="torch device (default: cpu)")
    run.add_argument("--env", type=parse_env_override, action="append", default=[], metavar="FIELD=VALUE",
                     help="override a field of the environment's config (repeatable), e.g. presence_only=true")
    run.add_argument("--set", type=_field_override, action="append", default=[], metavar="FIELD=VALUE",
                     help="override a field of the learner's config (repeatable), e.g. population_size=10")
    mu = run.add_mutually_exclusive_group()
    mu.add_argument("--mu", type=_mu, default=None, metavar="P0,P1,P2",
                    help="nsga2, spea2: draw each slot's class once per run from these weights (rover, excavator, "
                         "refiner; normalised) instead of the preset's composition")
    mu.add_argument("--mu-from", type=Path, default=None, metavar="RUN_DIR",
                    help="nsga2, spea2: as --mu, with the final mu of that run's metrics.csv (e.g. a MOI-IM run)")
    run.add_argument("--out", type=Path, required=True, help="run directory")
    run.add_argument("--resume", action="store_true",
                     help="continue the run in --out from its last checkpoint (--frames may extend it); says what "
                          "it resumed from, or that it found no checkpoint and starts afresh")
    run.add_argument("--checkpoint-every", type=int, default=None, metavar="GENERATIONS",
                     help="checkpoint every this many generations (default: the preset's, 50)")
    run.add_argument("--checkpoint-minutes", type=float, default=None, metavar="MINUTES",
                     help="also checkpoint once this much wall time has passed since the last checkpoint "
                          "(default: the preset's, 5; 0: off)")
    run.add_argument("--threads", type=int, default=1,
                     help="torch threads (default 1: runs scale by running seeds side by side)")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    if args.threads < 1:
        run.error(f"--threads {args.threads}: expected an integer >= 1")
    torch.set_num_threads(args.threads)
    spec = learner_spec(args.algorithm)

    run_control = {name: value for name, value in (
        ("total_frames", args.frames), ("checkpoint_every", args.checkpoint_every),
        ("checkpoint_minutes", args.checkpoint_minutes)) if value is not None}
    if args.resume and (args.out / "config.json").exists():
        try:
            algorithm, values = read_config(args.out)
            stored = spec.config.from_dict(values) if algorithm == args.algorithm else None
        except (ValueError, TypeError, json.JSONDecodeError) as error:
            run.error(f"--resume: {args.out}/config.json cannot be read: {error}")
        if stored is None:
            run.error(f"--resume: {args.out} holds a run of {algorithm}, not of {args.algorithm}")
        config = _config(run, argparse.Namespace(**{**vars(args), "seed": None, "device": None, "env": [],
                                                    "set": [], "mu": None, "mu_from": None}),
                         spec, stored, run_control)
        given = [flag for flag, value in (
            ("--preset", args.preset), ("--seed", args.seed), ("--device", args.device), ("--env", args.env),
            ("--set", args.set), ("--mu", args.mu), ("--mu-from", args.mu_from)) if value not in (None, [])]
        if given:
            carried = ("seed", "device", "env_overrides", *RUN_CONTROL_FIELDS) + (("mu", "mu_from") if spec.has_mu
                                                                                  else ())
            base = stored if args.preset is None else _preset(run, args).replace(
                **{name: getattr(stored, name) for name in carried})
            if _config(run, args, spec, base, run_control) != config:
                run.error(f"--resume continues the run in {args.out} as its config.json says, and "
                          f"{', '.join(given)} disagree(s) with it (only --frames and the checkpoint options may "
                          "change)")
    else:
        config = _config(run, args, spec, _preset(run, args), run_control)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    metrics = train_learner(args.algorithm, config, args.out, resume=args.resume, progress=not args.quiet)
    last = metrics.iloc[-1]
    ends = "a run ends at a whole generation" if spec.whole_generations else "whole episodes"
    print(f"{args.out}: {args.algorithm}, {int(last['generation'])} generations, {int(last['frames'])} frames (asked "
          f"{config.total_frames}: {ends}), best refined {100 * metrics['best_refined_fraction'].max():.1f} %, "
          f"hypervolume {last['hypervolume']:.3f}, {last['wall_seconds']:.0f} s")
    return 0


def _preset(parser: argparse.ArgumentParser, args: argparse.Namespace) -> RunConfig:
    try:
        return make_config(args.algorithm, args.preset or "c3")
    except ValueError as error:
        parser.error(str(error))


if __name__ == "__main__":
    sys.exit(main())
