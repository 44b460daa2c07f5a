"""Intervals and comparisons of pooled-ratio metrics (eval/stats.py), checked against scipy and cases
worked by hand."""
from __future__ import annotations

import numpy as np
import pytest
from scipy import stats as sps

from eval import stats


def test_per_seed_pools_over_groups_and_ignores_empty_groups():
    num = [[1, 0, 3], [2, 2, 0]]
    den = [[2, 0, 4], [4, 2, 0]]          # the middle group of seed 0 counted nothing
    assert stats.per_seed(num, den).tolist() == [4 / 6, 4 / 6]
    assert np.isnan(stats.per_seed([[0, 0]], [[0, 0]])[0])


def test_summary_mean_is_the_mean_of_per_seed_ratios_and_lies_in_its_interval():
    rng = np.random.default_rng(0)
    den = rng.integers(1, 20, size=(5, 200))
    num = rng.binomial(den, 0.3)
    s = stats.summarize(num, den)
    assert s["n"] == 5 and s["mean"] == round(float(np.mean(num.sum(1) / den.sum(1))), 4)
    assert s["ci95"][0] < s["mean"] < s["ci95"][1] and s["ci95"][1] - s["ci95"][0] < 0.05
    assert stats.summarize(num, den) == s                                   # a fixed generator: same bytes


def test_one_seed_interval_matches_scipys_percentile_bootstrap_of_the_ratio():
    rng = np.random.default_rng(1)
    den = rng.integers(1, 30, size=300).astype(float)
    num = rng.binomial(den.astype(int), 0.2).astype(float)
    ours = stats.summarize(num[None], den[None], replicates=20000)
    ref = sps.bootstrap((num, den), lambda n, d: n.sum() / d.sum(), paired=True, vectorized=False,
                        n_resamples=20000, method="percentile", random_state=0).confidence_interval
    assert ours["ci95"] == pytest.approx([ref.low, ref.high], abs=3e-3)


def test_interval_widens_with_seed_disagreement():
    den = np.full((5, 100), 10)
    same = np.tile(np.full(100, 5), (5, 1))
    spread = np.stack([np.full(100, k) for k in (2, 4, 5, 6, 8)])     # seeds disagree, items do not
    a, b = stats.summarize(same, den), stats.summarize(spread, den)
    assert a["ci95"] == [0.5, 0.5] and a["mean"] == b["mean"] == 0.5
    assert b["ci95"][0] < 0.4 and b["ci95"][1] > 0.6


def test_t_interval_is_scipys():
    values = [0.21, 0.25, 0.19, 0.3, 0.24]
    low, high = sps.t.interval(0.95, 4, loc=np.mean(values), scale=sps.sem(values))
    assert stats.t_interval(values) == [round(low, 4), round(high, 4)]
    assert stats.t_interval([0.3]) == [None, None] and stats.t_interval([0.2, 0.2]) == [0.2, 0.2]


def test_paired_difference_detects_a_shift_and_not_noise():
    rng = np.random.default_rng(2)
    den = rng.integers(5, 15, size=(5, 300))
    base = rng.binomial(den, 0.3)
    better = np.minimum(den, base + rng.binomial(den, 0.15))
    d = stats.difference((better, den), (base, den))
    assert d["significant"] and d["ci95"][0] > 0 and d["mean"] > 0.1
    same = stats.difference((base, den), (base, den))
    assert not same["significant"] and same["mean"] == 0 and same["ci95"][0] < 0 < same["ci95"][1]
    with pytest.raises(ValueError, match="not the same test set"):
        stats.difference((base, den), (base[:, :10], den[:, :10]))


def test_detectable_difference_is_the_power_formula():
    assert stats.detectable_difference(0.01) == pytest.approx((1.959964 + 0.841621) * 2 ** 0.5 * 0.01, rel=1e-5)


def test_bad_counts_are_refused():
    with pytest.raises(ValueError, match="0 <= num <= den"):
        stats.summarize([[3]], [[2]])
    with pytest.raises(ValueError, match="equal"):
        stats.summarize([[1, 2]], [[2]])
    assert stats.summarize([[0, 0]], [[0, 0]]) == {"mean": None, "ci95": [None, None], "n": 1}
    assert stats.overlaps({"ci95": [0.1, 0.2]}, {"ci95": [0.2, 0.3]}) and not stats.overlaps(
        {"ci95": [0.1, 0.2]}, {"ci95": [0.21, 0.3]})


def test_nested_estimates_match_the_spread_of_the_mean_where_the_two_way_bootstrap_overstates_it():
    """Episodes drawn per seed (control): the seed-level SE matches the true spread of the grand mean
    over repeated experiments, the two-way bootstrap of shared items overstates it (it counts the
    episodes' variance twice), and the interval is Student-t over seeds, kept in [0, 1]."""
    rng = np.random.default_rng(0)
    S, E = 20, 6

    def experiment():
        rates = np.clip(rng.normal(0.3, 0.19, S), 0, 1)
        return (rng.random((S, E)) < rates[:, None]).astype(float)

    runs = [experiment() for _ in range(400)]
    true_sd = np.std([v.mean() for v in runs])
    nested = np.mean([stats.standard_error_nested(v) for v in runs])
    two_way = np.mean([stats.standard_error_values(v, replicates=400) for v in runs[:20]])
    assert 0.9 < nested / true_sd < 1.1 and two_way / true_sd > 1.15
    v = runs[0]
    s = stats.summarize_nested(v)
    assert s["n"] == S and s["mean"] == round(v.mean(), 4)
    assert s["ci95"] == [round(x, 4) for x in sps.t.interval(0.95, S - 1, loc=v.mean(1).mean(), scale=sps.sem(v.mean(1)))]
    assert stats.summarize_nested([[1, 0, 1], [0, 0, 0], [1, 1, 1]])["ci95"] == [0.0, 1.0]     # t spills past [0, 1]
    assert stats.summarize_nested([[1.0, 0.0]])["ci95"] == [None, None]


def test_nested_difference_pairs_by_seed():
    """Seed s of both runs saw the same episodes: a shift shared by every seed is significant even
    when the seeds disagree far more than the shift; changes that keep each seed's mean are nothing;
    seed counts must match."""
    rng = np.random.default_rng(1)
    base = np.clip(rng.normal(0.4, 0.25, (12, 1)) + rng.normal(0, 0.02, (12, 8)), 0, 1)
    shifted = np.clip(base + 0.1, 0, 1)
    d = stats.difference_nested(shifted, base)
    assert d["significant"] and d["ci95"][0] > 0 and abs(d["mean"] - (shifted.mean() - base.mean())) < 1e-4
    swapped = base.copy()
    swapped[:, ::2], swapped[:, 1::2] = base[:, ::2] + 0.05, base[:, 1::2] - 0.05     # each seed's mean kept
    assert stats.difference_nested(swapped, base) == {"mean": 0.0, "ci95": [0.0, 0.0], "significant": False}
    with pytest.raises(ValueError, match="paired by seed"):
        stats.difference_nested(base[:3], base)
