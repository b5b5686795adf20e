"""The flags every ``train`` command has (``python -m moiim train``, ``python -m baselines train ALGO``), and how they
become a learner's config.

``--preset P`` picks a config; ``--seed``, ``--frames``, ``--device``, ``--env FIELD=VALUE`` (a field of the
environment's config) and ``--set FIELD=VALUE`` (a field of the learner's config, ``NESTED.FIELD`` for a nested
config's) change it; values are read as JSON (``true``, ``3``, ``0.5``), anything else as a string. ``--resume``
continues the run in ``--out`` as its ``config.json`` says: only ``--frames`` and the checkpoint options may change,
and a flag that contradicts the stored config is a usage error that names it.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path
from typing import Any, Callable

import pandas as pd
import torch

from moiim.run import directory
from moiim.run.config import RUN_CONTROL_FIELDS, RunConfig

FLAGS = {"env_preset": "--preset", "env_overrides": "--env", "seed": "--seed", "device": "--device",
         "total_frames": "--frames", "checkpoint_every": "--checkpoint-every",
         "checkpoint_minutes": "--checkpoint-minutes"}
"""The fields of ``RunConfig`` that have flags of their own, which ``--set`` leaves to them."""


def parse_frames(text: str) -> int:
    value = float(text)
    if not value.is_integer() or value < 1:
        raise argparse.ArgumentTypeError(f"--frames {text!r}: expected a positive whole number such as 1.5e6")
    return int(value)


def _override_parser(flag: str, example: str) -> Callable[[str], tuple[str, object]]:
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
parse_config_override = _override_parser("--set", "population_size=10")


def add_run_arguments(parser: argparse.ArgumentParser, preset_help: str) -> None:
    """The flags of a run (module docstring) on ``parser``."""
    parser.add_argument("--preset", default=None, help=preset_help)
    parser.add_argument("--seed", type=int, default=None, help="seeds the layout and the run (default: the preset's, 0)")
    parser.add_argument("--frames", type=parse_frames, default=None,
                        help="total environment steps (default: the preset's, 1.5e6); a run ends at the end of the "
                             "generation that reaches them (random-search: at the last whole episode within them)")
    parser.add_argument("--device", default=None, help="torch device (default: the preset's, cpu)")
    parser.add_argument("--env", type=parse_env_override, action="append", default=[], metavar="FIELD=VALUE",
                        help="override a field of the environment's config (repeatable), e.g. presence_only=true")
    parser.add_argument("--set", type=parse_config_override, action="append", default=[], metavar="FIELD=VALUE",
                        help="override a field of the learner's config (repeatable), e.g. population_size=10, or of "
                             "a nested config, e.g. ddpg.action_l2=1")
    parser.add_argument("--out", type=Path, required=True, help="run directory")
    parser.add_argument("--resume", action="store_true",
                        help="continue the run in --out from its last checkpoint (--frames may extend it); says what "
                             "it resumed from, or that it found no checkpoint and starts afresh")
    parser.add_argument("--checkpoint-every", type=int, default=None, metavar="GENERATIONS",
                        help="checkpoint every this many generations (default: the preset's, 50)")
    parser.add_argument("--checkpoint-minutes", type=float, default=None, metavar="MINUTES",
                        help="also checkpoint once this much wall time has passed since the last checkpoint "
                             "(default: the preset's, 5; 0: off)")
    parser.add_argument("--threads", type=int, default=1,
                        help="torch threads (default 1: runs scale by running seeds side by side)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def set_threads(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    if args.threads < 1:
        parser.error(f"--threads {args.threads}: expected an integer >= 1")
    torch.set_num_threads(args.threads)


def _settings(parser: argparse.ArgumentParser, config_cls: type, pairs: list[tuple[str, object]]) -> dict:
    """The ``--set`` overrides as a dict, ``NESTED.FIELD`` ones (``ddpg.action_l2``) gathered into a dict per
    nested config; a field with its own flag, or a whole nested config, is a usage error."""
    fields = [field.name for field in dataclasses.fields(config_cls)]
    nested_configs = config_cls.NESTED_CONFIGS
    settings: dict = {}
    for name, value in pairs:
        outer, dot, inner = name.partition(".")
        if dot:
            kind = nested_configs.get(outer)
            if kind is None:
                parser.error(f"--set {name}: {outer!r} is not a nested config of {config_cls.__name__}; allowed: "
                             f"{', '.join(nested_configs) or 'none'}")
            allowed = [field.name for field in dataclasses.fields(kind)]
            if inner not in allowed:
                parser.error(f"--set {name}: not a field of {kind.__name__}; allowed: {', '.join(allowed)}")
            settings.setdefault(outer, {})[inner] = value
            continue
        if name not in fields:
            settable = [f for f in fields if f not in FLAGS and f not in nested_configs]
            nested = f" (and NESTED.FIELD for {', '.join(nested_configs)})" if nested_configs else ""
            parser.error(f"--set {name}: {config_cls.__name__} has no such field; fields: {', '.join(settable)}"
                         f"{nested}")
        if name in FLAGS:
            parser.error(f"--set {name}: use {FLAGS[name]}")
        if name in nested_configs:
            parser.error(f"--set {name}: a nested config ({nested_configs[name].__name__}); set its fields "
                         f"one by one, e.g. --set {name}.FIELD=VALUE")
        settings[name] = value
    return settings


def _changed(parser: argparse.ArgumentParser, config: RunConfig, changes: dict) -> RunConfig:
    """``config`` with ``changes`` (a nested config's as a dict of its fields); a value the config rejects is a
    usage error naming its field."""
    try:
        nested = {name: dataclasses.replace(getattr(config, name), **fields) for name, fields in changes.items()
                  if name in config.NESTED_CONFIGS}
        return config.replace(**{**changes, **nested})
    except (ValueError, TypeError) as error:
        parser.error(str(error))


def config_from_args(parser: argparse.ArgumentParser, args: argparse.Namespace, algorithm: str, config_cls: type,
                     preset: Callable[[str], RunConfig], default_preset: str, extra: dict[str, Any] | None = None,
                     extra_fields: tuple[str, ...] = ()) -> RunConfig:
    """The config the flags describe: ``preset(--preset or default_preset)`` changed by them, or with ``--resume``
    over a run directory, the stored config with only its run-control fields changed. ``extra`` holds the changes
    the command's own flags ask (``python -m baselines train``'s ``--mu``), by field; ``extra_fields`` names every
    field those flags set, which a resumed run keeps where they are not given."""
    extra = extra or {}
    run_control = {name: value for name, value in (
        ("total_frames", args.frames), ("checkpoint_every", args.checkpoint_every),
        ("checkpoint_minutes", args.checkpoint_minutes)) if value is not None}
    settings = {**_settings(parser, config_cls, args.set), **extra}

    def chosen(name: str) -> RunConfig:
        try:
            return preset(name)
        except ValueError as error:
            parser.error(str(error))

    def given(base: RunConfig) -> dict:
        changes = {name: value for name, value in (("seed", args.seed), ("device", args.device)) if value is not None}
        if args.env:
            changes["env_overrides"] = tuple({**dict(base.env_overrides), **dict(args.env)}.items())
        return changes

    if not args.resume and (args.out / directory.CONFIG).exists():
        parser.error(f"--out {args.out} already holds a run ({directory.CONFIG}); pass --resume to continue it or "
                     "choose another --out")
    if not (args.resume and (args.out / directory.CONFIG).exists()):
        base = chosen(args.preset or default_preset)
        return _changed(parser, base, {**settings, **given(base), **run_control})
    try:
        stored_algorithm, values = directory.read_config(args.out)
        stored = config_cls.from_dict(values) if stored_algorithm == algorithm else None
    except (ValueError, TypeError, json.JSONDecodeError) as error:
        parser.error(f"--resume: {args.out}/{directory.CONFIG} cannot be read: {error}")
    if stored is None:
        parser.error(f"--resume: {args.out} holds a run of {stored_algorithm}, not of {algorithm}")
    config = _changed(parser, stored, run_control)
    carried = {name: getattr(config, name) for name in ("seed", "device", "env_overrides", *RUN_CONTROL_FIELDS,
                                                         *(f for f in extra_fields if f not in extra))}
    conflicts = [flag for flag, differs in (
        ("--preset", args.preset is not None and _changed(parser, chosen(args.preset), {**carried, **settings})
         != config),
        ("--set", bool(args.set) and _changed(parser, config, _settings(parser, config_cls, args.set)) != config),
        *((f"--{name.replace('_', '-')}", _changed(parser, config, {name: value}) != config)
          for name, value in extra.items()),
        ("--env", bool(args.env) and _changed(parser, config, given(config)).env_overrides != config.env_overrides),
        ("--seed", args.seed is not None and args.seed != config.seed),
        ("--device", args.device is not None and args.device != config.device)) if differs]
    if conflicts:
        parser.error(f"--resume continues the run in {args.out} as its config.json says; {', '.join(conflicts)} "
                     "differ(s) from it (only --frames and the checkpoint options may change)")
    return config


def train_or_exit(parser: argparse.ArgumentParser, learner_cls, config: RunConfig, args: argparse.Namespace
                  ) -> pd.DataFrame:
    """``moiim.run.loop.train`` as a command runs it: a directory it refuses is a usage error, one line."""
    from moiim.run.loop import RunRefused, train

    try:
        return train(learner_cls, config, args.out, resume=args.resume, progress=not args.quiet)
    except (RunRefused, FileExistsError) as error:
        parser.error(str(error))


def report(out: Path, algorithm: str, metrics: pd.DataFrame, config: RunConfig, ends: str) -> str:
    """The line a ``train`` command prints when its run returns."""
    last = metrics.iloc[-1]
    return (f"{out}: {algorithm}, {int(last['generation'])} generations, {int(last['frames'])} frames (asked "
            f"{config.total_frames}: {ends}), best refined {100 * metrics['best_refined_fraction'].max():.1f} %, "
            f"hypervolume {last['hypervolume']:.3f}, {last['wall_seconds']:.0f} s")
