"""Every flag and positional of every entry point has a help text: each module's `main` is run only as
far as building its parser (`parse_known_args` records the parser and raises), then every action of
the parser and of its subcommands is checked. Nothing is parsed or run."""
import argparse
import importlib

import pytest

# (module, argv its main is given): argv picks a task where the parser depends on it.
ENTRY_POINTS = [
    ("pipeline.__main__", []),
    ("eval.__main__", []),
    ("eval.calibrate", ["grasp"]),
    ("eval.calibrate", ["refer"]),
    ("experiments.claims.__main__", []),
    ("eval.control.cli", []),
    ("eval.control.demos.__main__", []),
    ("eval.control.verify", []),
    ("eval.curves", []),
    ("eval.data.__main__", []),
    ("eval.imitate.cli", []),
    ("eval.intent.cli", []),
    ("eval.report", []),
]


class Captured(Exception):
    """Raised in place of parsing, once the parser is recorded."""


def captured_parser(monkeypatch, module: str, argv: list[str]) -> argparse.ArgumentParser:
    seen = []

    def record(self, *args, **kwargs):
        seen.append(self)
        raise Captured

    monkeypatch.setattr(argparse.ArgumentParser, "parse_known_args", record)
    main = importlib.import_module(module).main
    with pytest.raises(Captured):
        main(argv)
    return seen[0]


def without_help(parser: argparse.ArgumentParser, prefix: str = "") -> list[str]:
    missing = []
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                missing += without_help(sub, f"{prefix}{name} ")
        elif isinstance(action, argparse._HelpAction):
            continue
        elif not (isinstance(action.help, str) and action.help.strip()):
            missing.append(prefix + "/".join(action.option_strings or [action.dest]))
    return missing


@pytest.mark.parametrize("module,argv", ENTRY_POINTS, ids=[" ".join([m, *a]) for m, a in ENTRY_POINTS])
def test_every_flag_has_help(monkeypatch, module, argv):
    parser = captured_parser(monkeypatch, module, argv)
    assert parser._actions, f"{module}: captured a parser without actions"
    missing = without_help(parser)
    assert not missing, f"{module}: flags without help: {', '.join(missing)}"
    parser.format_help()            # every help text formats (a stray % would raise here)


def test_the_check_sees_a_missing_help():
    p = argparse.ArgumentParser()
    sub = p.add_subparsers()
    s = sub.add_parser("stage")
    s.add_argument("--documented", help="it says what it does")
    s.add_argument("--bare")
    s.add_argument("where")
    assert without_help(p) == ["stage --bare", "stage where"]
