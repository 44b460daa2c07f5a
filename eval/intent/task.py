"""Zero-shot intent scoring of episodes by several scorers: curves, three numbers, one figure each.

Per episode and scorer: the [T, U] score curves and (see metrics.py) `spearman` of the true
utterance with progress, `contrast` (true minus the mean of the distractors, with progress) and
`win_rate` (1 if the true utterance ends strictly on top, else 0). The distractors are every
candidate but the true one (episodes.py: the same-scene partners' instructions). spearman and
contrast need progress, so real videos get only win_rate; an episode with constant progress has
neither (NaN) and is not counted.

Per scorer each number is summarised over episodes as {"mean", "ci95", "n"}: the mean over episodes
with a percentile bootstrap interval resampling episodes (`eval.stats.summarize_values`, one "seed"),
n the episodes it counted. `python -m eval intent` writes metrics.json = {scorer: {metric: summary}},
items.json = {scorer: {"groups": episode names, "metrics": {metric: {"values": [[per episode]]}}}}
(None where undefined) for paired comparisons between scorers over the same episodes, and
details.json with everything; seconds go to timings.json.

`python -m eval intent --model A,B,...`: each scorer a checkpoint with a vision-language score (V-Gen,
R-R3M), `oracle` (ground-truth progress), `random` (noise), `time` (the frame index for every
utterance: progress without the instruction) or `random-<preset>` (an untrained tiny network). It
scores held-out Meta-World expert episodes of the shared-scene tasks (eval/imitate/scenes.py), the true
instruction against its same-scene partner's; `--videos DIR` scores real videos instead
(<name>.mp4|.webm + <name>.txt, one utterance a line, the true one first: win_rate only). Figures go
to <out>/plots/scores-<scorer>.png.
"""
from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from time import perf_counter
from typing import Literal

import numpy as np

from .. import stats
from ..command import Command, UsageError
from ..driver import RunOptions, begin, finish
from ..imitate.scenes import SCENES
from .episodes import Episode
from .metrics import contrast, spearman, true_utterance_win_rate
from .plots import Panel, plot_score_curves

METRICS = ("spearman", "win_rate", "contrast")


@dataclass
class IntentConfig:
    tasks: tuple[str, ...] = tuple(t for pair in SCENES.values() for t in pair)   # the shared-scene tasks
    episodes: int = 10            # held-out episodes per task (R3M's evaluation: 50)
    seed: int = 0                 # seed of the episodes and the random scorers
    resolution: int = 224         # rendered frame size (videos: short side)
    stride: int = 5               # env steps between frames: every 5th is 16 frames a second
    camera: str = "corner"        # Meta-World camera
    utterances: Literal["heldout", "caption"] = "heldout"   # candidates: held-out imitation instructions or Sth-Sth-style captions
    video_frames: int = 32        # frames taken from each real video
    plots: int = 6                # episodes in the figures


@dataclass(kw_only=True)
class IntentOptions(RunOptions):
    videos: Path | None = None    # score this folder of real videos instead of the expert episodes
    device: str = "cpu"           # torch device the scorers run on


INTERVAL = (f"percentile bootstrap ({stats.REPLICATES} replicates) over episodes "
            "(eval.stats.summarize_values); n = episodes counted")


def evaluate(scorers: Sequence, episodes: Sequence[Episode], plots: Path | None = None,
             plot_count: int = 6) -> dict:
    """Score every episode with every scorer; figures for `plot_count` episodes (one per task first)."""
    labels = _labels([s.name for s in scorers])
    result = {"episodes": [_describe(ep) for ep in episodes], "interval": INTERVAL, "models": {}}
    curves_by = {}
    for label, scorer in zip(labels, scorers):
        start = perf_counter()
        curves = []
        for ep in episodes:
            c = scorer.score(ep.frames, ep.utterances, None if ep.infos is None else (ep.infos, ep.true_index))
            if not np.isfinite(c).all():
                raise ValueError(f"{label} gave non-finite scores on {ep.name}")
            curves.append(c)
        rows = [_row(ep, c) for ep, c in zip(episodes, curves)]
        ranked = [1 / len(ep.utterances) for ep in episodes if len(ep.utterances) >= 2]
        result["models"][label] = {
            "unit": scorer.unit, "metrics": _summary(rows), "per_task": _per_task(rows, episodes),
            "chance_win_rate": float(np.mean(ranked)) if ranked else None,
            "seconds": round(perf_counter() - start, 3), "episodes": rows}
        curves_by[label] = (scorer.unit, curves)
    if plots is not None and episodes and plot_count > 0:
        result["plots"] = [str(p) for p in figures(plots, episodes, curves_by, plot_count)]
    return result


def _labels(names: list[str]) -> list[str]:
    return [n if names.count(n) == 1 else f"{n}#{names[:i].count(n)}" for i, n in enumerate(names)]


def _num(x: float) -> float | None:
    return None if math.isnan(x) else float(x)


def _describe(ep: Episode) -> dict:
    progress = ep.progress
    return {"name": ep.name, "task": ep.task, "env_seed": ep.env_seed, "utterances": ep.utterances,
            "true_index": ep.true_index, "frames": len(ep.frames),
            "steps": None if ep.steps is None else ep.steps.tolist(),
            "progress": None if progress is None else progress.tolist()}


def _row(ep: Episode, curves: np.ndarray) -> dict:
    """One episode's curves and numbers; None where a number is undefined for it."""
    t, ranked = ep.true_index, len(ep.utterances) >= 2
    progress = ep.progress
    row = {"name": ep.name, "curves": curves.T.tolist(), "final_scores": curves[-1].tolist(),
           "utterances": len(ep.utterances), "spearman": None, "contrast": None,
           "win_rate": true_utterance_win_rate(curves[-1:], [t]) if ranked else None}
    if progress is not None:
        row["spearman"] = _num(spearman(curves[:, t], progress))
        if ranked:
            row["contrast"] = _num(contrast(curves, t, [j for j in range(len(ep.utterances)) if j != t], progress))
    return row


def _summarize(values: list[float | None]) -> dict:
    v = np.array([[np.nan if x is None else x for x in values]], dtype=np.float64)
    return {**stats.summarize_values(v), "n": int(np.isfinite(v).sum())}   # n: episodes, not seeds


def _summary(rows: list[dict]) -> dict:
    return {m: _summarize([r[m] for r in rows]) for m in METRICS}


def _per_task(rows: list[dict], episodes: Sequence[Episode]) -> dict:
    tasks = dict.fromkeys(ep.task for ep in episodes if ep.task is not None)
    return {t: _summary([r for r, ep in zip(rows, episodes) if ep.task == t]) for t in tasks}


def figures(folder: Path, episodes: Sequence[Episode], curves_by: dict[str, tuple[str, list[np.ndarray]]],
            count: int) -> list[Path]:
    """``scores-<scorer>.png`` per scorer: its raw curves on its own unit, one panel per episode."""
    chosen = sorted(range(len(episodes)), key=lambda i: (episodes[i].index, i))[:count]
    paths = []
    for label, (unit, curves) in curves_by.items():
        panels = [Panel(f"{label}: {episodes[i].name}",
                        [(_short(u, 48), curves[i][:, j]) for j, u in enumerate(episodes[i].utterances)],
                        episodes[i].true_index, episodes[i].progress) for i in chosen]
        safe = re.sub(r"[^\w.-]+", "_", label)
        paths.append(plot_score_curves(folder / f"scores-{safe}.png", panels, unit))
    return paths


def _short(text: str, n: int) -> str:
    return text if len(text) <= n else text[:n - 3] + "..."


def outputs(result: dict) -> tuple[dict, dict]:
    """metrics.json and items.json (module docstring) of an `evaluate` result."""
    models = result["models"]
    metrics = {label: m["metrics"] for label, m in models.items()}
    items = {label: {"groups": [r["name"] for r in m["episodes"]],
                     "metrics": {k: {"values": [[r[k] for r in m["episodes"]]]} for k in METRICS}}
             for label, m in models.items()}
    return metrics, items


def main(opts: IntentOptions, cfg: IntentConfig) -> int:
    """`python -m eval intent`: results under `--out` (default results/eval/intent/<scorers>)."""
    from .episodes import load_episodes
    from .scorers import load_scorer
    from .videos import load_videos
    begin(opts)
    names = [m for m in opts.model.split(",") if m]
    if opts.videos and "oracle" in names:
        raise UsageError("the oracle needs ground-truth progress; real videos have none")
    start = perf_counter()
    try:
        scorers = [load_scorer(m, cfg.seed, opts.device) for m in names]
        if opts.videos:
            episodes = load_videos(opts.videos, cfg.video_frames, cfg.resolution)
        else:
            episodes = load_episodes(cfg.tasks, cfg.episodes, cfg.seed, cfg.resolution, cfg.stride, cfg.camera,
                                     cfg.utterances, cache=opts.cache)
    except (ValueError, FileNotFoundError) as e:
        raise UsageError(str(e)) from None
    loaded = perf_counter() - start
    out = opts.out or Path("results/eval/intent") / "+".join(s.name for s in scorers)
    result = evaluate(scorers, episodes, out / "plots", cfg.plots)
    result.update(task="intent", profile=opts.profile, source=str(opts.videos) if opts.videos else "episodes",
                  models_given=names, config=asdict(cfg),
                  seconds={"load": round(loaded, 3), "total": round(perf_counter() - start, 3)})
    return finish(result, out, *outputs(result), allow_nan=False)


COMMAND = Command(__doc__, (IntentOptions, IntentConfig), main)
