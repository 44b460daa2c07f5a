"""python -m eval TASK [options]: see eval/cli.py (TASKS: the module of each task)."""
import sys

from .cli import TASKS, main  # noqa: F401

if __name__ == "__main__":
    sys.exit(main())
