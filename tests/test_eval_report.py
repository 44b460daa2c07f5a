"""The calibration ladder and the one results report: schema, significance marks, figures."""
from __future__ import annotations

import json
import re

import pytest

from eval.__main__ import main as eval_main
from eval.calibrate import checks
from eval_synth import write_arc


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    """Grasp results for a model, random, oracle and the trivial baselines, and a calibration, on a
    tiny synthetic ARC set (seconds)."""
    root = tmp_path_factory.mktemp("report")
    arc = write_arc(root / "arc", n_train=8, n_test=3)
    common = ["--data", str(arc), "--cache", str(root / "cache"), "--profile", "sample", "--seeds", "2",
              "--epochs", "1", "--batch-size", "4", "--n-val", "2"]
    for name in ("eval.ladder:pixel_stats", "random", "oracle", "prior", "chance"):
        out = root / "eval" / "grasp" / name.split(":")[-1]
        assert eval_main(["grasp", "--model", name, "--out", str(out), *common]) == 0
    assert eval_main(["calibrate", "grasp", "--out", str(root / "calibration" / "grasp"), "--noise", "1", "4",
                      "--reuse", str(root / "eval" / "grasp"), *common]) == 0
    assert eval_main(["report", "--results", str(root / "eval"), "--calibration", str(root / "calibration"),
                      "--out", str(root / "out")]) == 0
    return root


def test_report_json_has_every_row_with_intervals(results):
    report = json.loads((results / "out" / "report.json").read_text())
    assert list(report) == ["grasp"]
    assert set(report["grasp"]) == {"pixel_stats", "oracle", "random", "prior", "chance"}
    for row in report["grasp"].values():
        assert set(row) == {"top1_pct", "probe_top1_pct", "probe_top1_pct_1of16", "probe_top1_pct_1of4"}  # no shift split
        for name, m in row.items():
            assert set(m) == {"mean", "ci95", "n"} and len(m["ci95"]) == 2
            assert m["n"] == (1 if name.startswith("probe") and row is not report["grasp"]["prior"]
                              and row is not report["grasp"]["chance"] else 2)


def test_report_markdown_marks_rows_against_random_and_embeds_figures(results):
    md = (results / "out" / "report.md").read_text()
    assert "## grasp" in md
    rows = [line for line in md.splitlines() if line.startswith("| ") and not line.startswith("| row")]
    assert [r.split("|")[1].strip() for r in rows] == ["pixel_stats", "oracle", "random", "prior", "chance"]
    marks = {line.split("|")[1].strip(): line.split("|")[-3].strip() for line in rows}
    assert marks["random"] == "" and all(marks[r] in ("▲", "▼", "=") for r in marks if r != "random")
    assert "report/grasp.png" in md and "report/calibration-grasp.png" in md and "Calibration (" in md
    assert re.search(r"## grasp — (sensitive|BLIND)", md) and "MDD" in md
    for png in ("grasp.png", "calibration-grasp.png"):
        assert (results / "out" / "report" / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_calibration_records_the_ladder_checks_and_detectable_difference(results):
    cal = json.loads((results / "calibration" / "grasp" / "details.json").read_text())
    names = [r["name"] for r in cal["rungs"]]
    assert names == ["oracle", "oracle+noise1", "oracle+noise4", "constant", "position", "noise", "pixel-stats",
                     "random", "prior"]
    reused = {r["name"] for r in cal["rungs"] if r["reused"]}
    assert reused == {"oracle", "random"}                          # the baseline runs, same configuration
    ran = json.loads((results / "eval" / "grasp" / "oracle" / "metrics.json").read_text())
    assert cal["rungs"][0]["metrics"] == ran
    assert cal["detectable"]["difference"] >= 0 and cal["detectable"]["test_groups"] == 3
    assert set(cal["checks"]) >= {"monotone", "violations", "constant_at_blind_level", "oracle_above_random",
                                  "sensitive", "gate"}
    assert set(cal["checks"]["gate"]) == {"top1_pct", "probe_top1_pct"} == set(cal["detectable_by_metric"])
    assert (results / "calibration" / "grasp" / "calibration.png").is_file()


def m(mean, low, high):
    return {"top1_pct": {"mean": mean, "ci95": [low, high], "n": 5}}


def test_ladder_order_check():
    good = {"oracle": m(0.8, 0.75, 0.85), "oracle+noise1": m(0.5, 0.45, 0.55), "oracle+noise2": m(0.52, 0.45, 0.6),
            "constant": m(0.2, 0.15, 0.25), "prior": m(0.21, 0.18, 0.24), "pixel-stats": m(0.3, 0.26, 0.34),
            "random": m(0.22, 0.17, 0.27)}
    c = checks("grasp", good, [1, 2])
    assert c["monotone"] and c["constant_at_blind_level"] and c["pixel_stats_above_constant"] and c["oracle_above_random"]
    bad = dict(good, **{"oracle+noise2": m(0.7, 0.65, 0.75)})
    c = checks("grasp", bad, [1, 2])
    assert not c["monotone"] and c["violations"] == ["oracle+noise2 (0.7) above oracle+noise1 (0.5) beyond their intervals"]


def test_the_sensitivity_gate_needs_every_informative_rung_above_every_uninformative_one():
    rows = {"oracle": m(0.8, 0.75, 0.85), "pixel-stats": m(0.3, 0.26, 0.34), "constant": m(0.2, 0.15, 0.25),
            "position": m(0.21, 0.16, 0.24), "noise": m(0.2, 0.17, 0.23), "prior": m(0.21, 0.18, 0.24),
            "random": m(0.22, 0.17, 0.27)}
    for r in rows.values():
        r["probe_top1_pct"] = r["top1_pct"]
    c = checks("grasp", rows, [])
    assert c["sensitive"] and c["gate"]["top1_pct"]["margin"] == 0.01
    c = checks("grasp", dict(rows, position=m(0.25, 0.2, 0.27) | {"probe_top1_pct": rows["position"]["top1_pct"]}), [])
    assert not c["sensitive"] and not c["gate"]["top1_pct"]["sensitive"] and c["gate"]["probe_top1_pct"]["sensitive"]


def test_episodic_power_is_each_rows_mdd_and_the_designs_at_a_rate_of_one_half():
    """The MDD printed beside an episodic metric: from each row's own episodes, and the design's
    (variance 1/4, no seed variation) that shrinks as 1 / sqrt(seeds x episodes)."""
    from eval import stats
    from eval.report import power, power_heading
    import numpy as np
    rng = np.random.default_rng(0)

    def row(p, seeds, episodes):
        return {"items": {"metrics": {"success": {"values": (rng.random((seeds, episodes)) < p).astype(float).tolist()}}}}

    small = power({"a": row(0.5, 3, 5), "b": row(1.0, 3, 5)}, "success")
    large = power({"a": row(0.5, 3, 60), "b": row(1.0, 3, 60)}, "success")
    assert small["episodes"] == 15 and large["episodes"] == 180
    assert small["at_half"] == round(stats.detectable_difference(0.5 / 15 ** 0.5), 3) > 0.5
    assert large["at_half"] <= 0.15 < small["at_half"]               # 180 episodes: 0.148 if seeds agreed
    assert small["rows"]["b"] == 0.0 and small["rows"]["a"] > large["rows"]["a"] > 0
    assert "MDD in success: " in power_heading(large) and power({"a": {"items": {"metrics": {}}}}, "success") == {}
    nested = row(0.5, 20, 6)                          # control's episodes are drawn per seed: its own SE
    nested["items"]["design"] = "nested"
    values = nested["items"]["metrics"]["success"]["values"]
    assert power({"c": nested}, "success")["rows"]["c"] == round(
        stats.detectable_difference(stats.standard_error_nested(values)), 3) < round(
        stats.detectable_difference(stats.standard_error_values(values)), 3)
