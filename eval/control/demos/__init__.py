"""Expert demonstrations in R3M's pickle format, from Meta-World v3 scripted experts.

R3M's BC code reads ``<root>/<camera>/<env>.pickle``: a list of path dicts with ``observations``
[T, 39], ``actions`` [T, 4], ``rewards`` [T] and ``images`` [T, H, W, 3] uint8 rendered from that
camera, using the first ``num_demos`` paths. `write_demos` writes exactly that, so the harness runs
R3M's loader path on data we can make offline (R3M's own demos came from a Meta-World v2 fork with
cameras v3 lacks; label results "Meta-World v3 proxy").

Conventions (mjrl's): ``observations[t]`` and ``images[t]`` are the state before ``actions[t]``;
``rewards[t]`` and ``env_infos[k][t]`` come from the step that applied ``actions[t]``. Actions are the
expert's clipped to the action space [-1, 1] (the env clips them anyway, so nothing is lost) and
are what was applied, so replaying them from ``reset_episode(sim, init_state["seed"])`` reproduces
the observations exactly (checked while rendering).

Candidate episode k runs from the reset seeded by ``episode_seed(seed, k)``. Only episodes whose
expert succeeds within the horizon are kept (failures are skipped, so the kept seeds are not
consecutive); a kept demo stops ``TAIL_STEPS`` steps after the first success. Same arguments give
the same bytes: seeded resets, deterministic physics, a fixed pickle protocol, atomic writes.

States are simulated once per episode, then replayed once per camera, so memory holds one camera's
images at a time (25 demos of ~100 steps at 256x256 are ~0.5 GB a camera).
"""
from __future__ import annotations

import os
import pickle
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.io import atomic_output
from pipeline.sample.rollout import TaskSim

from . import unpickle

DEFAULT_TASKS = ("assembly", "bin-picking", "button-press-topdown", "drawer-open", "hammer")  # R3M's five
DEFAULT_CAMERAS = ("corner", "corner4", "topview")   # left, right and top, as R3M's *_cap2 views
RESOLUTION = 256           # R3M renders 256x256, then Resize(256) + CenterCrop(224)
HORIZON = 500              # Meta-World's max_path_length, R3M's Meta-World horizon
TAIL_STEPS = 10
PICKLE_PROTOCOL = 4
INFO_KEYS = ("success", "near_object", "grasp_success", "grasp_reward", "in_place_reward",
             "obj_to_target", "unscaled_reward")
REQUIRED_KEYS = ("observations", "actions", "rewards", "images")


def episode_seed(seed: int, k: int) -> int:
    """Env seed of candidate episode k: independent streams per (seed, k), never seed + k overlaps."""
    return int(np.random.SeedSequence([seed, k]).generate_state(1)[0])


def reset_episode(sim: TaskSim, env_seed: int) -> np.ndarray:
    """Reset `sim` to the layout drawn from `env_seed` (TaskSim re-draws it per reset from env.np_random)."""
    sim.env.seed(env_seed)
    obs, _ = sim.env.reset()
    return obs


@dataclass
class ExpertEpisode:
    """A successful expert rollout without images."""
    init_state: dict
    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    env_infos: dict[str, np.ndarray]


def expert_episode(sim: TaskSim, env_seed: int, horizon: int, tail: int,
                   reset: Callable = reset_episode) -> ExpertEpisode | None:
    """The expert from `reset(sim, env_seed)` until `tail` steps after its first success; None if it
    does not succeed within `horizon`."""
    obs = reset(sim, env_seed)
    data = sim.env.data
    init_state = {"seed": env_seed, "rand_vec": np.array(sim.env._last_rand_vec, dtype=np.float64),
                  "qpos": data.qpos.copy(), "qvel": data.qvel.copy()}
    observations, actions, rewards, infos = [], [], [], []
    stop = None
    with warnings.catch_warnings():   # the experts' "Constant(s) may be too high" is harmless
        warnings.filterwarnings("ignore", message=r"Constant\(s\) may be too high")
        while len(actions) < (horizon if stop is None else stop):
            action = np.clip(sim.policy.get_action(obs), -1.0, 1.0).astype(np.float32)
            observations.append(obs)
            actions.append(action)
            obs, reward, _, _, info = sim.env.step(action)
            rewards.append(float(reward))
            infos.append(info)
            if stop is None and info["success"]:
                stop = min(horizon, len(actions) + tail)
    if stop is None:
        return None
    env_infos = {k: np.array([float(i[k]) for i in infos]) for k in INFO_KEYS}
    return ExpertEpisode(init_state, np.array(observations), np.array(actions), np.array(rewards), env_infos)


def _select(sim: TaskSim, n: int, seed: int, horizon: int, tail: int) -> list[ExpertEpisode]:
    kept, failed, k = [], 0, 0
    while len(kept) < n:
        episode = expert_episode(sim, episode_seed(seed, k), horizon, tail)
        k += 1
        if episode is not None:
            kept.append(episode)
        else:
            failed += 1
            if failed > max(5, n):
                raise RuntimeError(f"{sim.task}: expert failed {failed} of {k} episodes (horizon {horizon})")
    return kept


def _render(sim: TaskSim, episode: ExpertEpisode, camera: str, resolution: int) -> np.ndarray:
    obs = reset_episode(sim, episode.init_state["seed"])
    frames = []
    for t, action in enumerate(episode.actions):
        if not np.array_equal(obs, episode.observations[t]):
            raise RuntimeError(f"{sim.task}: replay of seed {episode.init_state['seed']} diverged at step {t}")
        frames.append(sim.renderer.render(sim.env.data, camera, resolution))
        obs, *_ = sim.env.step(action)
    return np.stack(frames)


def _camera_paths(task: str, n: int, cameras: Sequence[str], seed: int, resolution: int,
                  horizon: int, tail: int) -> Iterator[tuple[str, list[dict]]]:
    if n < 1 or not cameras:
        raise ValueError("need n >= 1 demos and at least one camera")
    sim = TaskSim(task, resolution, resolution)
    try:
        if not 1 <= horizon <= sim.env.max_path_length:
            raise ValueError(f"horizon {horizon} outside 1..{sim.env.max_path_length}")
        episodes = _select(sim, n, seed, horizon, tail)
        for camera in cameras:
            yield camera, [{"observations": e.observations, "actions": e.actions, "rewards": e.rewards,
                            "images": _render(sim, e, camera, resolution), "env_infos": e.env_infos,
                            "init_state": e.init_state, "task": task, "camera": camera}
                           for e in episodes]
    finally:
        sim.close()


def generate_demos(task: str, n: int, cameras: Sequence[str], seed: int, resolution: int = RESOLUTION,
                   horizon: int = HORIZON, tail: int = TAIL_STEPS) -> dict[str, list[dict]]:
    """n successful expert demos of `task`, the same trajectories rendered from each camera."""
    return dict(_camera_paths(task, n, cameras, seed, resolution, horizon, tail))


def write_demos(root: str | os.PathLike, task: str, n: int, cameras: Sequence[str], seed: int,
                resolution: int = RESOLUTION, horizon: int = HORIZON,
                tail: int = TAIL_STEPS) -> dict[str, Path]:
    """`generate_demos` written as ``<root>/<camera>/<task>.pickle``, one camera in memory at a time."""
    written = {}
    for camera, paths in _camera_paths(task, n, cameras, seed, resolution, horizon, tail):
        written[camera] = write_paths(Path(root) / camera / f"{task}.pickle", paths)
    return written


def write_paths(target: Path, paths: list[dict]) -> Path:
    """Demo paths as one pickle at `target`, written atomically (a fixed protocol: the same bytes each time)."""
    with atomic_output(target) as tmp, open(tmp, "wb") as f:
        pickle.dump(paths, f, protocol=PICKLE_PROTOCOL)
    return target


def load_demos(path: str | os.PathLike, n: int | None = None) -> list[dict]:
    """The first n paths of an R3M-format pickle (ours or user-provided; read by `unpickle`, which
    runs no code) or of its `.npz` conversion (`python -m eval convert-demos`), validated.

    Only the returned paths are checked (R3M uses the first ``num_demos``); errors name the file and
    the path index. The four required entries come back as numpy arrays, other keys as they are.
    """
    path = Path(path)
    if path.suffix == ".npz":
        paths = read_npz(path)
    else:
        try:
            with path.open("rb") as f:
                paths = unpickle.safe_load(f)              # never the standard unpickler: a pickle can run code
        except unpickle.ForbiddenGlobal as e:
            raise ValueError(f"{path}: {e}") from None
        except (pickle.UnpicklingError, EOFError, AttributeError, ImportError, ValueError, TypeError) as e:
            raise ValueError(f"{path}: not a readable demo pickle ({type(e).__name__}: {e})") from e
    if not isinstance(paths, (list, tuple)) or not all(isinstance(p, dict) for p in paths):
        raise ValueError(f"{path}: expected a list of path dicts, got {type(paths).__name__}")
    if n is not None and not 1 <= n <= len(paths):
        raise ValueError(f"{path}: asked for {n} demos, the file has {len(paths)}")
    paths = list(paths[:n])
    for i, p in enumerate(paths):
        _check_path(p, f"{path}: path {i}")
        _check_same(p, paths[0], f"{path}: path {i}")
    return paths


NPZ_SEP = "/"


def _flatten(prefix: str, value, out: dict) -> None:
    if isinstance(value, dict):
        for k, v in value.items():
            if NPZ_SEP in str(k):
                raise ValueError(f"{prefix}: key {k!r} holds {NPZ_SEP!r}, which the .npz layout uses")
            _flatten(f"{prefix}{NPZ_SEP}{k}", v, out)
    else:
        a = np.asarray(value)
        if a.dtype == object:
            raise ValueError(f"{prefix}: {type(value).__name__} does not convert to a NumPy array")
        out[prefix] = a


def write_npz(paths: Sequence[dict], out: str | os.PathLike) -> None:
    """Demo paths as one .npz (`path0000/observations`, `path0000/env_infos/success`, ...): arrays only,
    read back without pickle (`np.load(..., allow_pickle=False)`); written atomically."""
    arrays: dict[str, np.ndarray] = {}
    for i, p in enumerate(paths):
        _flatten(f"path{i:04d}", p, arrays)
    with atomic_output(out) as tmp, open(tmp, "wb") as f:
        np.savez(f, **arrays)


def read_npz(path: Path) -> list[dict]:
    paths: dict[int, dict] = {}
    try:
        with np.load(path, allow_pickle=False) as z:
            for key in z.files:
                head, *rest = key.split(NPZ_SEP)
                if not head.startswith("path") or not rest:
                    raise ValueError(f"entry {key!r} is not path<i>/<key>")
                node = paths.setdefault(int(head[4:]), {})
                for part in rest[:-1]:
                    node = node.setdefault(part, {})
                a = z[key]
                node[rest[-1]] = a.item() if a.ndim == 0 else a
    except (OSError, ValueError, EOFError) as e:
        raise ValueError(f"{path}: not a readable demo .npz ({e})") from None
    return [paths[i] for i in sorted(paths)]


def _check_path(p: dict, where: str) -> None:
    missing = [k for k in REQUIRED_KEYS if k not in p]
    if missing:
        raise ValueError(f"{where}: missing key(s) {missing}")
    for key, ndim in (("observations", 2), ("actions", 2), ("rewards", 1)):
        a = p[key] = np.asarray(p[key])
        if a.ndim != ndim or not np.issubdtype(a.dtype, np.number) or a.dtype == np.bool_:
            raise ValueError(f"{where}: {key} must be a {ndim}-D numeric array, got {a.dtype} {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"{where}: {key} has non-finite values")
    images = p["images"] = np.asarray(p["images"])
    if images.dtype != np.uint8 or images.ndim != 4 or images.shape[-1] != 3:
        raise ValueError(f"{where}: images must be uint8 [T, H, W, 3], got {images.dtype} {images.shape}")
    lengths = {k: len(p[k]) for k in REQUIRED_KEYS}
    if len(set(lengths.values())) != 1 or lengths["images"] == 0:
        raise ValueError(f"{where}: lengths differ or are zero: {lengths}")


def _check_same(p: dict, first: dict, where: str) -> None:
    for key in ("observations", "actions", "images"):
        if p[key].shape[1:] != first[key].shape[1:]:
            raise ValueError(f"{where}: {key} shape {p[key].shape[1:]} per step differs from path 0's "
                             f"{first[key].shape[1:]}")


def verify_experts(tasks: Sequence[str] = DEFAULT_TASKS, episodes: int = 10, seed: int = 0,
                   horizon: int = HORIZON) -> dict[str, float]:
    """Fraction of the first `episodes` candidate resets on which each task's expert succeeds."""
    rates = {}
    for task in tasks:
        sim = TaskSim(task, 8, 8)   # the renderer is unused here; TaskSim always makes one
        try:
            wins = sum(expert_episode(sim, episode_seed(seed, k), horizon, 0) is not None
                       for k in range(episodes))
        finally:
            sim.close()
        rates[task] = wins / episodes
    return rates
