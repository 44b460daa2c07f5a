"""Seeds over worker processes: head seeds (eval/protocol.py) and control's policy seeds (eval/control/bc.py).

Each seed trains on one thread, in a worker process when `workers` > 1 or in this process
otherwise, so the bytes of every result are the same for any worker count. On two cores two
single-threaded seeds at once do ~1.3x the work of one seed on two threads for the heads (their
small convolutions and norms do not scale across threads) and ~1.8x for control, whose MuJoCo
frames render on one thread whatever torch does (benchmarks/control_workers.py).
"""
from __future__ import annotations

import multiprocessing as mp
import os
from collections.abc import Callable, Sequence

import torch

PRELOAD = ["torch", "eval.grasp.task", "eval.refer.task", "eval.control.bc"]
_shared: tuple = ()         # a worker's `shared`, received once when the pool starts it


def _receive(shared: tuple) -> None:
    global _shared
    _shared = shared


def _one_thread(fn: Callable, args: tuple):
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return fn(*args)
    finally:
        torch.set_num_threads(threads)


def _in_worker(job: tuple[Callable, tuple]):
    fn, args = job
    return _one_thread(fn, (*_shared, *args))


def map_seeds(fn: Callable, jobs: Sequence[tuple], workers: int = 1, shared: tuple = (),
              each: Callable | None = None) -> list:
    """[fn(*shared, *job) for job in jobs], each on one thread, over `workers` processes (in order).
    `shared` (what every job reads: tables, settings) goes to each worker once, not with every job;
    `each(result)` is called as each result arrives, in order (progress lines)."""
    if workers < 1:
        raise ValueError(f"--workers must be >= 1, got {workers}")
    if workers == 1 or len(jobs) == 1:
        return _collect((_one_thread(fn, (*shared, *job)) for job in jobs), each)
    ctx = mp.get_context("forkserver" if os.name == "posix" else "spawn")
    if os.name == "posix":
        ctx.set_forkserver_preload(PRELOAD)
    with ctx.Pool(min(workers, len(jobs)), initializer=_receive, initargs=(shared,)) as pool:
        return _collect(pool.imap(_in_worker, [(fn, job) for job in jobs], chunksize=1), each)


def _collect(results, each: Callable | None) -> list:
    out = []
    for result in results:
        out.append(result)
        if each is not None:
            each(result)
    return out
