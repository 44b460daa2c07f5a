"""Numbers for zero-shot intent scoring, which the paper shows only as plots (paper l.432-438).

For a video of a task being done, a scorer gives each frame t a score for an utterance (V-Gen:
the mean log-likelihood of the utterance given frames 0 and t). Per episode:

- `spearman`: does the true utterance's score curve rise with task progress? Rank correlation, so
  any monotone rescaling of the score (log-likelihood vs reward) gives the same number. It does not
  need the instruction: a clock (`scorers.TimeScorer`) gets ~0.9, since experts progress over time.
- `contrast`: does the true utterance rise *relative to the distractors* as progress is made?
  Spearman of d(t) = true(t) - mean over distractors(t) with progress. Whatever lifts every
  utterance alike (time, a changing image) cancels in d, so only what the instruction adds is left:
  the clock gets exactly 0, the oracle 1.
- `true_utterance_win_rate`: at the end of the video, does the true utterance outscore every
  distractor?

`task_progress` is the ground truth, from Meta-World's per-step info.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.stats

MIN_START_DISTANCE = 1e-6


def task_progress(infos: Sequence[dict]) -> np.ndarray:
    """Progress in [0, 1] per step: ``1 - obj_to_target / obj_to_target[0]``, clipped.

    Fallback: some tasks report ``obj_to_target`` as 0 throughout (hammer, assembly), so where the
    first value is below `MIN_START_DISTANCE` this is Meta-World's shaped ``in_place_reward``
    (also in [0, 1], but not monotone along an expert run: it dips while the object is regrasped).
    """
    if not infos:
        raise ValueError("no steps")
    dist = np.array([float(i["obj_to_target"]) for i in infos])
    if dist[0] < MIN_START_DISTANCE:
        return np.clip(np.array([float(i["in_place_reward"]) for i in infos]), 0.0, 1.0)
    return np.clip(1.0 - dist / dist[0], 0.0, 1.0)


def spearman(scores: Sequence[float], progress: Sequence[float]) -> float:
    """Spearman's rho of a score curve against progress, over the frames of one episode.

    A constant score is 0: the scorer was shown the video and did not move, a measured failure to
    track (counting it as missing would flatter a scorer that is flat on the hard episodes). A
    constant progress (or < 2 frames) is NaN: the ground truth has no ordering to correlate with;
    summaries leave such episodes out and say how many they counted.
    """
    s, p = np.asarray(scores, dtype=np.float64), np.asarray(progress, dtype=np.float64)
    if s.shape != p.shape or s.ndim != 1:
        raise ValueError(f"need two 1-D curves of equal length, got {s.shape} and {p.shape}")
    if not (np.isfinite(s).all() and np.isfinite(p).all()):
        raise ValueError("curves must be finite")
    if len(s) < 2 or np.ptp(p) == 0:
        return float("nan")
    if np.ptp(s) == 0:
        return 0.0
    return float(scipy.stats.spearmanr(s, p).statistic)


def contrast(curves, true_index: int, distractors: Sequence[int], progress: Sequence[float]) -> float:
    """Spearman of d(t) = true(t) - mean(distractors(t)) with progress; `curves` is [T, U].

    d is the mean of the pairwise differences, so utterances with identical scores give d = 0
    exactly (no rounding residue to rank) and the contrast is 0, never NaN (see `spearman`).
    """
    c = np.asarray(curves, dtype=np.float64)
    others = list(distractors)
    if c.ndim != 2 or not others or true_index in others or \
            not all(0 <= j < c.shape[1] for j in [true_index, *others]):
        raise ValueError(f"contrast: need [T, U] curves, true_index and >= 1 distractor index other than it, "
                         f"all in range; got {c.shape}, {true_index}, {others}")
    return spearman((c[:, [true_index]] - c[:, others]).mean(axis=1), progress)


def true_utterance_win_rate(final_scores: Sequence[Sequence[float]], true_index: Sequence[int]) -> float:
    """Fraction of episodes whose true utterance scores strictly above every other one.

    `final_scores` is [episodes, utterances], each score taken at the video's last frame;
    `true_index[e]` is the true utterance's column. A tie with a distractor is a loss (the scorer
    did not single the true utterance out), and so is a NaN score.
    """
    scores, truth = np.asarray(final_scores, dtype=np.float64), np.asarray(true_index)
    if scores.ndim != 2 or scores.shape[1] < 2 or truth.shape != (len(scores),) or len(scores) == 0:
        raise ValueError(f"need [episodes, >= 2 utterances] scores and one index per episode, "
                         f"got {scores.shape} and {truth.shape}")
    if ((truth < 0) | (truth >= scores.shape[1])).any():
        raise ValueError("true_index out of range")
    rows = np.arange(len(scores))
    true, others = scores[rows, truth], scores.copy()
    others[rows, truth] = -np.inf
    return float((true > others.max(axis=1)).mean())   # NaN on either side compares False
