"""What a task module gives `python -m eval` (eval/cli.py), kept apart from the parser so that a task
module, and the worker processes that import it to train heads, never load jsonargparse."""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass


class UsageError(ValueError):
    """Input the user can fix (a model that does not load, data that does not parse): one line, exit 2."""


@dataclass(frozen=True)
class Command:
    """What a task module gives the CLI: the dataclasses whose fields are its options (or `choose`,
    which picks them from the command line and names the profile sections it borrows defaults from),
    the fields taken as positional arguments, and `run(*instances) -> exit status`. A field with
    metadata {"option": False} is no option."""
    help: str
    options: tuple[type, ...]
    run: Callable[..., int]
    positional: tuple[str, ...] = ()
    choose: Callable[[list[str]], tuple[tuple[type, ...], tuple[str, ...]]] | None = None
