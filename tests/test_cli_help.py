"""Every flag and positional of every entry point has a help text: each module's `main` is run only as
far as building its parser (`parse_known_args` records the parser and raises), then every action of
the parser and of its subcommands is checked. Nothing is parsed or run."""
import argparse
import importlib

import pytest

# (module, argv its main is given): argv picks a task where the parser depends on it.
ENTRY_POINTS = [
    ("pipeline.__main__", []),
    ("experiments.claims.__main__", []),
]
# `python -m eval TASK`: one parser per task (eval/cli.py), calibrate once per calibrated task
EVAL_TASKS = [["grasp"], ["refer"], ["control"], ["imitate"], ["intent"], ["calibrate", "grasp"],
              ["calibrate", "refer"], ["report"], ["curves"], ["convert-demos"], ["verify-experts"]]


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


@pytest.mark.parametrize("argv", EVAL_TASKS, ids=" ".join)
def test_every_eval_option_has_help_and_a_default(argv):
    from eval.cli import TASKS, make_parser
    assert set(TASKS) == {a[0] for a in EVAL_TASKS}
    parser = make_parser(argv[0], argv[1:])[0]
    missing = without_help(parser)
    assert not missing, f"eval {argv[0]}: flags without help: {', '.join(missing)}"
    parser.format_help()
    formatter = parser._get_formatter()
    for action in parser._actions:
        if action.option_strings and action.dest not in ("help", "config", "print_config") and not action.required:
            assert "default:" in formatter._get_help_string(action), f"eval {argv[0]} {action.option_strings[0]}"


def test_the_check_sees_a_missing_help():
    p = argparse.ArgumentParser()
    sub = p.add_subparsers()
    s = sub.add_parser("stage")
    s.add_argument("--documented", help="it says what it does")
    s.add_argument("--bare")
    s.add_argument("where")
    assert without_help(p) == ["stage --bare", "stage where"]
