"""Every entry point answers bad input with one line on stderr naming the problem, and exit status 2:
no traceback (pipeline stages, SQL, training, evaluation, the claims report, demo conversion)."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "HF_HUB_OFFLINE": "1", "TRANSFORMERS_OFFLINE": "1", "PYTHONWARNINGS": "ignore"}


def run(*argv, cwd=REPO):
    return subprocess.run([sys.executable, "-m", *argv], cwd=cwd, capture_output=True, text=True, env=ENV,
                          timeout=300)


@pytest.fixture(scope="module")
def export(tmp_path_factory):
    import models
    from models.config import preset
    out = tmp_path_factory.mktemp("export") / "v-cond"
    models.save(models.build(preset("v-cond", size="tiny", resolution=64)), out)
    return out


def cases(tmp, built, export):
    _, m, s = built
    missing = tmp / "nonexistent"
    return {
        "ingest: no dataset": (["pipeline", "ingest", "--root", str(missing), "--manifests", str(tmp / "m")], "does not exist"),
        "decode: no manifests": (["pipeline", "decode", "--root", str(missing), "--manifests", str(missing),
                                  "--shards", str(tmp / "s")], "clips.parquet"),
        "index: no manifests": (["pipeline", "index", "--manifests", str(missing), "--epochs", "1", "--seed", "0"],
                                "clips.parquet"),
        "tokenize: no manifests": (["pipeline", "tokenize", "--manifests", str(missing)], "clips.parquet"),
        "embed: no captions": (["pipeline", "embed", "--manifests", str(missing)], "captions.parquet"),
        "sql: syntax": (["pipeline", "sql", "--manifests", str(m), "SELEC * FROM clips"], "syntax error"),
        "sql: unknown view": (["pipeline", "sql", "--manifests", str(m), "SELECT * FROM nope"], "available views"),
        "train: unknown model": (["train", "fit", "--config", "train/configs/v-cond.yaml", "--model.model", "nope",
                                  "--data.manifests", str(m), "--data.shards", str(s),
                                  "--trainer.default_root_dir", str(tmp / "run")], "--model.model nope"),
        "train: no features": (["train", "fit", "--config", "train/configs/v-cond.yaml", "--data.manifests",
                                str(missing), "--trainer.default_root_dir", str(tmp / "run2")], "features.safetensors"),
        "eval: unknown model": (["eval", "grasp", "--model", "nosuchmodel", "--data", str(missing),
                                 "--out", str(tmp / "e")], "--model nosuchmodel"),
        "eval: unreadable data": (["eval", "grasp", "--model", str(export), "--data", str(missing),
                                   "--out", str(tmp / "e2")], str(missing)),
        "claims: no runs": (["experiments.claims", "--runs", str(missing), "--results", str(missing), "--out", str(tmp / "c")],
                            "metrics.csv"),
        "demos: not a pickle": (["eval", "convert-demos", str(REPO / "README.md"), str(tmp / "d.npz")],
                                "README.md"),
    }


CASES = ["ingest: no dataset", "decode: no manifests", "index: no manifests", "tokenize: no manifests",
         "embed: no captions", "sql: syntax", "sql: unknown view", "train: unknown model", "train: no features",
         "eval: unknown model", "eval: unreadable data", "claims: no runs", "demos: not a pickle"]


@pytest.mark.parametrize("case", CASES)
def test_bad_input_is_one_error_line_and_exit_2(case, built, export, tmp_path):
    argv, names = cases(tmp_path, built, export)[case]
    p = run(*argv)
    lines = [line for line in p.stderr.strip().splitlines() if line.strip()]
    assert p.returncode == 2, (case, p.stderr[-2000:])
    assert "Traceback" not in p.stderr and lines[-1].startswith("error: "), (case, p.stderr[-2000:])
    assert names in lines[-1], (case, lines[-1])
