"""Effects measured on pretraining curves: the CSV log every run writes (`runs/<model>/csv/metrics.csv`,
one row per logged step, train/<term>_step columns).

Models of the claims experiment read the same data-locked batches and the same masks at every step,
so two runs' losses at one step are a paired comparison. Neighbouring steps are correlated, so a gap
is summarised over blocks of consecutive logged steps: the mean of the block means, with a
Student-t interval over blocks (n = blocks).
"""
from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from eval import stats

BLOCK = 8                 # logged steps a block (80 optimiser steps at log_every_n_steps 10)


def read_curve(path: Path, column: str) -> tuple[np.ndarray, np.ndarray]:
    """(steps, values) of `column` where it was logged, in step order."""
    with open(path, newline="") as f:
        rows = [(int(r["step"]), float(r[column])) for r in csv.DictReader(f) if r.get(column) not in (None, "")]
    if not rows:
        raise KeyError(f"{path} has no logged {column!r}")
    steps, values = zip(*sorted(rows))
    return np.asarray(steps), np.asarray(values)


def _blocks(x: np.ndarray, block: int = BLOCK) -> np.ndarray:
    n = len(x) // block
    return x[len(x) - n * block:].reshape(n, block).mean(1)


def relative_gap(a: tuple, b: tuple, start: float = 0.5) -> dict:
    """(b - a) / b at shared logged steps from `start` (a fraction of training) on: how much lower
    curve a is than curve b, relative to b. {"mean", "ci95", "n"}, n = blocks."""
    (sa, va), (sb, vb) = a, b
    shared, ia, ib = np.intersect1d(sa, sb, return_indices=True)
    if not len(shared):
        raise ValueError("the curves share no logged step")
    keep = shared >= start * shared.max()
    gap = _blocks((vb[ib] - va[ia])[keep] / vb[ib][keep])
    low, high = stats.t_interval(gap.tolist())
    return {"mean": round(float(gap.mean()), 4), "ci95": [low, high], "n": int(len(gap))}


def val_batches(path: Path, term: str = "recon") -> np.ndarray:
    """The last validation's per-batch losses a run wrote to its metrics.json (train/module.py)."""
    d = json.loads(Path(path).read_text())
    key = f"val_batches/{term}"
    if key not in d:
        raise KeyError(f"{path} has no {key!r}: a run made before per-batch validation losses; train it again")
    return np.asarray(d[key], dtype=np.float64)


def relative_batch_gap(a: np.ndarray, b: np.ndarray) -> dict:
    """(b - a) / b over validation batches that both runs read with the same masks: how much lower a's
    validation loss is than b's, relative to b. Student-t interval over batches; n = batches."""
    if len(a) != len(b) or not len(a):
        raise ValueError(f"the runs validated on {len(a)} and {len(b)} batches: not the same validation")
    gap = (b - a) / b
    low, high = stats.t_interval(gap.tolist())
    return {"mean": round(float(gap.mean()), 4), "ci95": [low, high], "n": int(len(gap))}


def _windows(steps: np.ndarray, values: np.ndarray) -> list[np.ndarray]:
    """Logged values in the first 10 %, the middle 10 % (45-55 %) and the last 10 % of training."""
    t = steps / steps.max()
    return [values[t <= 0.1], values[(t >= 0.45) & (t <= 0.55)], values[t >= 0.9]]


def late_fall(steps: np.ndarray, values: np.ndarray, rng: np.random.Generator) -> tuple[float, np.ndarray]:
    """The share of a loss's fall over training that comes in its second half,
    (L_mid - L_end) / (L_start - L_end) with L the window means of `_windows`: near 0 for a loss that
    collapses early and stays flat, about 0.5 for one that falls steadily. Returns the value and
    bootstrap replicates (each window's points resampled)."""
    wins = _windows(steps, values)
    if any(len(w) < 2 for w in wins):
        raise ValueError("too few logged steps for the start, middle and end windows")

    def share(s, m, e):
        with np.errstate(invalid="ignore", divide="ignore"):
            return (m - e) / (s - e)

    reps = share(*(rng.choice(w, size=(stats.REPLICATES, len(w))).mean(1) for w in wins))
    return float(share(*(w.mean() for w in wins))), reps


def late_fall_difference(a: tuple, b: tuple, seed: int = stats.SEED) -> dict:
    """late_fall(a) - late_fall(b) with a percentile interval from independent bootstraps; n = the
    logged steps of the shorter curve."""
    rng = np.random.default_rng(seed)
    fa, ra = late_fall(*a, rng)
    fb, rb = late_fall(*b, rng)
    low, high = np.nanquantile(ra - rb, [0.025, 0.975])
    return {"mean": round(fa - fb, 4), "ci95": [round(float(low), 4), round(float(high), 4)],
            "n": int(min(len(a[0]), len(b[0]))), "parts": {"a": round(fa, 4), "b": round(fb, 4)}}


def smooth(values: np.ndarray, width: int = 5) -> np.ndarray:
    """Centred moving average for plots (edges averaged over what exists)."""
    k = np.ones(width)
    return np.convolve(values, k, "same") / np.convolve(np.ones_like(values), k, "same")
