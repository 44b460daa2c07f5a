"""The DVC pipeline end to end on a tiny configuration, run once per session (`tiny_repro`) for every
test here: every stage runs, a second `dvc repro` is a no-op and `dvc plots show` renders offline
(the default tier); a fresh clone at another path reproduces it to the byte (`git status` clean, the
same `dvc.lock`), and pointing `data.root` at another Sth-Sth folder is all it takes to switch
datasets, with `dvc metrics diff HEAD~1` after the commit (the slow tier, `./dev test --all`)."""
import csv
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from synth import make_dataset

REPO = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.timeout(1200)     # the tiny repro, a clone's, a partial one


def sh(cwd: Path, *args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}"}
    p = subprocess.run(list(args), cwd=cwd, env=env, capture_output=True, text=True)
    assert p.returncode == 0, f"{args} failed:\n{p.stdout}\n{p.stderr}"
    return p


def project(tmp_path) -> Path:
    work = tmp_path / "proj"
    work.mkdir()
    for name in ("dvc.yaml", "params.yaml", ".dvcignore", ".gitignore"):
        shutil.copy(REPO / name, work / name)
    for package in ("pipeline", "models", "train", "eval"):
        shutil.copytree(REPO / package, work / package, ignore=shutil.ignore_patterns("__pycache__"))
    sh(work, "git", "init", "-q")
    sh(work, sys.executable, "-m", "dvc", "init", "-q")
    shutil.copytree(REPO / ".dvc" / "plots", work / ".dvc" / "plots")      # the offline page and by-model template
    shutil.copy(REPO / ".dvc" / "config", work / ".dvc" / "config")
    sh(work, sys.executable, "-m", "dvc", "config", "core.analytics", "false")
    return work


def commit(work: Path, message: str) -> None:
    sh(work, "git", "add", "-A")
    sh(work, "git", "-c", "user.name=test", "-c", "user.email=test@example.org", "commit", "-q", "-m", message)


def set_params(work: Path, **changes) -> None:
    """set_params(work, index__epochs=2, proxy__grasp__n_train=7): `__` separates nested keys."""
    p = yaml.safe_load((work / "params.yaml").read_text())
    for key, value in changes.items():
        *path, name = key.split("__")
        node = p
        for k in path:
            node = node[k]
        node[name] = value
    (work / "params.yaml").write_text(yaml.safe_dump(p))


@pytest.fixture(scope="session")
def tiny_repro(tmp_path_factory, request) -> tuple[Path, str, subprocess.Popen | None]:
    """The tiny configuration committed and reproduced once: (project folder, `dvc repro`'s output, and
    with --all the `dvc repro` of a fresh clone at another path, run beside it)."""
    work = project(tmp_path_factory.mktemp("dvc"))
    set_params(work, sample__clips=8, index__epochs=2, decode__clips_per_shard=2,
               pretrain__models=["v-gen", "r-r3m-vit"],                    # the two the intent stage scores
               episodic__models=["v-gen"],                                 # (first, current) frame pairs
               episodic__baselines=["oracle"],          # a random network is a featurizer like v-gen's: no new path
               proxy__grasp__n_train=7, proxy__grasp__n_test=2, proxy__grasp__n_shift=2, proxy__refer__sequences=3,
               evaluate__models=["v-gen", "r-r3m-vit"], evaluate__released=["r-r3m-vit"], evaluate__seeds=2,
               evaluate__baselines__grasp=["oracle", "random", "prior"], evaluate__baselines__refer=["oracle", "random", "random-object"],
               calibrate__seeds=1, calibrate__noise="1",   # oracle and random reused from the baseline runs
               episodic__blind="v-gen",
               episodic__control_args="--tasks button-press-topdown --demos-per-task 2 --steps 20 "
                                      "--eval-every 20 --episodes 1 --resolution 64 --seeds 0 1",
               episodic__imitate_args="--tasks drawer-open drawer-close --demos-per-task 2 --episodes 1 "
                                      "--steps 20 --max-keyframes 2 --resolution 64 --seeds 0 1",
               intent__models="runs/v-gen/export,oracle,random,time")
    recipe = work / "train" / "configs" / "r-r3m-vit.yaml"         # 6 training clips: batches of 4
    cfg = yaml.safe_load(recipe.read_text())
    cfg["data"] = {**cfg.get("data", {}), "batch_size": 4}
    recipe.write_text(yaml.safe_dump(cfg))
    base = work / "train" / "configs" / "base.yaml"                # a logged row every step: train curves
    base.write_text(base.read_text().replace("log_every_n_steps: 5", "log_every_n_steps: 1"))
    stages = work / "dvc.yaml"           # 2 intent episodes a task, not the profile's 8: rendering them was a third of the test
    text = stages.read_text()
    assert text.count("--out results/eval/intent") == 1
    text = text.replace("--out results/eval/intent", "--episodes 2 --out results/eval/intent")
    # the 2 seeds of each grasp/refer/control stage in-process: a worker pool's start-up costs more than tiny seeds
    # (the same bytes on any worker count: test_eval_harness, test_eval_control_bc); data and proxy stages keep 2
    heads = "--workers ${workers} --cache ${evaluate.cache}"
    assert text.count(heads) == 4       # evaluate's (evaluate-released merges it), baseline-grasp's (baseline-refer's),
                                        # control's and control-baseline's
    stages.write_text(text.replace(heads, "--workers 1 --cache ${evaluate.cache}"))
    commit(work, "code")
    beside = None
    if request.config.getoption("--all"):
        clone = work.parent / "elsewhere" / "clone"
        clone.parent.mkdir()
        sh(work.parent, "git", "clone", "-q", str(work), str(clone))
        env = {**os.environ, "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}"}
        beside = subprocess.Popen([*DVC, "repro"], cwd=clone, env=env, stdout=subprocess.PIPE,
                                  stderr=subprocess.STDOUT, text=True)
    return work, sh(work, *DVC, "repro").stdout, beside


DVC = (sys.executable, "-m", "dvc")


def test_every_stage_runs_and_a_second_repro_is_a_noop(tiny_repro):
    work, out, _ = tiny_repro
    for stage in ("sample", "ingest", "decode", "index", "tokenize", "embed", "pretrain@v-gen", "proxy-grasp",
                  "proxy-refer", "evaluate@v-gen-grasp", "evaluate@r-r3m-vit-refer", "evaluate-released@r-r3m-vit-grasp",
                  "baseline-grasp@oracle", "baseline-grasp@prior", "baseline-refer@random-object", "evaluate-blind@v-gen-refer", "calibrate@grasp",
                  "calibrate@refer", "report", "intent", "control@v-gen", "control-baseline@oracle",
                  "imitate@v-gen", "imitate-baseline@oracle", "imitate-blind"):
        assert f"Running stage '{stage}'" in out
    assert (work / "manifests" / "index" / "epoch-001.parquet").is_file()
    assert sorted(p.name for p in (work / "shards").glob("*.tar"))[0] == "frames-000000.tar"
    assert (work / "runs" / "v-gen" / "export" / "model.safetensors").is_file()
    shown = sh(work, *DVC, "metrics", "show").stdout
    assert "runs/v-gen/metrics.json" in shown and "results/eval/grasp/v-gen/metrics.json" in shown
    assert "acc.mean" in shown and "top1_pct.mean" in shown and "probe_shift_top1_pct.mean" in shown and "v-gen.contrast.mean" in shown
    report = json.loads((work / "results" / "report.json").read_text())
    assert set(report["grasp"]) == {"v-gen", "r-r3m-vit", "r-r3m-vit-released", "oracle", "random", "prior"}
    assert set(report["refer"]) == {"v-gen", "r-r3m-vit", "r-r3m-vit-released", "v-gen-blind", "r-r3m-vit-blind",
                                    "oracle", "random", "random-object"}
    assert set(report["control"]) == {"v-gen", "oracle"}
    assert set(report["imitate"]) == {"v-gen", "oracle", "language-blind"}
    assert set(report["intent"]) == {"v-gen", "oracle", "random", "time"}
    seeds = {"grasp": 2, "refer": 2, "control": 2, "imitate": 2}
    one_fit = lambda t, r, m: t == "grasp" and m.startswith("probe") and r not in ("prior", "chance")  # noqa: E731
    assert all(v["n"] == (1 if one_fit(t, r, m) else seeds[t]) for t, rows in report.items() if t in seeds
               for r, row in rows.items() for m, v in row.items())     # the probe is one fit; baselines have seeds
    assert "results/eval/control/v-gen/metrics.json" in shown and "success.mean" in shown
    assert "results/eval/imitate/oracle/metrics.json" in shown and "distractor_credit" in shown
    assert json.loads((work / "results" / "eval" / "control" / "v-gen" / "details.json").read_text())["language"] is None
    assert (work / "results" / "eval" / "intent" / "plots" / "scores-oracle.png").stat().st_size > 0
    again = sh(work, *DVC, "repro").stdout
    assert "Running stage" not in again
    assert "up to date" in sh(work, *DVC, "status").stdout.lower()
    check_plots(work)
    check_shards_not_cached(work)


def commit_run(work: Path) -> None:
    """Commit dvc.lock, the metrics and the curves (.gitignore lets git track them), once."""
    if sh(work, "git", "status", "--porcelain").stdout.strip():
        commit(work, "run")
        tracked = sh(work, "git", "ls-files").stdout.split()
        assert "runs/v-gen/metrics.json" in tracked and "results/eval/grasp/v-gen/metrics.json" in tracked
        assert "results/curves/val-loss.csv" in tracked and not any(t.startswith("shards/") for t in tracked)


@pytest.mark.slow
def test_a_fresh_clone_at_another_path_reproduces_every_byte(tiny_repro):
    work, _, beside = tiny_repro
    clone = work.parent / "elsewhere" / "clone"
    log = beside.communicate()[0]
    assert beside.returncode == 0, f"the clone's dvc repro failed:\n{log[-5000:]}"
    commit_run(work)
    # the clone reproduced every tracked output to the byte: what git status finds against the run commit
    changed = set(sh(work, "git", "diff", "--name-only", "HEAD~1", "HEAD").stdout.split())
    assert "dvc.lock" in changed and "runs/v-gen/metrics.json" in changed
    status = sh(clone, "git", "status", "--porcelain", "--untracked-files=all").stdout.splitlines()
    assert {line[3:] for line in status} == changed      # the clone wrote nothing the run commit does not hold
    differing = [f for f in sorted(changed) if (clone / f).read_bytes() != (work / f).read_bytes()]
    assert not differing, f"a fresh clone at another path wrote other bytes: {differing}"
    shutil.rmtree(clone.parent)


@pytest.mark.slow
def test_switching_to_another_dataset_is_a_params_change(tiny_repro):
    """A real download is a params change: point data.root at another Sth-Sth folder."""
    work, _, _ = tiny_repro
    commit_run(work)
    make_dataset(work / "other", n_train=4, n_val=1, n_test=0)
    set_params(work, data__root="other")
    out = sh(work, *DVC, "repro", "evaluate@v-gen-grasp", "pretrain@r-r3m-vit").stdout   # what they need, not all
    assert "Running stage 'ingest'" in out and "Running stage 'sample'" not in out
    assert "Running stage 'pretrain@v-gen'" in out and "Running stage 'evaluate@v-gen-grasp'" in out
    assert "Running stage 'baseline-grasp@oracle'" not in out
    stale = "\n" + sh(work, *DVC, "status").stdout    # the new weights reach every stage that reads them ...
    for stage in ("evaluate@v-gen-refer", "evaluate@r-r3m-vit-grasp", "evaluate-released@r-r3m-vit-refer",
                  "intent", "control@v-gen", "imitate@v-gen", "imitate-blind", "report"):
        assert f"\n{stage}:" in stale, f"{stage} is not stale after switching datasets:{stale}"
    for stage in ("sample", "ingest", "pretrain@v-gen", "evaluate@v-gen-grasp", "proxy-grasp",
                  "baseline-grasp@oracle", "control-baseline@oracle", "calibrate@grasp"):
        assert f"\n{stage}:" not in stale, f"{stage} is stale:{stale}"   # ... and none that does not
    listed = sh(work, sys.executable, "-m", "pipeline", "sql", "--manifests", "manifests", "--format", "csv",
                "SELECT count(*) AS n FROM clips").stdout
    assert listed.split() == ["n", "5"]
    commit(work, "other dataset")
    diff = json.loads(sh(work, *DVC, "metrics", "diff", "HEAD~1", "--json").stdout)
    assert "runs/v-gen/metrics.json" in diff and "runs/r-r3m-vit/metrics.json" in diff       # trained on other clips
    assert diff["runs/v-gen/metrics.json"]["val/loss"]["old"] != diff["runs/v-gen/metrics.json"]["val/loss"]["new"]


def check_plots(work: Path) -> None:
    """One chart per loss term with a line per model, the figures as images, and a page that needs no network."""
    with open(work / "results" / "curves" / "val-loss.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert {r["model"] for r in rows} == {"v-gen", "r-r3m-vit"} and all(float(r["value"]) > 0 for r in rows)
    assert {r["model"] for r in csv.DictReader(open(work / "results" / "curves" / "train-recon.csv"))} == {"v-gen"}
    shown = json.loads(sh(work, sys.executable, "-m", "dvc", "plots", "show", "--json").stdout)["data"]
    assert shown["results/curves/train-loss.csv"][0]["type"] == "vega"
    values = shown["results/curves/train-loss.csv"][0]["content"]["data"]["values"]
    assert {v["model"] for v in values} == {"v-gen", "r-r3m-vit"}
    assert shown["results/eval/intent/plots/scores-v-gen.png"][0]["type"] == "image"
    assert shown["results/report/grasp.png"][0]["type"] == "image"
    page = Path(sh(work, sys.executable, "-m", "dvc", "plots", "show", "-o", str(work.parent / "plots")).stdout
                .strip().splitlines()[-1].removeprefix("file://")).read_text()
    assert "vegaEmbed(" in page and "results/curves/val-loss.csv" in page
    assert not re.search(r"<script[^>]*\bsrc=", page), "the page loads a script from the network"


def check_shards_not_cached(work: Path) -> None:
    """The shards are hashed in dvc.lock but not copied into the cache."""
    lock = yaml.safe_load((work / "dvc.lock").read_text())
    (shards,) = [o for o in lock["stages"]["decode"]["outs"] if o["path"] == "shards"]
    assert shards["md5"].endswith(".dir") and shards["nfiles"] >= 1
    first = hashlib.md5((work / "shards" / "frames-000000.tar").read_bytes()).hexdigest()
    cached = {p.parent.name + p.name for p in (work / ".dvc" / "cache").rglob("*") if p.is_file()}
    assert first not in cached and shards["md5"].removesuffix(".dir") not in cached
