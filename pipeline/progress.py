"""Progress of a long stage on stderr: a tqdm bar on a terminal; otherwise (logs, SLURM) one line at
every `every` fraction with the count, rate and time left; and one summary line at the end. Never in
a stage's outputs (DVC hashes those; timings differ run to run)."""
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


def progress(items: Iterable[T], total: int | None, desc: str, unit: str = "item", every: float = 0.1,
             stream=None, tty: bool | None = None) -> Iterator[T]:
    """Yield `items` unchanged, reporting how far through `total` they are."""
    stream = stream if stream is not None else sys.stderr
    tty = stream.isatty() if tty is None else tty
    start, done = time.perf_counter(), 0
    if tty:
        from tqdm import tqdm
        with tqdm(items, total=total, desc=desc, unit=unit, file=stream, dynamic_ncols=True) as bar:
            for x in bar:
                done += 1
                yield x
    else:
        step = max(1, int(total * every)) if total else 0
        for x in items:
            done += 1
            yield x
            if step and done % step == 0 and done < total:
                dt = time.perf_counter() - start
                rate = done / dt if dt > 0 else float("inf")
                print(f"{desc}: {done}/{total} {_plural(unit)} ({100 * done / total:.0f} %), {rate:.1f} {unit}/s, "
                      f"{_clock((total - done) / rate)} left", file=stream, flush=True)
    dt = time.perf_counter() - start
    print(f"{desc}: {done} {_plural(unit)} in {_clock(dt)} ({done / dt if dt > 0 else 0:.1f} {unit}/s)", file=stream, flush=True)
