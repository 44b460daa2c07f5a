"""python -m eval TASK [options]: every evaluation through one parser (jsonargparse, as `python -m train`).

Tasks (`python -m eval TASK --help` lists each option with its default):
  grasp, refer       frozen features -> adapter head over seeds (ARC suction affordance, OCID-Ref grounding)
  control, imitate   behaviour cloning and language-conditioned keyframe imitation in live Meta-World rollouts
  intent             zero-shot intent scoring of expert episodes or real videos
  calibrate          a ladder of featurizers of known quality through grasp or refer
  report             every result in one table with intervals and paired tests
  curves             the training logs as one long CSV per loss term (what `dvc plots` overlays)
  convert-demos      an R3M demo pickle to arrays-only .npz
  verify-experts     can this install make control demos (scripted experts, headless GL)

Each task's options are the fields of its dataclasses, documented by their comments. A profile
(`--profile sample`, or the path of a YAML file like eval/profiles/sample.yaml) sets a task's defaults
from its section; `--config FILE` (flat, as `--print_config` writes it) and options given on the
command line override it, in that order. Bad input is one line on stderr naming it, exit status 2.
"""
from __future__ import annotations

import argparse
import dataclasses
import importlib
import inspect
import re
import sys
import types
import typing
from pathlib import Path

import yaml
from jsonargparse import ActionConfigFile, ActionYesNo, ArgumentParser, DefaultHelpFormatter

from .command import Command, UsageError

PROFILES = Path(__file__).with_name("profiles")
TASKS = {"grasp": "eval.grasp.task", "refer": "eval.refer.task", "control": "eval.control.bc",
         "imitate": "eval.imitate.task", "intent": "eval.intent.task", "calibrate": "eval.calibrate",
         "report": "eval.report", "curves": "eval.curves", "convert-demos": "eval.control.demos.convert",
         "verify-experts": "eval.control.verify"}


class Formatter(argparse.RawDescriptionHelpFormatter, DefaultHelpFormatter):
    """jsonargparse's help (types, defaults) below the task's docstring as written."""


def field_help(cls: type) -> dict[str, str]:
    """Each field's trailing comment, over the class and its dataclass bases."""
    found: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if dataclasses.is_dataclass(klass):
            for line in inspect.getsource(klass).splitlines():
                if m := re.match(r"\s+(\w+)\s*:[^#]*#\s*(.+)$", line):
                    found[m[1]] = m[2].strip()
    return found


def _plain(hint) -> tuple[object, bool, bool]:
    """(element type, is a sequence, may be None) of a field's type hint."""
    args = typing.get_args(hint)
    optional = isinstance(hint, types.UnionType) or typing.get_origin(hint) is typing.Union
    if optional:
        hint = next(a for a in args if a is not type(None))
    if typing.get_origin(hint) in (tuple, list):
        return typing.get_args(hint)[0], True, optional
    return hint, False, optional


def add_options(p: ArgumentParser, cls: type, defaults: dict, positional: tuple[str, ...], skip: set[str]) -> None:
    """One option per field of `cls` not in `skip` (then added to it): `--field-name`, typed by the
    field's hint, `--x/--no-x` for booleans, one or more values for tuples."""
    hints, helps = typing.get_type_hints(cls), field_help(cls)
    for f in dataclasses.fields(cls):
        if not f.init or f.name in skip or not f.metadata.get("option", True):
            continue
        skip.add(f.name)
        kind, seq, optional = _plain(hints[f.name])
        default = defaults.get(f.name, f.default if f.default is not dataclasses.MISSING else (
            f.default_factory() if f.default_factory is not dataclasses.MISSING else None))
        if isinstance(default, tuple):
            default = list(default)
        required = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING \
            and f.name not in defaults
        kw = dict(help=helps.get(f.name), default=default)
        if f.name in positional:
            p.add_argument(f.name, type=kind, nargs="+" if seq else None, help=kw["help"])
        elif kind is bool:
            p.add_argument("--" + f.name.replace("_", "-"), action=ActionYesNo(no_prefix="no-"), **kw)
        else:
            p.add_argument("--" + f.name.replace("_", "-"), type=kind | None if optional and not seq else kind,
                           nargs="+" if seq else None, required=required, **kw)


def option_names(message: str, positional: tuple[str, ...] = ()) -> str:
    """jsonargparse's field names in a message as the options a user types (`batch_size` -> `--batch-size`)."""
    flag = lambda name: name if name in positional else "--" + name.replace("_", "-")  # noqa: E731
    message = re.sub(r'Parser key "(\w+)"', lambda m: flag(m[1]), message)
    return re.sub(r"(arguments are required: )(.*)$",
                  lambda m: m[1] + ", ".join(flag(n.strip()) for n in m[2].split(",")), message)


def profile_section(profile: str, task: str) -> dict:
    """The `task` section of a profile: a name under eval/profiles/ or a YAML file's path."""
    path = Path(profile) if profile.endswith((".yaml", ".yml")) else PROFILES / f"{profile}.yaml"
    if not path.is_file():
        known = ", ".join(sorted(p.stem for p in PROFILES.glob("*.yaml")))
        raise UsageError(f"--profile {profile}: no such profile (known: {known}, or a .yaml path)")
    return dict((yaml.safe_load(path.read_text()) or {}).get(task) or {})


def profile_named(argv: list[str]) -> str:
    """The profile `argv` names (`--profile x` or `--profile=x`; default paper), read before the task's
    parser is built because it sets that parser's defaults."""
    pre = argparse.ArgumentParser(add_help=False, allow_abbrev=False, exit_on_error=False)
    pre.add_argument("--profile", default="paper")
    try:
        return pre.parse_known_args(argv)[0].profile
    except (argparse.ArgumentError, SystemExit):    # `--profile` without a value: the task's parser says so
        return "paper"


def make_parser(task: str, argv: list[str]) -> tuple[ArgumentParser, Command, tuple[type, ...]]:
    """The task's parser (defaults from the profile `argv` names), its command and option dataclasses."""
    cmd: Command = importlib.import_module(TASKS[task]).COMMAND
    options, borrowed = cmd.choose(argv) if cmd.choose else (cmd.options, ())
    names = {f.name for cls in options for f in dataclasses.fields(cls)}
    section, profile = {}, profile_named(argv) if "profile" in names else None
    if profile is not None:                         # sections borrowed (calibrate: its task's), then the task's own
        for name in borrowed:
            section.update({k: v for k, v in profile_section(profile, name).items() if k in names})
        own = profile_section(profile, task)
        if unknown := set(own) - names:
            raise UsageError(f"--profile {profile}: {task} has no option {', '.join(sorted(unknown))}")
        section.update(own)
    p = ArgumentParser(prog=f"python -m eval {task}", description=cmd.help, exit_on_error=False,
                       formatter_class=Formatter)
    p.add_argument("--config", action=ActionConfigFile, help="a flat YAML of these options (as --print_config writes)")
    added: set[str] = set()
    for cls in options:
        add_options(p, cls, section, cmd.positional, added)
    return p, cmd, options


def build(task: str, argv: list[str]) -> tuple[Command, list]:
    """The task's command and its option dataclasses filled from profile, config and argv."""
    p, cmd, options = make_parser(task, argv)
    try:
        ns = p.parse_args(argv)
    except Exception as e:                          # jsonargparse's own message, one line, naming the option
        raise UsageError(option_names(" ".join(str(e).split()), cmd.positional)[:400]) from None
    values = {k: tuple(v) if isinstance(v, list) else v for k, v in vars(ns).items() if k != "config"}
    return cmd, [cls(**{f.name: values[f.name] for f in dataclasses.fields(cls) if f.name in values})
                 for cls in options]


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__)
        return 0 if argv else 2
    if argv[0] not in TASKS:
        print(f"error: unknown task {argv[0]!r}: choose one of {', '.join(TASKS)}", file=sys.stderr)
        return 2
    from .images import DataError
    try:
        cmd, options = build(argv[0], argv[1:])
        return cmd.run(*options)
    except (UsageError, DataError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
