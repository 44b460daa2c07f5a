"""The claims experiment's measures and verdicts (experiments/claims) on synthetic curves and results."""
from __future__ import annotations

import csv
import json
import shutil
import zlib

import numpy as np
import pytest

from experiments.claims import curves, effects
from experiments.claims.catalog import CLAIMS, Results
from experiments.claims.report import judge


def _v(low, high, paper, sensitive=None):
    return effects.verdict({"ci95": [low, high]}, paper, sensitive)[0]


def test_verdict_follows_the_written_rule():
    assert _v(0.01, 0.3, 0.3) == "reproduced"
    assert _v(-0.3, -0.01, 0.3) == "not reproduced"
    assert _v(-0.05, 0.1, 0.2) == "not reproduced"                 # rules out the paper's 0.2 (MDD 0.11)
    assert _v(-0.05, 0.25, 0.22) == "inconclusive"                 # MDD 0.21: could have seen 0.22
    assert _v(None, None, 0.2) == "inconclusive"
    # power gates: an interval of half-width h has MDD 2.8 h / 1.96 = 1.43 h
    assert effects.detectable({"ci95": [-0.1, 0.1]}) == pytest.approx(0.1429, abs=1e-3)
    assert _v(-0.1, 0.1, 0.14) == "untestable" and _v(-0.1, 0.1, 0.15) == "not reproduced"
    assert _v(0.01, 0.6, 0.2) == "reproduced"                      # blunt, yet it saw a gain
    assert _v(-0.6, -0.01, 0.2) == "not reproduced"                # blunt, yet it saw the opposite
    assert _v(0.05, 0.1, 0.2, sensitive=False) == "untestable"     # the task's gate failed
    assert _v(0.05, 0.1, 0.2, sensitive=True) == "reproduced"
    verdict, reason = effects.verdict({"ci95": [-0.4, 0.4]}, 0.1)
    assert verdict == "untestable" and "MDD 0.5718 > the paper's effect 0.1" in reason


def test_gate_reads_the_metric_s_own_or_the_probe_s_or_the_task_s(tmp_path):
    cal = tmp_path / "metrics.json"
    cal.write_text(json.dumps({"checks": {"sensitive": True, "metric": "top1_pct", "gate": {
        "top1_pct": {"sensitive": True}, "probe_top1_pct": {"sensitive": False}}},
        "detectable": {"difference": 0.05}, "detectable_by_metric": {"probe_top1_pct": {"difference": 0.04}}}))
    assert effects.gate(cal, "top1_pct")["sensitive"] is True
    few = effects.gate(cal, "probe_top1_pct_1of16")
    assert few["sensitive"] is False and few["metric"] == "probe_top1_pct" and few["calibration_mdd"] == 0.04
    assert effects.gate(cal, "shift_top1_pct")["sensitive"] is True          # no gate of its own: the task's
    with pytest.raises(FileNotFoundError, match="calibrate"):
        effects.gate(tmp_path / "none.json", "acc")


def _curve(values):
    return np.arange(10, 10 * len(values) + 1, 10), np.asarray(values, dtype=np.float64)


def test_relative_gap_recovers_a_known_gap_and_its_sign():
    rng = np.random.default_rng(0)
    b = 1.0 + 0.5 * np.exp(-np.arange(256) / 60) + 0.01 * rng.standard_normal(256)
    a = 0.9 * b + 0.005 * rng.standard_normal(256)
    gap = curves.relative_gap(_curve(a), _curve(b))
    assert gap["ci95"][0] < 0.1 < gap["ci95"][1] and gap["ci95"][0] > 0.08
    assert gap["n"] == 128 // curves.BLOCK
    assert curves.relative_gap(_curve(b), _curve(a))["mean"] < 0


def test_late_fall_tells_a_steady_fall_from_an_early_collapse():
    t = np.linspace(0, 1, 200)
    steady, collapse = _curve(5 - 4 * t), _curve(1 + 4 * np.exp(-t / 0.02))
    rng = np.random.default_rng(0)
    assert curves.late_fall(*steady, rng)[0] == pytest.approx(0.5, abs=0.03)
    assert curves.late_fall(*collapse, rng)[0] == pytest.approx(0.0, abs=0.01)
    d = curves.late_fall_difference(steady, collapse)
    assert d["ci95"][0] > 0.4 and d["parts"]["a"] > d["parts"]["b"]


def test_read_curve_skips_rows_where_the_column_was_not_logged(tmp_path):
    path = tmp_path / "metrics.csv"
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["epoch", "step", "train/recon_step", "val/recon"])
        w.writerows([[0, 19, 0.7, ""], [0, 9, 0.8, ""], [0, 19, "", 0.75]])
    steps, values = curves.read_curve(path, "train/recon_step")
    assert steps.tolist() == [9, 19] and values.tolist() == [0.8, 0.7]
    with pytest.raises(KeyError, match="train/lm_step"):
        curves.read_curve(path, "train/lm_step")


def _counts_row(rate, seeds=5, groups=60, seed=0):
    rng = np.random.default_rng(seed)
    den = np.full((seeds, groups), 20)
    return {"metrics": {}, "details": {}, "items": {"groups": list(range(groups)), "metrics": {
        m: {"num": rng.binomial(den, rate).tolist(), "den": den.tolist()} for m in METRICS}}}


METRICS = ("top1_pct", "acc", "probe_top1_pct_1of16", "probe_shift_top1_pct")


def _values_row(mean, seeds=3, groups=10, seed=0):
    rng = np.random.default_rng(seed)
    v = np.clip(mean + 0.1 * rng.standard_normal((seeds, groups)), 0, 1)
    return {"metrics": {}, "details": {}, "items": {"groups": list(range(groups)), "metrics": {
        m: {"values": v.tolist()} for m in ("success", "contrast")}}}


def test_difference_is_paired_and_refuses_different_test_sets():
    d = effects.difference(_counts_row(0.6, seed=1), _counts_row(0.3, seed=2), "top1_pct")
    assert d["ci95"][0] > 0.2 and d["n"] == 60
    with pytest.raises(ValueError, match="not a paired comparison"):
        effects.difference(_counts_row(0.6), _counts_row(0.3, groups=30), "top1_pct")


class Synthetic(Results):
    """Results where language-driven models are better everywhere, except R-M3AE's curve, and every
    trained model beats its own initialisation and the baselines."""

    def gate(self, task, metric):
        return {"calibration": "synthetic", "metric": metric, "sensitive": True, "calibration_mdd": 0.05}

    def val_batches(self, model, term="recon"):
        rng = np.random.default_rng(len(model))
        return 0.5 + 0.05 * rng.random(16) + (0.1 if model == "v-cond-shuffled" else 0.0)

    def baseline(self, task, name):
        return _counts_row(0.3, groups=400, seed=zlib.crc32(name.encode()) % 100)

    def curve(self, model, column):
        t = np.linspace(0, 1, 128)
        if column == "train/mlm_step":
            return _curve(1 + 4 * np.exp(-t / 0.02))
        base = 5 - 4 * t
        return _curve(base * (0.9 if model == "v-cond" else 1.0))

    def row(self, task, name, weights="export"):
        if task in ("grasp", "refer"):
            rate = 0.7 if name in ("v-cond", "r-mvp") and weights == "export" else 0.3
            rate = 0.45 if name == "r-mvp" and weights == "export" else rate
            return _counts_row(rate, seeds=5, groups=400, seed=zlib.crc32((name + weights).encode()) % 100)
        better = {"v-dual": 0.8, "v-gen": 0.8, "v-cond": 0.5, "r-mvp": 0.8, "r-mvp-mean": 0.5,
                  "r-mvp-cls": 0.2, "v-cond-mean": 0.2, "oracle": 0.9, "random": 0.1}
        return _values_row(better[name], seed=len(name))

    def scorer(self, name):
        return _values_row({"v-gen": 0.7}.get(name, 0.0), seed=len(name))


def test_every_claim_is_measured_with_the_schema_and_a_verdict_that_matches_its_interval():
    out = judge(Synthetic())
    assert len(out) == len(CLAIMS) >= 20 and len({c["id"] for c in out}) == len(out)
    assert {"captions-are-used", "grounded-v-cond-over-init-refer"} <= {c["id"] for c in out if c["kind"] == "control"}
    for c in out:
        assert set(c) >= {"id", "kind", "claim", "paper_source", "measure", "effect", "verdict", "reason", "gate", "mdd"}
        assert set(c["effect"]) == {"mean", "ci95", "n"} and c["effect"]["n"] > 0
        assert (c["gate"] is not None) == (c["task"] in ("grasp", "refer"))
        assert c["mdd"] == effects.detectable(c["effect"])
        assert (c["verdict"], c["reason"]) == effects.verdict(c["effect"], c["paper_effect"],
                                                              c["gate"] and c["gate"]["sensitive"])
        # the synthetic results favour every claim: each is reproduced where the instrument could see it
        assert c["verdict"] == "reproduced" or (c["verdict"] == "untestable" and c["mdd"] > c["paper_effect"]), c
    assert sum(c["verdict"] == "reproduced" for c in out) >= 15
    json.dumps(out, allow_nan=False)


def _write_row(folder, row):
    folder.mkdir(parents=True, exist_ok=True)
    for name in ("metrics", "details", "items"):
        (folder / f"{name}.json").write_text(json.dumps(row[name]))


def _with_metrics(row, metrics):
    return {**row, "metrics": {m: {"mean": 0.5, "ci95": [0.4, 0.6], "n": 5} for m in metrics}}


def _results_tree(tmp_path):
    """runs/, res/ and base/ of a synthetic claims run: every model's init evaluated, and
    probe-short's init the same bytes as v-cond's."""
    from safetensors.numpy import save_file

    from experiments.claims.report import CONTROL, IMITATE, MODELS, PROBES
    runs, res, base, cal = tmp_path / "runs", tmp_path / "res", tmp_path / "base", tmp_path / "cal"
    synth = Synthetic()
    for m in {*MODELS, *PROBES}:
        (runs / m / "csv").mkdir(parents=True)
        for w_, scale in (("init", 1.0), ("export", 1.1)):
            (runs / m / w_).mkdir()
            seed = zlib.crc32(("v-cond" if m == "probe-short" else m).encode())
            weights = np.random.default_rng(seed).standard_normal((4, 4)).astype(np.float32) * scale
            save_file({"w": weights}, str(runs / m / w_ / "model.safetensors"))
        with open(runs / m / "csv" / "metrics.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["epoch", "step", "train/recon_step", "train/lm_step", "train/mlm_step"])
            for s, v in zip(*synth.curve(m, "train/recon_step")):
                w.writerow([0, s, v, v, synth.curve(m, "train/mlm_step")[1][s // 10 - 1]])
        (runs / m / "metrics.json").write_text(json.dumps({"steps": 1280, "val/recon": 0.5,
                                                           "val_batches/recon": synth.val_batches(m).tolist()}))
        for task, metric in (("grasp", "top1_pct"), ("refer", "acc")):
            for w_ in ("export", "init"):
                _write_row(res / task / w_ / m, _with_metrics(synth.row(task, m, w_), [metric]))
    for task, metric, names in (("grasp", "top1_pct", ["oracle", "random", "pixels", "prior", "chance"]),
                                ("refer", "acc", ["oracle", "random", "pixels", "random-object", "newest-object"]),
                                ("imitate", "credit", ["oracle", "random"])):
        for b in names:
            row = _counts_row(0.5, groups=400) if task != "imitate" else _values_row(0.5)
            _write_row(base / task / b, _with_metrics(row, [metric]))
    for task, gates in (("grasp", ("top1_pct", "probe_top1_pct")), ("refer", ("acc",))):
        (cal / task).mkdir(parents=True)
        (cal / task / "metrics.json").write_text(json.dumps({"checks": {"sensitive": True, "metric": gates[0], "gate": {
            g: {"sensitive": True} for g in gates}}, "detectable": {"difference": 0.05}}))
    for name in (*CONTROL, "oracle", "random"):
        _write_row(res / "control" / name, _with_metrics(synth.row("control", name), ["success"]))
    for name in IMITATE:
        _write_row(res / "imitate" / name, _with_metrics(_values_row(0.5), ["credit"]))
    scorers = {n: synth.scorer(n) for n in ("v-gen", "r-r3m-vit", "oracle", "random", "time")}
    (res / "intent").mkdir(parents=True)
    (res / "intent" / "metrics.json").write_text(json.dumps({n: _with_metrics(r, ["contrast", "spearman"])["metrics"]
                                                             for n, r in scorers.items()}))
    (res / "intent" / "details.json").write_text(json.dumps({"models": {n: {} for n in scorers}}))
    (res / "intent" / "items.json").write_text(json.dumps({n: r["items"] for n, r in scorers.items()}))
    clips, refer = tmp_path / "clips", tmp_path / "refer"
    clips.mkdir()
    refer.mkdir()
    listing = [{"id": "1", "label": "Pushing the small red box to the left of the blue ball",
                "template": "Pushing [something] to the left of [something]"},
               {"id": "2", "label": "Opening a drawer", "template": "Opening [something]"}]
    for split in ("train", "validation"):
        (clips / f"something-something-v2-{split}.json").write_text(json.dumps(listing))
    for split in ("train", "val", "test"):
        (refer / f"{split}_expressions.json").write_text(json.dumps({"0": {"sentence": "the red box left of the ball"}}))
    return Results(runs, res, base, cal, clips, refer)


def test_build_writes_claims_report_and_figures_from_a_results_tree(tmp_path):
    from experiments.claims.report import build
    out = tmp_path / "out"
    claims = build(_results_tree(tmp_path), out, "header line")
    assert json.loads((out / "claims.json").read_text()) == claims
    text = (out / "report.md").read_text()
    assert "header line" in text and all(f"`{c['id']}`" in text for c in claims)
    assert "low > 0" in text and "high < E" in text and "MDD > E" in text   # the verdict rule is written out
    assert "use **6 of the 6 words** of the refer proxy's expressions" in text
    assert "Train and validation clips: 2 Meta-World (1 distinct captions) and 2 grounded" in text
    assert "- v-cond: training reconstruction fell from" in text and "their initial norm" in text
    assert "`grounded-v-cond-over-init-refer`: 0.5" not in text          # the effect, not a row mean
    against = text.split("## Did training beat the frozen random network?")[1]
    assert against.lstrip().startswith("**0 of 4 trained intervals")     # every synthetic row is 0.5 [0.4, 0.6]
    assert "- probe-wide (1280 steps, val recon 0.5000): grasp " in against
    for fig in ("reconstruction", "language", "grasp", "refer", "control", "imitate", "intent"):
        assert (out / "figures" / f"{fig}.png").stat().st_size > 1000


def test_report_reads_only_the_listed_initialisations_and_reuses_a_checked_shared_one(tmp_path):
    from experiments.claims.__main__ import main
    from experiments.claims.report import MODELS
    results, out = _results_tree(tmp_path), tmp_path / "out"
    for task in ("grasp", "refer"):
        for m in MODELS:
            if m not in ("v-cond", "r-mvp"):
                shutil.rmtree(results.results / task / "init" / m)
        shutil.rmtree(results.results / task / "init" / "probe-short")      # stands in: v-cond's
    params = tmp_path / "params.yaml"
    params.write_text("claims_eval:\n  init: [v-cond, r-mvp]\n")
    argv = ["--runs", str(results.runs), "--results", str(results.results), "--baselines", str(results.baselines),
            "--calibrations", str(results.calibrations), "--clips", str(results.clips), "--refer", str(results.refer),
            "--out", str(out), "--params", str(params)]
    assert main(argv) == 0
    text = (out / "report.md").read_text()
    grasp = text.split("## grasp: trained vs own initialisation")[1]
    vdual = next(line for line in grasp.splitlines() if line.startswith("| v-dual |"))
    assert [c.strip() for c in vdual.split("|")[2:6]][1:3] == ["–", "–"]   # no own init, no trained - init
    assert main(argv[:-2]) == 2                        # default: all seven, and v-dual's init is missing
    (results.runs / "probe-short" / "init" / "model.safetensors").write_bytes(b"other")
    assert main(argv) == 2                             # a probe init that is not v-cond's is not reused


def test_a_run_of_grasp_and_refer_alone_judges_only_their_claims_and_names_the_rest(tmp_path):
    """claims-gpu evaluates grasp and refer only, without the probe: the other claims are left out of
    claims.json (never judged on missing data) and named in the report."""
    from experiments.claims.__main__ import main
    from experiments.claims.report import PROBES
    results, out = _results_tree(tmp_path), tmp_path / "out"
    for task in ("control", "imitate", "intent"):
        shutil.rmtree(results.results / task)
    for p in PROBES[::2]:                                  # the probe runs (v-cond is a model too)
        shutil.rmtree(results.runs / p)
    common = ["--runs", str(results.runs), "--results", str(results.results), "--baselines", str(results.baselines),
              "--calibrations", str(results.calibrations), "--clips", str(results.clips), "--refer", str(results.refer),
              "--out", str(out), "--probes", "--batch", "128"]
    assert main([*common, "--tasks", "grasp", "refer"]) == 0
    ids = [c["id"] for c in json.loads((out / "claims.json").read_text())]
    assert ids == [c.id for c in CLAIMS if c.task in ("pretrain", "grasp", "refer")]
    assert {c.task for c in CLAIMS} == {"pretrain", "grasp", "refer", "control", "intent"}
    text = (out / "report.md").read_text()
    assert "`v-gen-intent-over-r-r3m`" in text.split("Not run here")[1].split("\n")[0]
    assert "Scaling probe" not in text and "## control" not in text
    assert "| v-cond | 1280 | 163840 |" in text                      # examples = steps x the given batch
    assert main(common) == 2                                            # all tasks asked for: control is missing
    assert main([*common, "--tasks", "grasp", "push"]) == 2             # not a task


def _m(lo, hi):
    return {"mean": (lo + hi) / 2, "ci95": [lo, hi], "n": 2}


def test_against_random_counts_intervals_wholly_above_and_reads_the_probe():
    from experiments.claims.report import _against_random
    rows = {"grasp": {"random": {"metrics": {"top1_pct": _m(0.18, 0.24)}},
                      "v-cond": {"metrics": {"top1_pct": _m(0.25, 0.30)}},
                      "r-mvp": {"metrics": {"top1_pct": _m(0.20, 0.26)}}}}     # overlaps: not above
    probe = {"probe-short": {"metrics": {"steps": 128, "val/recon": 0.9}, "grasp": (None, None, _m(-0.05, 0.01)),
                             "refer": (None, None, _m(-0.01, 0.02))},
             "v-cond": {"metrics": {"steps": 1280, "val/recon": 0.6}, "grasp": (None, None, _m(-0.03, 0.02)),
                        "refer": (None, None, _m(-0.02, 0.01))}}
    text = "\n".join(_against_random(rows, ("v-cond", "r-mvp"), probe))
    assert text.startswith("**1 of 2 trained intervals lie wholly above")
    assert "v-cond 0.275 [0.250, 0.300] against the random network's 0.210 [0.180, 0.240]: above it." in text
    assert "r-mvp 0.230 [0.200, 0.260] against the random network's 0.210 [0.180, 0.240]: not above it." in text
    assert "At no probed setting (128 to 1280 steps, validation reconstruction 0.9000 down to 0.6000)" in text
    probe["v-cond"]["refer"] = (None, None, _m(0.01, 0.05))
    text = "\n".join(_against_random(rows, ("v-cond", "r-mvp"), probe))
    assert "Trained beat its own initialisation at: v-cond on refer." in text and "At no probed" not in text
    rows["grasp"]["r-mvp"]["metrics"]["top1_pct"] = _m(0.25, 0.27)
    text = "\n".join(_against_random(rows, ("v-cond", "r-mvp"), probe))
    assert text.startswith("**2 of 2") and "scaling probe" not in text      # nothing to explain
    assert _against_random({}, ("v-cond",), probe) == []                     # grasp and refer did not run
