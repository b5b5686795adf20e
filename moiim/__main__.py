"""Command line: ``python -m moiim train --preset paper-c3 --seed 0 --frames 1.5e6 --out runs/x [--resume]``;
``python -m moiim diagnose RUN_DIR...`` prints whether each island operator does its job in those runs.

``--env presence_only=true`` (repeatable) overrides a field of the environment's config for the run
(``TrainConfig.env_overrides``); ``--set progress_bonus=0.01`` (repeatable) a field of the preset's
``TrainConfig``, for ablations. Values are read as JSON (``true``, ``3``, ``0.5``), anything else as a string.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import sys
from pathlib import Path

import torch

from moiim.config import NESTED_CONFIGS, PRESETS, RUN_CONTROL_FIELDS, TrainConfig, make_train_config
from moiim.diagnostics import operator_checks, operator_summary
from moiim.train import load_config, train


def parse_frames(text: str) -> int:
    value = float(text)
    if not value.is_integer() or value < 1:
        raise argparse.ArgumentTypeError(f"--frames {text!r}: expected a positive whole number such as 1.5e6")
    return int(value)


def _override_parser(flag: str, example: str):
    def parse(text: str) -> tuple[str, object]:
        name, sep, value = text.partition("=")
        if not sep or not name:
            raise argparse.ArgumentTypeError(f"{flag} {text!r}: expected FIELD=VALUE, e.g. {example}")
        try:
            return name, json.loads(value)
        except json.JSONDecodeError:
            return name, value
    return parse


parse_env_override = _override_parser("--env", "presence_only=true")
parse_config_override = _override_parser("--set", "progress_bonus=0.01")
NOT_SETTABLE = {"env_preset": "--preset", "env_overrides": "--env", "seed": "--seed", "device": "--device",
                "total_frames": "--frames", "checkpoint_every": "--checkpoint-every",
                "checkpoint_minutes": "--checkpoint-minutes"}
"""Fields that ``--set`` leaves to their own flags."""


def _settings(parser: argparse.ArgumentParser, pairs: list[tuple[str, object]]) -> dict:
    """The ``--set`` overrides as a dict, ``NESTED.FIELD`` ones (``ddpg.action_l2``) gathered into a dict per
    nested config; a field with its own flag, or a whole nested config, is a usage error."""
    fields = [field.name for field in dataclasses.fields(TrainConfig)]
    settings: dict = {}
    for name, value in pairs:
        outer, dot, inner = name.partition(".")
        if dot:
            kind = NESTED_CONFIGS.get(outer)
            if kind is None:
                parser.error(f"--set {name}: {outer!r} is not a nested config; allowed: "
                             f"{', '.join(NESTED_CONFIGS)}")
            allowed = [field.name for field in dataclasses.fields(kind)]
            if inner not in allowed:
                parser.error(f"--set {name}: not a field of {kind.__name__}; allowed: {', '.join(allowed)}")
            settings.setdefault(outer, {})[inner] = value
            continue
        if name not in fields:
            settable = [f for f in fields if f not in NOT_SETTABLE and f not in NESTED_CONFIGS]
            parser.error(f"--set {name}: not a field of TrainConfig; allowed: {', '.join(settable)} "
                         f"(and NESTED.FIELD for {', '.join(NESTED_CONFIGS)})")
        if name in NOT_SETTABLE:
            parser.error(f"--set {name}: use {NOT_SETTABLE[name]}")
        if name in NESTED_CONFIGS:
            parser.error(f"--set {name}: a nested config ({NESTED_CONFIGS[name].__name__}); set its fields "
                         f"one by one, e.g. --set {name}.FIELD=VALUE")
        settings[name] = value
    return settings


def _with_env(parser: argparse.ArgumentParser, config, env: list[tuple[str, object]]):
    """``config`` with the ``--env`` overrides (normalised and validated by ``TrainConfig``); a bad one is a
    usage error naming its field."""
    return _validated(parser, config, {"env_overrides": tuple(env)}) if env else config


def _validated(parser: argparse.ArgumentParser, config, changes: dict):
    """``config`` with ``changes``; a value ``TrainConfig`` rejects is a usage error naming its field."""
    try:
        nested = {name: dataclasses.replace(getattr(config, name), **fields) for name, fields in changes.items()
                  if name in NESTED_CONFIGS}
        return config.replace(**{**changes, **nested})
    except ValueError as error:
        parser.error(str(error))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m moiim", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser("train", help="train MOI-IM and write a run directory")
    run.add_argument("--preset", choices=sorted(PRESETS), default=None, help="default: paper-c3")
    run.add_argument("--seed", type=int, default=None, help="default: 0")
    run.add_argument("--frames", type=parse_frames, default=None,
                     help="total environment steps (default: the preset's); a run ends at the end of the "
                          "generation that reaches them, so it may run up to one generation past")
    run.add_argument("--device", default=None, help="torch device (default: the preset's, cpu)")
    run.add_argument("--env", type=parse_env_override, action="append", default=[], metavar="FIELD=VALUE",
                     help="override a field of the environment's config (repeatable), e.g. presence_only=true")
    run.add_argument("--set", type=parse_config_override, action="append", default=[], metavar="FIELD=VALUE",
                     help="override a field of the preset's TrainConfig (repeatable), e.g. progress_bonus=0.01, or "
                          "of a nested config, e.g. ddpg.action_l2=1")
    run.add_argument("--out", type=Path, required=True, help="run directory")
    run.add_argument("--resume", action="store_true",
                     help="continue the run in --out from its last checkpoint (--frames may extend it); "
                          "says what it resumed from, or that it found no checkpoint and starts afresh")
    run.add_argument("--checkpoint-every", type=int, default=None, metavar="GENERATIONS",
                     help="checkpoint every this many generations (default: the preset's, 50; a generation is "
                          "about 2,200 frames on paper-c3)")
    run.add_argument("--checkpoint-minutes", type=float, default=None, metavar="MINUTES",
                     help="also checkpoint once this much wall time has passed since the last checkpoint "
                          "(default: the preset's, 5; 0: off)")
    run.add_argument("--threads", type=int, default=1,
                     help="torch threads (default 1: runs scale by running seeds side by side)")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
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
    if args.threads < 1:
        parser.error(f"--threads {args.threads}: expected an integer >= 1")
    torch.set_num_threads(args.threads)

    run_control = {name: value for name, value in (
        ("total_frames", args.frames), ("checkpoint_every", args.checkpoint_every),
        ("checkpoint_minutes", args.checkpoint_minutes)) if value is not None}
    settings = _settings(parser, args.set)
    if args.resume and (args.out / "config.json").exists():
        config = _validated(parser, load_config(args.out), run_control)
        asked = _validated(parser, make_train_config(
            args.preset or "paper-c3", seed=config.seed, device=config.device, env_overrides=config.env_overrides,
            **{name: getattr(config, name) for name in RUN_CONTROL_FIELDS}), settings)
        conflicts = [f"--{name}" for name, differs in (
            ("preset", args.preset is not None and asked != config),
            ("set", bool(settings) and _validated(parser, config, settings) != config),
            ("env", bool(args.env) and dict(_with_env(parser, config, args.env).env_overrides)
             != dict(config.env_overrides)),
            ("seed", args.seed is not None and args.seed != config.seed),
            ("device", args.device is not None and args.device != config.device)) if differs]
        if conflicts:
            parser.error(f"--resume continues the run in {args.out} as its config.json says; "
                         f"{', '.join(conflicts)} differ from it (only --frames and the checkpoint options may "
                         "change)")
    else:
        overrides = {"seed": 0 if args.seed is None else args.seed, **run_control}
        if args.device is not None:
            overrides["device"] = args.device
        config = _with_env(parser, _validated(parser, make_train_config(args.preset or "paper-c3"),
                                              {**settings, **overrides}), args.env)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    metrics = train(config, args.out, resume=args.resume, progress=not args.quiet)
    last = metrics.iloc[-1]
    print(f"{args.out}: {int(last['generation'])} generations, {int(last['frames'])} frames (asked "
          f"{config.total_frames}: a run ends at a whole generation), best refined "
          f"{100 * metrics['best_refined_fraction'].max():.1f} %, hypervolume {last['hypervolume']:.3f}, "
          f"{last['wall_seconds']:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
