"""Confidence intervals for the pooled-ratio metrics every evaluation reports, over head seeds and
test items at once.

Every headline metric here is a pooled ratio per head seed: Top-k precision is sum TP / sum (TP + FP)
over the test images, grounding accuracy is sum hits / sum expressions. A run therefore keeps, per
seed s and per test *group* g (a grasp image; a refer image with all its expressions), the numerator
`num[s, g]` and denominator `den[s, g]`. The reported mean is the mean over seeds of the per-seed
ratio; its 95 % interval is a percentile bootstrap that resamples seeds and groups together (both
with replacement, `REPLICATES` times, from a fixed generator, so the bytes repeat), so it covers the
variation from head initialisation and from which test scenes were drawn. Expressions of one image
share it and are resampled as a unit. `n` is the number of head seeds.

Comparisons between two runs on the same test set (`difference`) resample the groups jointly (a
paired bootstrap) and each run's seeds independently; the difference is significant at 5 % when its
interval excludes zero. `detectable_difference` turns a standard error into the smallest difference
a two-sided 5 % test detects with 80 % power. Items that are not shared across seeds (control's
held-out episodes, drawn per policy seed) have their own estimates over seeds (`summarize_nested`).
"""
from __future__ import annotations

import math

import numpy as np

REPLICATES = 2000
CONFIDENCE = 0.95
SEED = 20230227                   # the bootstrap's own generator (arXiv 2302.12766)
METHOD = (f"percentile bootstrap ({REPLICATES} replicates) resampling head seeds and test groups "
          "(images) together; mean over seeds of the pooled per-seed ratio")


def _as_counts(num, den) -> tuple[np.ndarray, np.ndarray]:
    num, den = np.atleast_2d(np.asarray(num, dtype=np.float64)), np.atleast_2d(np.asarray(den, dtype=np.float64))
    if num.shape != den.shape or num.ndim != 2 or num.size == 0:
        raise ValueError(f"num and den must be equal [seeds, groups] arrays, got {num.shape} and {den.shape}")
    if (den < 0).any() or (num < 0).any() or (num > den).any():
        raise ValueError("counts must satisfy 0 <= num <= den")
    return num, den


def per_seed(num, den) -> np.ndarray:
    """The pooled ratio of each seed: [S] (NaN for a seed with nothing counted)."""
    return _per_seed(*_as_counts(num, den))


def _per_seed(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    total = den.sum(1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(total > 0, num.sum(1) / np.where(total > 0, total, 1), np.nan)


def _replicates(num: np.ndarray, den: np.ndarray, weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Bootstrap means [B]: groups reweighted by `weights` [B, G] (multinomial counts), seeds resampled."""
    S = num.shape[0]
    n_sum, d_sum = weights @ num.T, weights @ den.T                       # [B, S]
    pick = rng.integers(0, S, size=(len(weights), S))
    rows = np.arange(len(weights))[:, None]
    n_sum, d_sum = n_sum[rows, pick], d_sum[rows, pick]
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(d_sum > 0, n_sum / np.where(d_sum > 0, d_sum, 1), np.nan)
    counted = np.isfinite(ratio).any(1)
    out = np.full(len(weights), np.nan)
    out[counted] = np.nanmean(ratio[counted], axis=1)
    return out


def _group_weights(G: int, rng: np.random.Generator, replicates: int) -> np.ndarray:
    return rng.multinomial(G, np.full(G, 1.0 / G), size=replicates).astype(np.float64)


def summarize(num, den, replicates: int = REPLICATES, seed: int = SEED) -> dict:
    """{"mean", "ci95": [low, high], "n"} of the mean over seeds of the pooled ratio, rounded to 4 digits."""
    return _summary(*_as_counts(num, den), replicates, seed)


def _as_values(values) -> tuple[np.ndarray, np.ndarray]:
    v = np.atleast_2d(np.asarray(values, dtype=np.float64))
    if v.ndim != 2 or v.size == 0:
        raise ValueError(f"values must be a [seeds, items] array, got shape {v.shape}")
    finite = np.isfinite(v)
    return np.where(finite, v, 0.0), finite.astype(np.float64)


def summarize_values(values, replicates: int = REPLICATES, seed: int = SEED) -> dict:
    """`summarize` for plain per-item values [seeds, items] (a rank correlation, a credit; negative
    allowed, NaN = not counted): the mean over seeds of each seed's item mean, items and seeds
    resampled together."""
    return _summary(*_as_values(values), replicates, seed)


def difference_values(a, b, replicates: int = REPLICATES, seed: int = SEED) -> dict:
    """`difference` for plain per-item values of two runs on the same items."""
    return difference(_as_values(a), _as_values(b), replicates, seed, checked=True)


def _summary(num: np.ndarray, den: np.ndarray, replicates: int, seed: int) -> dict:
    values = _per_seed(num, den)
    if not np.isfinite(values).any():
        return {"mean": None, "ci95": [None, None], "n": int(num.shape[0])}
    rng = np.random.default_rng(seed)
    reps = _replicates(num, den, _group_weights(num.shape[1], rng, replicates), rng)
    alpha = (1 - CONFIDENCE) / 2
    low, high = np.nanquantile(reps, [alpha, 1 - alpha])
    return {"mean": round(float(np.nanmean(values)), 4), "ci95": [round(float(low), 4), round(float(high), 4)],
            "n": int(num.shape[0])}


def standard_error(num, den, replicates: int = REPLICATES, seed: int = SEED) -> float:
    """The bootstrap standard deviation of the mean (same resampling as `summarize`)."""
    return _standard_error(*_as_counts(num, den), replicates, seed)


def standard_error_values(values, replicates: int = REPLICATES, seed: int = SEED) -> float:
    """`standard_error` for plain per-item values [seeds, items] (episodes' success or credit)."""
    return _standard_error(*_as_values(values), replicates, seed)


def _standard_error(num: np.ndarray, den: np.ndarray, replicates: int, seed: int) -> float:
    rng = np.random.default_rng(seed)
    return float(np.nanstd(_replicates(num, den, _group_weights(num.shape[1], rng, replicates), rng), ddof=1))


def difference(a: tuple, b: tuple, replicates: int = REPLICATES, seed: int = SEED, checked: bool = False) -> dict:
    """mean(a) - mean(b) for two runs on the same test groups: {"mean", "ci95", "significant"}.
    `a` and `b` are (num, den) pairs with the same number of groups, in the same order."""
    (an, ad), (bn, bd) = (a, b) if checked else (_as_counts(*a), _as_counts(*b))
    if an.shape[1] != bn.shape[1]:
        raise ValueError(f"the runs have {an.shape[1]} and {bn.shape[1]} test groups: not the same test set")
    rng = np.random.default_rng(seed)
    w = _group_weights(an.shape[1], rng, replicates)
    reps = _replicates(an, ad, w, rng) - _replicates(bn, bd, w, rng)
    alpha = (1 - CONFIDENCE) / 2
    low, high = np.nanquantile(reps, [alpha, 1 - alpha])
    mean = float(np.nanmean(_per_seed(an, ad)) - np.nanmean(_per_seed(bn, bd)))
    return {"mean": round(mean, 4), "ci95": [round(float(low), 4), round(float(high), 4)],
            "significant": bool(low > 0 or high < 0)}


def t_interval(values, confidence: float = CONFIDENCE) -> list[float | None]:
    """Student-t interval of the mean of per-seed values (seed variation only), [low, high]."""
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], dtype=np.float64)
    if len(v) < 2:
        return [None, None]
    if np.ptp(v) == 0:
        return [round(float(v[0]), 4)] * 2
    from scipy import stats     # here: importing scipy.stats costs ~1 s in every evaluation process
    low, high = stats.t.interval(confidence, len(v) - 1, loc=v.mean(), scale=stats.sem(v))
    return [round(float(low), 4), round(float(high), 4)]


# --- episodes nested in seeds: each seed's items are its own (control's held-out episodes) ---------------
# Episode j of one policy seed and of another are different episodes (eval/control/rollout.py), so no
# group is shared: each seed's mean already carries its episodes' variance, and resampling groups beside
# seeds counts it twice (simulated, a between-seed sd of 0.19 at a rate of 0.3: the two-way bootstrap's SE
# 1.24x, 1.37x, 1.29x the true one at 12 x 10, 30 x 6, 40 x 10 seeds x episodes). The mean of the per-seed
# means, its SE sd / sqrt(seeds) and Student-t interval are the textbook estimates for equal clusters.

def _row_means(values) -> np.ndarray:
    """Each seed's mean over its finite items [S] (NaN for a seed with none): `_per_seed` of the values."""
    return _per_seed(*_as_values(values))


def _seed_means(values) -> np.ndarray:
    means = _row_means(values)
    return means[np.isfinite(means)]


def summarize_nested(values) -> dict:
    """{"mean", "ci95", "n"} of values [seeds, items] whose items differ per seed: the mean of the
    per-seed means with a Student-t interval over seeds (none for one seed) kept within the items'
    range (a success rate's in [0, 1]), n = seeds."""
    v = np.asarray(values, dtype=np.float64)
    means = _seed_means(v)
    if not len(means):
        return {"mean": None, "ci95": [None, None], "n": int(np.atleast_2d(v).shape[0])}
    low, high = t_interval(means)
    if low is not None:
        lo, hi = float(np.nanmin(v)), float(np.nanmax(v))
        low, high = round(min(max(low, lo), hi), 4), round(min(max(high, lo), hi), 4)
    return {"mean": round(float(means.mean()), 4), "ci95": [low, high], "n": len(means)}


def standard_error_nested(values) -> float:
    """The standard error of `summarize_nested`'s mean: sd of the per-seed means / sqrt(seeds)."""
    means = _seed_means(values)
    return float(means.std(ddof=1) / math.sqrt(len(means))) if len(means) > 1 else float("nan")


def difference_nested(a, b) -> dict:
    """mean(a) - mean(b) for two runs whose seed s saw the same items (control: the same held-out
    episodes for a run seed, whatever the model): paired by seed, Student-t over the per-seed
    differences. {"mean", "ci95", "significant"}."""
    a, b = np.atleast_2d(np.asarray(a, dtype=np.float64)), np.atleast_2d(np.asarray(b, dtype=np.float64))
    if a.shape[0] != b.shape[0]:
        raise ValueError(f"the runs have {a.shape[0]} and {b.shape[0]} seeds: not paired by seed")
    d = _row_means(a) - _row_means(b)
    d = d[np.isfinite(d)]
    low, high = t_interval(d)
    return {"mean": round(float(d.mean()), 4), "ci95": [low, high],
            "significant": bool(low is not None and (low > 0 or high < 0))}


def detectable_difference(se: float, alpha: float = 0.05, power: float = 0.8) -> float:
    """Smallest true difference between two runs of standard error `se` each that a two-sided test
    at level `alpha` detects with probability `power`: (z_{1-alpha/2} + z_power) * sqrt(2) * se."""
    from scipy import stats
    return float((stats.norm.ppf(1 - alpha / 2) + stats.norm.ppf(power)) * math.sqrt(2) * se)


def overlaps(a: dict, b: dict) -> bool:
    """Whether two {"ci95": [low, high]} intervals overlap."""
    return a["ci95"][0] <= b["ci95"][1] and b["ci95"][0] <= a["ci95"][1]
