"""Effects measured on evaluation results, and the verdict rule every claim is judged by.

A row is one evaluation run's folder (`metrics.json`, `details.json`, `items.json`). Two rows on the
same test items are compared by the paired bootstrap of `eval/report.py` (test items resampled
jointly, each run's seeds independently), so the interval covers head or policy seeds and which
test scenes were drawn; control's rows, whose held-out episodes are drawn per seed, pair by seed
(Student-t over the per-seed differences, eval/stats.py `difference_nested`).

Verdict, for an effect signed so that positive is the paper's direction, with 95 % interval
[low, high], the paper's effect size E (or, where the paper gives no number, the smallest effect of
interest stated with the claim) and the comparison's minimum detectable difference MDD (5 %, power
0.8: 2.8 standard errors of the difference, the standard error read off the interval), in order:
- `untestable` when the task's sensitivity gate failed (`eval calibrate`: features known to carry the
  answer did not score above features known not to): nothing measured on it says anything;
- `reproduced` when low > 0;
- `not reproduced` when high < 0: the opposite of the paper's direction was detected;
- `untestable` when MDD > E: the interval spans 0 and this comparison would miss an effect of the
  paper's size more often than not, so the absence of a gain says nothing;
- `not reproduced` when high < E: the interval rules out an effect as large as the paper's;
- `inconclusive` otherwise: the interval contains zero and reaches the paper's size.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from statistics import NormalDist

from eval import stats
from eval.report import nested, paired_difference

REPRODUCED, NOT_REPRODUCED, INCONCLUSIVE, UNTESTABLE = "reproduced", "not reproduced", "inconclusive", "untestable"
VERDICTS = (REPRODUCED, NOT_REPRODUCED, INCONCLUSIVE, UNTESTABLE)


def detectable(effect: dict) -> float | None:
    """The MDD of a difference with this 95 % interval: 2.8 x its standard error (half-width / 1.96),
    as `eval/stats.py` computes it (whose `se` is each run's, so the difference's over sqrt 2)."""
    low, high = effect["ci95"]
    if low is None or high is None:
        return None
    se = (high - low) / (2 * NormalDist().inv_cdf(0.975))
    return round(stats.detectable_difference(se / math.sqrt(2)), 4)


def verdict(effect: dict, paper_effect: float, sensitive: bool | None = None) -> tuple[str, str]:
    """(verdict, the reason in words) by the rule above; `sensitive`: the task's gate (None: the claim
    reads no gated task, e.g. the pretraining curves)."""
    low, high = effect["ci95"]
    mdd = detectable(effect)
    if sensitive is False:
        return UNTESTABLE, "the task's sensitivity gate failed"
    if mdd is None:
        return INCONCLUSIVE, "no interval"
    if low > 0:
        return REPRODUCED, f"interval above 0 (low {low:g})"
    if high < 0:
        return NOT_REPRODUCED, f"interval below 0 (high {high:g}): the opposite direction"
    if mdd > paper_effect:
        return UNTESTABLE, f"MDD {mdd:g} > the paper's effect {paper_effect:g}"
    if high < paper_effect:
        return NOT_REPRODUCED, f"interval below the paper's effect (high {high:g} < {paper_effect:g})"
    return INCONCLUSIVE, f"interval spans 0 and reaches the paper's effect (MDD {mdd:g} <= {paper_effect:g})"


def gate(calibration: Path, metric: str) -> dict:
    """The sensitivity gate of one task and metric from its `eval calibrate` metrics.json: the metric's
    own gate where calibrated, else the task's (few-label and shifted probe metrics use the probe's)."""
    try:
        cal = json.loads(calibration.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"{calibration} is missing: run `dvc repro` (the root pipeline's calibrate stages)") from None
    gates, mdd = cal["checks"].get("gate", {}), cal.get("detectable_by_metric", {})
    probe = "probe_top1_pct" if metric.startswith("probe_") and "probe_top1_pct" in gates else None
    key = metric if metric in gates else probe
    sensitive = gates[key]["sensitive"] if key else bool(cal["checks"]["sensitive"])
    return {"calibration": str(calibration), "metric": key or cal["checks"].get("metric"), "sensitive": bool(sensitive),
            "calibration_mdd": mdd.get(key or "", cal.get("detectable", {})).get("difference")}


def read_row(folder: Path) -> dict:
    """{"metrics", "details", "items"} of one run's folder."""
    try:
        return {n: json.loads((folder / f"{n}.json").read_text()) for n in ("metrics", "details", "items")}
    except FileNotFoundError as e:
        raise FileNotFoundError(f"{e.filename} is missing: run `dvc repro experiments/claims/dvc.yaml`") from None


def difference(a: dict, b: dict, metric: str) -> dict:
    """mean(a) - mean(b) of `metric` for two rows on the same test items: {"mean", "ci95", "n"},
    n = the test items (groups) resampled, or the seeds paired for nested items (control)."""
    d = paired_difference(a["items"], b["items"], metric)
    if d is None:
        raise ValueError(f"the rows do not share test items, or lack {metric!r}: not a paired comparison")
    n = len(a["items"]["seeds"]) if nested(a["items"]) else len(a["items"]["groups"])
    return {"mean": d["mean"], "ci95": d["ci95"], "n": n}
