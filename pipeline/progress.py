"""Progress of a long stage on stderr: a tqdm bar on a terminal; otherwise (logs, SLURM) a line with
the count, rate and time left at most every `every` seconds (a log stays readable: a 30-s stage
prints two, a one-hour one a line per 10 s, not one per batch); and one summary line at the end.
Never in a stage's outputs (DVC hashes those; timings differ run to run)."""
from __future__ import annotations

import sys
import time
from typing import Iterable, Iterator, TypeVar

T = TypeVar("T")


def _clock(seconds: float) -> str:
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    return f"{h}:{rest // 60:02d}:{rest % 60:02d}" if h else f"{rest // 60}:{rest % 60:02d}"


def _plural(unit: str) -> str:
    return {"batch": "batches"}.get(unit, unit + "s")


EVERY = 10.0        # seconds between two lines off a terminal


def progress(items: Iterable[T], total: int | None, desc: str, unit: str = "item", every: float = EVERY,
             stream=None, tty: bool | None = None, clock=time.perf_counter) -> Iterator[T]:
    """Yield `items` unchanged, reporting how far through `total` they are."""
    stream = stream if stream is not None else sys.stderr
    tty = stream.isatty() if tty is None else tty
    start, done = clock(), 0
    if tty:
        from tqdm import tqdm
        with tqdm(items, total=total, desc=desc, unit=unit, file=stream, dynamic_ncols=True) as bar:
            for x in bar:
                done += 1
                yield x
    else:
        last = start
        for x in items:
            done += 1
            yield x
            now = clock()
            if total and done < total and now - last >= every:
                last, rate = now, done / max(now - start, 1e-9)
                print(f"{desc}: {done}/{total} {_plural(unit)} ({100 * done / total:.0f} %), {rate:.1f} {unit}/s, "
                      f"{_clock((total - done) / rate)} left", file=stream, flush=True)
    dt = clock() - start
    print(f"{desc}: {done} {_plural(unit)} in {_clock(dt)} ({done / dt if dt > 0 else 0:.1f} {unit}/s)", file=stream, flush=True)
