"""What each sample clip will be (task, camera, id, split, seed), decided up front from (clips, seed).

Everything random in the dataset comes from `numpy.random.SeedSequence` streams keyed by the run seed
and, per clip, by the clip index, so a clip's content depends only on (seed, index): never on how
many workers render it or in which order.

A run renders one task set and one camera set (`resolve_tasks`, `resolve_cameras`): by default the
`sample` sets, which every earlier run used; `claims` is a larger set whose tasks and cameras no
evaluation uses, so pretraining on it measures transfer to unseen scenes and viewpoints.
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from ..render import ORBIT_CAMERAS
from . import grounded
from .captions import CAPTIONS

#: Meta-World v3 tasks, each driven by its scripted expert policy (order = round-robin order).
TASKS: tuple[str, ...] = (
    "drawer-open", "drawer-close", "door-open", "window-open", "button-press-topdown", "faucet-open",
    "dial-turn", "push", "pick-place", "coffee-push", "basketball", "handle-press",
)

#: Meta-World camera -> rendered width. Height is always 240 as in Sth-Sth-v2; widths vary like the
#: real release's, including its odd 427 (VP9 stores the chroma planes rounded up).
CAMERAS: dict[str, int] = {"corner": 427, "corner3": 320, "corner4": 360}
HEIGHT = 240

#: Every camera a run may name, with its width (one per camera, so a camera looks the same in every
#: set): Meta-World's fixed cameras and the orbit views of `render.ORBIT_CAMERAS`. Not behindGripper
#: and gripperPOV: they ride on the hand, which hides the object being handled and makes "from left
#: to right" captions ill-defined. corner* are mounted rolled by 180 degrees and topview is not
#: (`render.ROLLED_CAMERAS`); the orbit views are upright free cameras.
CAMERA_WIDTHS: dict[str, int] = {**CAMERAS, "corner2": 427, "topview": 320,
                                 "orbit-0": 427, "orbit-225": 360, "orbit-270": 427, "orbit-315": 320,
                                 **{c: grounded.WIDTH for c in grounded.CAMERAS}}
MAX_WIDTH = max(CAMERA_WIDTHS.values())     # every renderer's buffer width, whatever the cameras

#: Meta-World v3 tasks that no evaluation uses (eval/control, eval/imitate, eval/intent), nor any
#: task of the same scene family: drawer-*, faucet-*, button-press*, coffee-* (coffee-button and
#: coffee-push are evaluated), assembly/disassemble, bin-picking, hammer. Each expert succeeds within
#: rollout.MAX_SUCCESS_STEPS on >= 87% of seeded resets. Left out: push-back (75%: about one clip in a
#: thousand would fail all rollout.MAX_ATTEMPTS resets and stop the run), reach and reach-wall (they
#: move no object, so no Sth-Sth caption fits).
CLAIMS_TASKS: tuple[str, ...] = (
    "basketball", "box-close", "dial-turn", "door-close", "door-lock", "door-open", "door-unlock",
    "hand-insert", "handle-press", "handle-press-side", "handle-pull", "handle-pull-side", "lever-pull",
    "peg-insert-side", "peg-unplug-side", "pick-out-of-hole", "pick-place", "pick-place-wall",
    "plate-slide", "plate-slide-back", "plate-slide-back-side", "plate-slide-side", "push", "push-wall",
    "shelf-place", "soccer", "stick-pull", "stick-push", "sweep", "sweep-into", "window-close",
    "window-open",
)

#: The grounded tabletop motions (`grounded.MOTIONS`): tasks of their own scene and cameras, captioned
#: per clip with the objects' attributes and where the moved one went.
GROUNDED_TASKS: tuple[str, ...] = tuple(grounded.MOTIONS)

#: Named sets for ``--tasks`` / ``--cameras``. `claims` cameras: none is a view an evaluation renders
#: (they use corner, corner4 and topview), and there are more of them than in `sample`. corner3 looks
#: down from high on the right; the four orbit views look from the robot's left and from in front of
#: the table (`render.ORBIT_CAMERAS`), at least 45 degrees of azimuth from every evaluation camera.
#: corner2 is not in it: no evaluation names it, but it looks along corner4's axis from 0.73 m further
#: back, the same view.
#: `grounded` are the tabletop motions and their cameras. Sets combine (``--tasks claims,grounded``);
#: each scene family (Meta-World, grounded tabletop) then gets an equal share of the clips, each from
#: the named cameras of its own family (`plan_clips`).
TASK_SETS: dict[str, tuple[str, ...]] = {"sample": TASKS, "claims": CLAIMS_TASKS, "grounded": GROUNDED_TASKS}
CAMERA_SETS: dict[str, dict[str, int]] = {
    "sample": CAMERAS,
    "claims": {c: CAMERA_WIDTHS[c] for c in ("corner3", *ORBIT_CAMERAS)},
    "grounded": {c: CAMERA_WIDTHS[c] for c in grounded.CAMERAS},
}


def family(name: str) -> str:
    """The scene family of a task or camera: "grounded" (tabletop) or "metaworld"."""
    return "grounded" if name in grounded.MOTIONS or name in grounded.CAMERAS else "metaworld"

#: Real Sth-Sth-v2 ids run from 1 to 220847; sample ids are drawn from the same range.
ID_RANGE = 220847
SPLIT_FRACTIONS = {"validation": 0.1, "test": 0.1}   # the rest is train

# SeedSequence stream tags: [seed, tag] for run-level draws, [seed, CLIP, index] for one clip.
_IDS, _SPLITS, CLIP = 1, 2, 3


@dataclass(frozen=True)
class ClipSpec:
    index: int          # position in the run (clip order of every listing)
    task: str
    camera: str
    width: int
    id: str             # video is <id>.webm
    split: str          # train / validation / test
    seed: int           # run seed; with `index` it keys the clip's own random streams

    def seed_sequence(self) -> np.random.SeedSequence:
        return np.random.SeedSequence([self.seed, CLIP, self.index])


def _names(kind: str, spec, sets: dict, known) -> list[str]:
    """A comma list / sequence of set names and known names, as a list of distinct names."""
    words = [n.strip() for n in spec.split(",") if n.strip()] if isinstance(spec, str) else list(spec)
    names = [n for w in words for n in (sets[w] if w in sets else (w,))]
    if not names:
        raise ValueError(f"no {kind} named in {spec!r}")
    for i, name in enumerate(names):
        if name not in known:
            raise ValueError(f"unknown {kind} {name!r}: not a {kind} set ({', '.join(sets)}) "
                             f"nor one of the {len(known)} {kind}s known to pipeline/sample")
        if name in names[:i]:
            raise ValueError(f"{kind} {name!r} is named twice")
    return names


def resolve_tasks(tasks=None) -> tuple[str, ...]:
    """None (the `sample` set), a set name, a comma list or a sequence of tasks -> the tasks, in order.

    Any task with captions may be named (every one has a scripted expert; tests check it).
    """
    return TASKS if tasks is None else tuple(_names("task", tasks, TASK_SETS, {*CAPTIONS, *GROUNDED_TASKS}))


def resolve_cameras(cameras=None) -> dict[str, int]:
    """None (the `sample` set), a set name, a comma list or a sequence of cameras -> camera: width."""
    if cameras is None:
        return CAMERAS
    return {c: CAMERA_WIDTHS[c] for c in _names("camera", cameras, CAMERA_SETS, CAMERA_WIDTHS)}


def plan_clips(clips: int, tasks=None, cameras=None) -> list[tuple[str, str]]:
    """(task, camera) of clips 0..clips-1: tasks round-robin, cameras rotating so each task gets each camera.

    Within one scene family, its clip j is task j mod T with camera (j mod T + j // T) mod C: each round
    of T clips covers every task and shifts every task to the next camera, so it is seen from every
    camera about equally often (7/7/6 of 20 at the default 240). Where C divides T (3 and the sample
    set's 12) this equals (j + j // T) mod C, the plan of earlier runs, which elsewhere can pin a task
    to one camera. With F families named, clip i is clip i // F of family i mod F (families in the
    order their first task is named); one family is the plan of earlier runs.
    """
    tasks, cams = resolve_tasks(tasks), list(resolve_cameras(cameras))
    groups: dict[str, list[str]] = {}
    for t in tasks:
        groups.setdefault(family(t), []).append(t)
    unused = [c for c in cams if family(c) not in groups]
    if unused:
        raise ValueError(f"camera {unused[0]!r} films no named task (it is a {family(unused[0])} camera)")
    plans = []
    for fam, ts in groups.items():
        cs = [c for c in cams if family(c) == fam]
        if not cs:
            raise ValueError(f"task {ts[0]!r} has no camera of its scene family ({fam}) among the cameras named")
        plans.append((ts, cs))
    out = []
    for i in range(clips):
        ts, cs = plans[i % len(plans)]
        j, n = i // len(plans), len(ts)
        out.append((ts[j % n], cs[(j % n + j // n) % len(cs)]))
    return out


def draw_ids(clips: int, seed: int) -> list[str]:
    """Unique random integer ids (as strings), like the real release's."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, _IDS]))
    high = max(ID_RANGE, 10 * clips)
    return [str(int(v) + 1) for v in rng.choice(high, size=clips, replace=False)]


def draw_splits(clips: int, seed: int) -> list[str]:
    """~80/10/10 train/validation/test over a seeded permutation; from 3 clips on every split is non-empty."""
    n_val = max(1, round(clips * SPLIT_FRACTIONS["validation"])) if clips >= 2 else 0
    n_test = max(1, round(clips * SPLIT_FRACTIONS["test"])) if clips >= 3 else 0
    order = np.random.default_rng(np.random.SeedSequence([seed, _SPLITS])).permutation(clips)
    splits = ["train"] * clips
    for rank, i in enumerate(order.tolist()):
        if rank < n_val:
            splits[i] = "validation"
        elif rank < n_val + n_test:
            splits[i] = "test"
    return splits


def make_specs(clips: int, seed: int, tasks=None, cameras=None) -> list[ClipSpec]:
    """The full plan of a run, in clip order."""
    ids, splits = draw_ids(clips, seed), draw_splits(clips, seed)
    widths = resolve_cameras(cameras)
    return [ClipSpec(i, task, cam, widths[cam], ids[i], splits[i], seed)
            for i, (task, cam) in enumerate(plan_clips(clips, tasks, cameras))]


def coverage(clips: int, tasks=None, cameras=None) -> dict[str, Counter]:
    """How many clips of each task and camera a run of `clips` has (no rendering)."""
    plan = plan_clips(clips, tasks, cameras)
    return {"tasks": Counter(t for t, _ in plan), "cameras": Counter(c for _, c in plan)}


assert all(set(s) <= {*CAPTIONS, *GROUNDED_TASKS} for s in TASK_SETS.values()), "every task needs captions"
assert all(set(s) <= set(CAMERA_WIDTHS) for s in CAMERA_SETS.values())
assert set(ORBIT_CAMERAS) <= set(CAMERA_WIDTHS), "every orbit camera needs a width"
