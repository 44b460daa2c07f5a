"""Held-out rendered episodes for intent scoring: Meta-World v3 experts, every `stride`-th state rendered.

An episode is frame 0 (the state right after reset) and then the state after every `stride`-th env
step, ending on the last state; each frame carries Meta-World's info for that state (frame 0's from
``env.evaluate_state``, the rest from the step that led there), so progress is that of what is seen.
Tasks come in shared scenes (`eval.imitate.scenes`: drawer-open / drawer-close from one half-open
drawer, ...), and every episode starts from its scene's shared state (`reset_shared`), so for one env
seed the first frames of a scene's tasks are bit-identical: only what happens next says which task
it is. Layouts come from a seed stream of their own (``INTENT_STREAM``), disjoint from the control
demos' ``episode_seed(seed, k)`` and the pretraining clips'; runs stop ``tail`` steps after the
first success, and failed expert runs are skipped (so episode k of two partners shares its env seed
unless an expert failed before it; the scenes' experts did not fail in 20 of 20 seeds).

Utterances: one per task of the episode's scene, in the scene's order, so the true one competes with
its same-scene partners' ("open the drawer" vs "close the drawer"), which name the same objects and
fit the same first frame. Other scenes' utterances are left out: the first frame already rules them
out, so beating them measures scene recognition, not intent. ``"heldout"`` takes the imitation
tasks' held-out instructions (never seen in training), ``"caption"`` the Sth-Sth-style captions of
the pretraining sample; episode k uses the k-th of each list (cycling). Rendered episodes are
cached as one ``.npz`` per task, keyed by every parameter that changes them, written atomically;
the same parameters give the same arrays.
"""
from __future__ import annotations

import hashlib
import json
import os
import warnings
from dataclasses import dataclass
from importlib.metadata import version
from pathlib import Path

import numpy as np

from eval.control.demos import HORIZON, INFO_KEYS
from eval.features import cache_root
from eval.imitate.scenes import SCENES, reset_shared, scene_of
from pipeline.io import atomic_output

from .metrics import task_progress

INTENT_STREAM = 0x1A7E27    # SeedSequence tag leading every intent seed: [INTENT_STREAM, seed, k]
TAIL_STEPS = 10
FORMAT = 2                  # bump when the cached arrays would change (2: shared-scene starts)


@dataclass
class Episode:
    """A video to score: frames, candidate utterances and, for rendered episodes, ground truth."""
    name: str
    frames: np.ndarray                 # [T, 3, H, W] uint8; frame 0 is the initial state
    utterances: list[str]              # utterances[true_index] describes the video
    true_index: int = 0
    index: int = 0                     # k-th episode of its task (plots take one per task first)
    task: str | None = None
    infos: list[dict] | None = None    # Meta-World info per frame; None for real videos
    steps: np.ndarray | None = None    # env step of each frame
    env_seed: int | None = None

    @property
    def progress(self) -> np.ndarray | None:
        return None if self.infos is None else task_progress(self.infos)


def intent_seed(seed: int, k: int) -> int:
    """Env seed of candidate episode k, from the intent stream only."""
    return int(np.random.SeedSequence([INTENT_STREAM, seed, k]).generate_state(1)[0])


def utterance_pool(tasks: tuple[str, ...], source: str = "heldout") -> dict[str, tuple[str, ...]]:
    """Each task's candidate utterances from `source` ("heldout" instructions or "caption")."""
    if source == "heldout":
        from eval.imitate.tasks import INSTRUCTIONS_DIR, load_instructions
        missing = [t for t in tasks if not (INSTRUCTIONS_DIR / f"{t}.json").is_file()]
        if missing:
            raise ValueError(f"no instructions for {missing} in {INSTRUCTIONS_DIR}; use utterances='caption'")
        return {t: ins.heldout for t, ins in load_instructions(tuple(tasks)).items()}
    if source == "caption":
        from pipeline.sample.captions import CAPTIONS, fill
        missing = [t for t in tasks if t not in CAPTIONS]
        if missing:
            raise ValueError(f"no captions for {missing} (pipeline/sample/captions.py); use utterances='heldout'")
        return {t: tuple(fill(v["template"], p) for v in CAPTIONS[t] if "when" not in v
                         for p in v["placeholders"]) for t in tasks}
    raise ValueError(f"utterances must be 'heldout' or 'caption', got {source!r}")


def load_episodes(tasks: tuple[str, ...], n: int, seed: int = 0, resolution: int = 224, stride: int = 5,
                  camera: str = "corner", utterances: str = "heldout", horizon: int = HORIZON,
                  tail: int = TAIL_STEPS, cache: str | os.PathLike | None = None) -> list[Episode]:
    """n episodes of each task (task-major order), rendered or read from the cache."""
    tasks = tuple(tasks)
    if not tasks or len(set(tasks)) < len(tasks):
        raise ValueError(f"tasks: need distinct task names, got {tasks}")
    if n < 1 or stride < 1:
        raise ValueError(f"need n >= 1 episodes and stride >= 1, got n={n}, stride={stride}")
    candidates = {task: SCENES[scene_of(task)] for task in tasks}
    pool = utterance_pool(tuple(dict.fromkeys(t for c in candidates.values() for t in c)), utterances)
    out = []
    for task in tasks:
        params = dict(format=FORMAT, task=task, n=n, seed=seed, resolution=resolution, stride=stride,
                      camera=camera, horizon=horizon, tail=tail, metaworld=version("metaworld"),
                      mujoco=version("mujoco"))
        key = hashlib.sha256(json.dumps(params, sort_keys=True).encode()).hexdigest()[:16]
        path = cache_root(cache) / "intent" / f"{task}-{key}.npz"
        if not path.is_file():
            _write(path, _render_task(task, n, seed, resolution, stride, camera, horizon, tail))
        for k, (frames, steps, infos, env_seed) in enumerate(_read(path)):
            said = [pool[t][k % len(pool[t])] for t in candidates[task]]
            out.append(Episode(f"{task}-{k}", frames, said, candidates[task].index(task), k, task, infos,
                               steps, env_seed))
    return out


def _render_task(task, n, seed, resolution, stride, camera, horizon, tail) -> list[tuple]:
    from pipeline.sample.rollout import TaskSim
    sim = TaskSim(task, resolution, resolution)
    try:
        kept, k = [], 0
        while len(kept) < n:
            got = _rollout(sim, intent_seed(seed, k), resolution, stride, camera, horizon, tail)
            k += 1
            if got is not None:
                kept.append(got)
            elif k - len(kept) > max(5, n):
                raise RuntimeError(f"{task}: expert failed {k - len(kept)} of {k} episodes (horizon {horizon})")
        return kept
    finally:
        sim.close()


def _rollout(sim, env_seed: int, resolution: int, stride: int, camera: str, horizon: int, tail: int):
    obs = reset_shared(sim, env_seed)
    _, info = sim.env.evaluate_state(obs, np.zeros(4, dtype=np.float32))
    frames, steps, infos = [], [], []

    def keep(step: int, info: dict) -> None:
        frames.append(sim.renderer.render(sim.env.data, camera, resolution).transpose(2, 0, 1))
        steps.append(step)
        infos.append({k: float(info[k]) for k in INFO_KEYS})

    keep(0, info)
    step, stop = 0, None
    with warnings.catch_warnings():   # the experts' "Constant(s) may be too high" is harmless
        warnings.filterwarnings("ignore", message=r"Constant\(s\) may be too high")
        while step < (horizon if stop is None else stop):
            obs, _, _, _, info = sim.env.step(np.clip(sim.policy.get_action(obs), -1.0, 1.0).astype(np.float32))
            step += 1
            if stop is None and info["success"]:
                stop = min(horizon, step + tail)
            if step % stride == 0 or step == (horizon if stop is None else stop):
                keep(step, info)
    if stop is None:
        return None
    return np.stack(frames), np.array(steps), infos, env_seed


def _write(path: Path, episodes: list[tuple]) -> None:
    arrays = {"frames": np.concatenate([e[0] for e in episodes]),
              "steps": np.concatenate([e[1] for e in episodes]),
              "lengths": np.array([len(e[1]) for e in episodes]),
              "env_seeds": np.array([e[3] for e in episodes], dtype=np.int64)}
    for key in INFO_KEYS:
        arrays[f"info_{key}"] = np.array([i[key] for e in episodes for i in e[2]])
    with atomic_output(path) as tmp, open(tmp, "wb") as f:
        np.savez_compressed(f, **arrays)


def _read(path: Path) -> list[tuple]:
    with np.load(path) as z:
        a = {k: z[k] for k in z.files}
    bounds = np.cumsum(a["lengths"])
    out = []
    for (lo, hi), env_seed in zip(zip(np.r_[0, bounds[:-1]], bounds), a["env_seeds"]):
        infos = [{k: float(a[f"info_{k}"][t]) for k in INFO_KEYS} for t in range(lo, hi)]
        out.append((a["frames"][lo:hi], a["steps"][lo:hi], infos, int(env_seed)))
    return out
