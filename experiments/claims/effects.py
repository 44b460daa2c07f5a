"""Effects measured on evaluation results, and the verdict rule every claim is judged by.

A row is one evaluation run's folder (`metrics.json`, `details.json`, `items.json`). Two rows on the
same test items are compared by the paired bootstrap of `eval/report.py` (test items resampled
jointly, each run's seeds independently), so the interval covers head or policy seeds and which
test scenes were drawn; control's rows, whose held-out episodes are drawn per seed, pair by seed
(Student-t over the per-seed differences, eval/stats.py `difference_nested`).

Verdict, for an effect signed so that positive is the paper's direction, with 95 % interval
[low, high] and the paper's effect size E (or, where the paper gives no number, the smallest effect
of interest stated with the claim):
- `reproduced` when low > 0;
- `not reproduced` when high < E: the interval rules out an effect as large as the paper's
  (including every interval wholly below zero);
- `inconclusive` otherwise: the interval contains zero and is too wide to rule out the paper's size.
"""
from __future__ import annotations

import json
from pathlib import Path

from eval.report import nested, paired_difference

REPRODUCED, NOT_REPRODUCED, INCONCLUSIVE = "reproduced", "not reproduced", "inconclusive"


def verdict(effect: dict, paper_effect: float) -> str:
    low, high = effect["ci95"]
    if low is None or high is None:
        return INCONCLUSIVE
    if low > 0:
        return REPRODUCED
    if high < paper_effect:
        return NOT_REPRODUCED
    return INCONCLUSIVE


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
