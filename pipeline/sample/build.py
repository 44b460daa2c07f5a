"""`generate()`: render the sample dataset in the 20BN Something-Something-v2 release layout.

Clips are independent (each depends only on the run seed and its index), so they are rendered in a
``spawn`` process pool (in this process when ``workers == 1``) and the listings are assembled in clip order afterwards: the bytes written do
not depend on `workers`. Work is handed out in runs of clips of one task, so each worker builds a
task's environment and GL context (~1 s) once per run rather than once per clip.

Videos are written first and the four JSON listings last (labels.json the very last); listings left
from an earlier run are removed up front, so a folder that has label files is complete.
"""
from __future__ import annotations

import math
import multiprocessing
import os
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import captions
from ..io import write_json
from .files import write_webm
from .plan import HEIGHT, MAX_WIDTH, ClipSpec, family, make_specs, resolve_cameras, resolve_tasks

VIDEO_DIR = "20bn-something-something-v2"
MARKER = ".voltron-sample"      # marks a folder this generator may overwrite
SPLITS = ("train", "validation", "test")


def listing_path(out: Path, name: str) -> Path:
    """OUT/something-something-v2-{train,validation,test,labels}.json"""
    return out / f"something-something-v2-{name}.json"


@dataclass(frozen=True)
class ClipResult:
    index: int
    frames: int
    template: str
    placeholders: list[str]
    attempts: int
    bytes: int


def generate(out: str | os.PathLike, clips: int = 240, seed: int = 0, workers: int = 2,
             tasks=None, cameras=None) -> dict:
    """Write the sample dataset to `out`; return a summary dict (clips per split, per task, per camera, total frames, seconds).

    `tasks` / `cameras`: a set name (`plan.TASK_SETS`, `plan.CAMERA_SETS`), a comma list or a
    sequence of names; None is the `sample` set, whose output is what every earlier run wrote.
    """
    for name, value, low in (("clips", clips, 1), ("workers", workers, 1), ("seed", seed, 0)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
            raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    clips, seed, workers = int(clips), int(seed), int(workers)
    tasks, cameras = resolve_tasks(tasks), resolve_cameras(cameras)    # bad names fail before any write
    start = time.perf_counter()
    out = Path(out)
    if out.is_dir() and any(out.iterdir()) and not (out / MARKER).is_file():
        raise ValueError(f"{out} is not empty and was not written by the sample generator (no {MARKER}); "
                         f"refusing to replace its label files")
    video_dir = out / VIDEO_DIR
    video_dir.mkdir(parents=True, exist_ok=True)
    (out / MARKER).write_text("Written by `python -m pipeline sample`; safe to regenerate.\n")
    for name in (*SPLITS, "labels"):
        listing_path(out, name).unlink(missing_ok=True)

    specs = make_specs(clips, seed, tasks, cameras)
    results = _render_all(specs, video_dir, workers)

    listings: dict[str, list[dict]] = {s: [] for s in SPLITS}
    for spec, res in zip(specs, results):
        item = {"id": spec.id}
        if spec.split != "test":
            item.update(label=captions.fill(res.template, res.placeholders), template=res.template,
                        placeholders=res.placeholders)
        listings[spec.split].append(item)
    for split in ("test", "validation", "train"):
        write_json(listing_path(out, split), listings[split], sort_keys=False, ensure_ascii=False)
    write_json(listing_path(out, "labels"), captions.class_ids(tasks), sort_keys=False, ensure_ascii=False)

    return {
        "out": str(out), "clips": clips, "seed": seed, "workers": workers,
        "splits": {s: len(listings[s]) for s in SPLITS},
        "tasks": dict(Counter(s.task for s in specs)),
        "cameras": dict(Counter(s.camera for s in specs)),
        "templates": dict(sorted(Counter(r.template for r in results).items())),
        "frames": sum(r.frames for r in results),
        "retries": sum(r.attempts - 1 for r in results),
        "megabytes": round(sum(r.bytes for r in results) / 1e6, 2),
        "seconds": round(time.perf_counter() - start, 2),
    }


def _render_all(specs: list[ClipSpec], video_dir: Path, workers: int) -> list[ClipResult]:
    jobs = _task_runs(specs, workers)
    if workers == 1:
        try:
            done = [_render_run(job, video_dir) for job in jobs]
        finally:
            _drop_sim()
    else:
        ctx = multiprocessing.get_context("spawn")   # no GL or MuJoCo state inherited by fork
        with ctx.Pool(min(workers, len(jobs))) as pool:
            done = pool.starmap(_render_run, [(job, video_dir) for job in jobs], chunksize=1)
    by_index = {r.index: r for run in done for r in run}
    return [by_index[s.index] for s in specs]


def _task_runs(specs: list[ClipSpec], workers: int) -> list[list[ClipSpec]]:
    """Clips grouped by task, each task's clips cut into about `workers` runs (longest work first)."""
    runs = []
    for task in dict.fromkeys(s.task for s in specs):     # tasks in plan order
        group = [s for s in specs if s.task == task]
        size = max(1, math.ceil(len(group) / workers))
        runs += [group[i:i + size] for i in range(0, len(group), size)]
    return sorted(runs, key=len, reverse=True)


# One live simulation per process: the task of the run being rendered.
_SIM = None


def _drop_sim() -> None:
    global _SIM
    if _SIM is not None:
        _SIM.close()
        _SIM = None


def _render_run(run: list[ClipSpec], video_dir: Path) -> list[ClipResult]:
    global _SIM
    from .grounded import TableSim
    from .rollout import TaskSim

    grounded = family(run[0].task) == "grounded"    # one tabletop world serves every grounded motion
    if _SIM is None or _SIM.task != ("grounded" if grounded else run[0].task):
        _drop_sim()
        _SIM = TableSim(HEIGHT, MAX_WIDTH) if grounded else TaskSim(run[0].task, HEIGHT, MAX_WIDTH)
    return [_render_clip(_SIM, spec, video_dir) for spec in run]


def _render_clip(sim, spec: ClipSpec, video_dir: Path) -> ClipResult:
    from . import grounded
    from .rollout import record

    physics_ss, caption_ss = spec.seed_sequence().spawn(2)
    if family(spec.task) == "grounded":
        clip = grounded.record(sim, spec.task, spec.camera, spec.width, np.random.default_rng(physics_ss))
        frames, template, placeholders, attempts = clip.frames, clip.template, clip.placeholders, 1
    else:
        rec = record(sim, spec.camera, spec.width, np.random.default_rng(physics_ss))
        template, placeholders = captions.choose(spec.task, rec.direction, np.random.default_rng(caption_ss))
        frames, attempts = rec.frames, rec.attempts
    path = video_dir / f"{spec.id}.webm"
    write_webm(path, frames)
    return ClipResult(spec.index, len(frames), template, placeholders, attempts, path.stat().st_size)
