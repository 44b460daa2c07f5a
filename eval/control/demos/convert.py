"""python -m eval.control.demos convert IN.pickle OUT.npz: an R3M-format demo pickle as arrays only.

The pickle is read by the restricted unpickler (`unpickle.py`: no code runs; a forbidden global is an
error naming it) and validated as `load_demos` does; the .npz then loads with `allow_pickle=False` and
`--demos` takes it in place of the pickle."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import load_demos, write_npz


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m eval.control.demos", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="command", required=True)
    conv = sub.add_parser("convert", help="an R3M demo pickle to .npz (arrays only, loads without pickle)")
    conv.add_argument("pickle", type=Path, help="the demo pickle (a list of path dicts)")
    conv.add_argument("out", type=Path, help="the .npz to write")
    a = ap.parse_args(argv)
    if a.out.suffix != ".npz":
        print(f"error: {a.out}: the output must end in .npz", file=sys.stderr)
        return 2
    try:
        paths = load_demos(a.pickle)
        write_npz(paths, a.out)
    except (OSError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"{a.pickle} -> {a.out}: {len(paths)} paths")
    return 0


if __name__ == "__main__":
    sys.exit(main())
