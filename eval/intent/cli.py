"""python -m eval intent --model NAME_OR_PATH [--model ...] [options]

Zero-shot intent scoring. `--model` (repeatable, or a comma list) is a checkpoint that has a
vision-language score (V-Gen, R-R3M: a name in the model cache or a folder such as
runs/v-gen/export), `oracle` (ground-truth progress), `random` (noise), `time` (the frame index for
every utterance: progress without the instruction) or `random-<preset>` (an untrained tiny network,
e.g. random-v-gen). By default it scores held-out Meta-World expert episodes of the shared-scene
tasks (eval/imitate/scenes.py: each pair starts from one state), the true instruction against its
same-scene partner's, and reports per scorer, over episodes with 95% intervals: the Spearman
correlation of the true utterance's score with progress, its contrast (the same for the true score
minus the distractors' mean) and how often the true utterance ends strictly on top. `--videos DIR`
scores a folder of real videos instead (<name>.mp4|.webm + <name>.txt, one utterance a line, the
true one first): curves and end-of-video wins only; a damaged or truncated video is an error.
Writes <out>/metrics.json, <out>/items.json, <out>/details.json and <out>/plots/scores-<scorer>.png.
`--profile sample` is the small setting for a CPU (about a minute); options given override it.
"""
from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from time import perf_counter

import torch

from eval.images import DataError
from eval.imitate.scenes import SCENES


@dataclass
class IntentConfig:
    tasks: tuple[str, ...] = tuple(t for pair in SCENES.values() for t in pair)   # the shared-scene tasks
    episodes: int = 10            # per task: 50 held-out episodes, as R3M's evaluation
    seed: int = 0
    resolution: int = 224
    stride: int = 5               # every 5th env step: 16 frames a second
    camera: str = "corner"
    utterances: str = "heldout"
    video_frames: int = 32
    plots: int = 6


PROFILES = {"paper": {}, "sample": {"episodes": 8, "resolution": 128, "stride": 4}}


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m eval intent", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", action="append", required=True,
                    help="scorer, repeatable or a comma list: a V-Gen / R-R3M checkpoint, oracle, random, time "
                         "or random-<preset>")
    ap.add_argument("--tasks", type=lambda s: tuple(t for t in s.split(",") if t), help="comma list")
    ap.add_argument("--episodes", type=int, help="per task")
    ap.add_argument("--seed", type=int, help="seed of the episodes and the random scorers (default 0)")
    ap.add_argument("--resolution", type=int, help="rendered frame size (videos: short side)")
    ap.add_argument("--stride", type=int, help="env steps between frames")
    ap.add_argument("--camera", help="Meta-World camera (default corner)")
    ap.add_argument("--utterances", choices=("heldout", "caption"),
                    help="candidates: held-out imitation instructions or Sth-Sth-style captions (default heldout)")
    ap.add_argument("--video-frames", type=int, help="frames taken from each video")
    ap.add_argument("--plots", type=int, help="episodes in the figures")
    ap.add_argument("--videos", type=Path, help="score this folder of real videos instead")
    ap.add_argument("--profile", choices=tuple(PROFILES), default="paper",
                    help="paper: the full setting; sample: about a minute on a CPU (default %(default)s)")
    ap.add_argument("--out", type=Path, help="default results/eval/intent/<models>")
    ap.add_argument("--cache", type=Path, help="episode cache (default $VOLTRON_EVAL_CACHE or "
                                               "~/.cache/voltron-repro/eval)")
    ap.add_argument("--device", default="cpu", help="torch device the scorers run on (default %(default)s)")
    ap.add_argument("--threads", type=int, help="torch threads (default: torch's own)")
    return ap


def main(argv: list[str]) -> int:
    a = _parser().parse_args(argv)
    if a.threads:
        torch.set_num_threads(a.threads)
    cfg = replace(IntentConfig(), **PROFILES[a.profile])
    cfg = replace(cfg, **{f.name: getattr(a, f.name) for f in fields(IntentConfig) if getattr(a, f.name) is not None})
    names = [m for arg in a.model for m in arg.split(",") if m]
    if a.videos and "oracle" in names:
        print("error: the oracle needs ground-truth progress; real videos have none", file=sys.stderr)
        return 2
    from .episodes import load_episodes
    from .scorers import load_scorer
    from .task import evaluate, write_results
    from .videos import load_videos
    start = perf_counter()
    try:
        scorers = [load_scorer(m, cfg.seed, a.device) for m in names]
        if a.videos:
            episodes = load_videos(a.videos, cfg.video_frames, cfg.resolution)
        else:
            episodes = load_episodes(cfg.tasks, cfg.episodes, cfg.seed, cfg.resolution, cfg.stride, cfg.camera,
                                     cfg.utterances, cache=a.cache)
    except (DataError, ValueError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    loaded = perf_counter() - start
    out = a.out or Path("results/eval/intent") / "+".join(s.name for s in scorers)
    result = evaluate(scorers, episodes, out / "plots", cfg.plots)
    result.update(task="intent", profile=a.profile, source=str(a.videos) if a.videos else "episodes",
                  models_given=names, config=asdict(cfg),
                  seconds={"load": round(loaded, 3), "total": round(perf_counter() - start, 3)})
    print(json.dumps(write_results(out, result), sort_keys=True))
    return 0
