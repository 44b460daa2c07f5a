"""python -m eval convert-demos IN.pickle OUT.npz: an R3M-format demo pickle as arrays only.

The pickle is read by the restricted unpickler (`unpickle.py`: no code runs; a forbidden global is an
error naming it) and validated as `load_demos` does; the .npz then loads with `allow_pickle=False` and
`--demos` takes it in place of the pickle."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ...command import Command, UsageError
from . import load_demos, write_npz


@dataclass(kw_only=True)
class ConvertOptions:
    pickle: Path                    # the demo pickle (a list of path dicts)
    out: Path                       # the .npz to write


def main(opts: ConvertOptions) -> int:
    if opts.out.suffix != ".npz":
        raise UsageError(f"{opts.out}: the output must end in .npz")
    try:
        paths = load_demos(opts.pickle)
        write_npz(paths, opts.out)
    except (OSError, ValueError) as e:
        raise UsageError(str(e)) from None
    print(f"{opts.pickle} -> {opts.out}: {len(paths)} paths")
    return 0


COMMAND = Command(__doc__, (ConvertOptions,), main, positional=("pickle", "out"))
