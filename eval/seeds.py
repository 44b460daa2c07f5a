"""Head seeds over worker processes.

Each seed's head trains on one thread, in a worker process when `workers` > 1 or in this process
otherwise, so the bytes of every result are the same for any worker count. On two cores two
single-threaded seeds at once do ~1.3x the work of one seed on two threads (the heads' small
convolutions and norms do not scale across threads).
"""
from __future__ import annotations

import multiprocessing as mp
import os
from collections.abc import Callable, Sequence

import torch


def _one_thread(job: tuple[Callable, tuple]):
    fn, args = job
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return fn(*args)
    finally:
        torch.set_num_threads(threads)


def map_seeds(fn: Callable, jobs: Sequence[tuple], workers: int = 1) -> list:
    """[fn(*job) for job in jobs], each on one thread, over `workers` processes (in order)."""
    if workers < 1:
        raise ValueError(f"--workers must be >= 1, got {workers}")
    calls = [(fn, job) for job in jobs]
    if workers == 1 or len(calls) == 1:
        return [_one_thread(c) for c in calls]
    ctx = mp.get_context("forkserver" if os.name == "posix" else "spawn")
    if os.name == "posix":
        ctx.set_forkserver_preload(["torch", "eval.grasp.task", "eval.refer.task"])
    with ctx.Pool(min(workers, len(calls))) as pool:
        return pool.map(_one_thread, calls, chunksize=1)
