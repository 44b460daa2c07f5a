"""claims-gpu's parts that run here (experiments/claims-gpu): the OpenCV stand-in for PyAV against
PyAV itself, the packed language model against the bundled one, the GPU plug-in's contract, the
carry-limit check, and (opt-in, CLAIMS_GPU_SMOKE_TEST=1, ~5 min) run.sh end to end at toy size."""
import json
import os
import shutil
import subprocess
import sys
from importlib.util import module_from_spec, spec_from_file_location
from pathlib import Path

import cv2
import numpy as np
import pyarrow.parquet as pq
import pytest
import torch

from pipeline.tario import read_at

ROOT = Path(__file__).resolve().parents[1]
HERE = ROOT / "experiments" / "claims-gpu"


def _module(name: str):
    spec = spec_from_file_location(f"claims_gpu_{name}", HERE / f"{name}.py")
    mod = module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _env(**extra) -> dict:
    return {**os.environ, "VOLTRON_PYAV": "opencv_av", "PYTHONPATH": os.pathsep.join([str(HERE), str(ROOT)]), **extra}


def _frames(manifests: Path, shards: Path) -> dict[tuple[str, int], np.ndarray]:
    out = {}
    for r in pq.read_table(manifests / "frames.parquet").to_pylist():
        with open(shards / r["shard"], "rb") as f:
            data = read_at(f, r["offset"], r["size"])
        out[r["id"], r["frame"]] = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    return out


def test_the_stand_in_is_what_video_decodes_with_on_the_gpu_path_and_never_av():
    code = "import av; from pipeline.video import av as used; print(used.__version__, av.__version__)"
    used, real = subprocess.run([sys.executable, "-c", code], env=_env(), cwd=ROOT,
                                capture_output=True, text=True, check=True).stdout.split()
    assert used == "0+opencv-shim"
    assert real != used            # `import av` is PyAV itself, whatever is on the path


def test_opencv_decodes_the_frames_pyav_does(built, tmp_path):
    """The decode stage through the shim keeps every clip and frame PyAV's run keeps; pixels differ
    by at most the rounding of another YUV->BGR conversion, then JPEG."""
    root, manifests, shards = built
    m = tmp_path / "manifests"
    m.mkdir()
    for f in ("clips.parquet", "rejects.parquet"):
        shutil.copyfile(manifests / f, m / f)
    subprocess.run([sys.executable, "-m", "pipeline", "decode", "--root", str(root), "--manifests", str(m),
                    "--shards", str(tmp_path / "shards"), "--clips-per-shard", "4"], cwd=ROOT, env=_env(),
                   check=True, capture_output=True)
    ours, theirs = _frames(m, tmp_path / "shards"), _frames(manifests, shards)
    assert ours.keys() == theirs.keys() and len(ours) > 50
    diff = np.array([np.abs(ours[k].astype(int) - theirs[k].astype(int)).mean() for k in ours])
    print("shim-vs-pyav mean abs diff per frame: max", diff.max(), "mean", diff.mean())
    assert diff.max() < 3.0, diff.max()
    rejects = pq.read_table(m / "decode-rejects.parquet").num_rows
    assert rejects == pq.read_table(manifests / "decode-rejects.parquet").num_rows


def _refer(folder: Path, sentences: list[str]) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for k, split in enumerate(("train", "val", "test")):
        recs = {f"{split}{i}": {"sentence": s} for i, s in enumerate(sentences[k::3])}
        (folder / f"{split}_expressions.json").write_text(json.dumps(recs))
    return folder


def test_packed_language_model_gives_the_bundled_ones_features_on_its_texts(built, tmp_path):
    from transformers import AutoTokenizer

    from pipeline.language import FrozenLanguageModel, vocabulary_digest
    lm = _module("lm")
    _, manifests, _ = built
    refer = _refer(tmp_path / "refer", ["the red mug on the left", "bowl behind the banana", "the small green box"])
    info = lm.pack(manifests, refer, tmp_path / "lm.safetensors")
    assert info["rows"] < 400 and info["bytes"] < 24 * 2**20          # vs 83.5 MB for the packaged model
    folder = tmp_path / "lm"
    lm.expand(tmp_path / "lm.safetensors", folder)
    ours, theirs = FrozenLanguageModel(str(folder)), FrozenLanguageModel("minilm")
    assert vocabulary_digest(str(folder)) == vocabulary_digest("minilm")
    ids = torch.tensor(pq.read_table(manifests / "captions.parquet").column("input_ids").to_pylist()[:8])
    tok = AutoTokenizer.from_pretrained(str(folder))
    enc = tok(["the red mug on the left", "picking something up"], padding="max_length", max_length=20,
              return_tensors="pt")
    for i, mask in ((ids, (ids != 0).long()), (enc["input_ids"], enc["attention_mask"])):
        a, b = ours(i, mask), theirs(i, mask)
        cos = torch.nn.functional.cosine_similarity(a, b, dim=-1)[mask.bool()]
        assert cos.min() > 0.999, cos.min()                            # fp16 weights, fp32 arithmetic
        assert torch.allclose(ours.embed(i), theirs.embed(i), atol=2e-2)
    assert lm.check(folder, manifests, refer) == []
    _refer(refer, ["the red mug on the left", "a xylophone near the zebra"])
    assert lm.check(folder, manifests, refer)                          # a dropped row would be hit
    r = subprocess.run([sys.executable, str(HERE / "lm.py"), "check", str(folder), "--manifests", str(manifests),
                        "--refer", str(refer)], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.startswith("error: ") and len(r.stderr.strip().splitlines()) == 1


def test_gpu_plugin_meets_the_featurizer_contract_and_changes_nothing_on_the_cpu(monkeypatch):
    from eval.featurizer import random_featurizer
    from eval.plugins import load_plugin
    monkeypatch.syspath_prepend(str(HERE))
    monkeypatch.setenv("CLAIMS_GPU_MODEL", "random")
    monkeypatch.setenv("CLAIMS_GPU_DEVICE", "cpu")
    f, ref = load_plugin("gpu_featurizer:from_env"), random_featurizer(0)
    x = ref.preprocess(torch.randint(0, 255, (2, 3, 224, 224), dtype=torch.uint8))
    a, b = f(x, ["pick up the cup", "open the drawer"]), ref(x, ["pick up the cup", "open the drawer"])
    assert torch.equal(a.tokens, b.tokens) and torch.equal(a.mask, b.mask) and a.grid == b.grid
    assert f.identity == ref.identity + "|cpu" and f.embed_dim == ref.embed_dim
    monkeypatch.delenv("CLAIMS_GPU_MODEL")
    with pytest.raises(ValueError, match="CLAIMS_GPU_MODEL"):
        _module("gpu_featurizer").from_env()


def _claims_like(root: Path, n: int) -> Path:
    from synth import make_dataset
    make_dataset(root, n_train=n - 2, n_val=2, n_test=0)
    return root


@pytest.mark.slow       # ingest + tokenize of a packed subset: ~12 s
def test_pack_takes_a_spread_subset_and_refuses_what_would_not_travel(built, tmp_path):
    pack = _module("pack")
    src = _claims_like(tmp_path / "src", 10)
    counts = pack.subset(src, tmp_path / "clips", 5)
    assert sum(counts.values()) == 5 and counts["validation"] == 1
    kept = json.loads((tmp_path / "clips" / "something-something-v2-train.json").read_text())
    assert [k["id"] for k in kept] == ["1000", "1002", "1004", "1006"]
    assert len(list((tmp_path / "clips" / "20bn-something-something-v2").glob("*.webm"))) == 5
    with pytest.raises(pack.PackError, match="has 10 clips"):
        pack.subset(src, tmp_path / "clips", 11)
    refer = _refer(tmp_path / "refer", ["the red mug", "a bowl", "the box"])
    argv = ["--from", str(src), "--refer", str(refer), "--out", str(tmp_path / "carry"), "--clips", "6"]
    assert pack.main(argv) == 0
    m = tmp_path / "carry" / "manifests"
    assert pq.read_table(m / "clips.parquet").num_rows == 6 and (m / "captions.parquet").is_file()
    pack.LIMIT = 1 * 2**20                                              # the packed LM alone is more
    assert pack.main(argv) == 2


@pytest.mark.skipif(os.environ.get("CLAIMS_GPU_SMOKE_TEST") != "1", reason="opt-in: CLAIMS_GPU_SMOKE_TEST=1 (~5 min)")
@pytest.mark.timeout(1800)
def test_run_sh_end_to_end_at_toy_size(tmp_path):
    """pack.py then run.sh with CLAIMS_GPU_SMOKE=1 in a copy of the repository: every step of the GPU
    run, on the CPU, through opencv_av and the packed model, to a report with grasp and refer claims."""
    repo = tmp_path / "repo"
    subprocess.run(["git", "clone", "-q", str(ROOT), str(repo)], check=True)
    for rel in ("experiments/claims-gpu", "experiments/claims"):               # the working tree's, committed or not
        shutil.rmtree(repo / rel, ignore_errors=True)
        shutil.copytree(ROOT / rel, repo / rel)
    src = _claims_like(tmp_path / "src", 12)
    env = {**os.environ, "PYTHONPATH": str(repo)}
    subprocess.run([sys.executable, "-m", "pipeline", "proxy-refer", "--out", str(tmp_path / "refer"), "--sequences", "3",
                    "--seed", "0"], cwd=repo, env=env, check=True, capture_output=True)
    subprocess.run([sys.executable, "experiments/claims-gpu/pack.py", "--from", str(src), "--refer",
                    str(tmp_path / "refer"), "--clips", "12"], cwd=repo, env=env, check=True, capture_output=True)
    r = subprocess.run(["bash", "experiments/claims-gpu/run.sh"], cwd=repo, capture_output=True, text=True,
                       env={**env, "CLAIMS_GPU_SMOKE": "1", "OUT": str(tmp_path / "out"),
                            "CLAIMS_GPU_SITE": str(tmp_path / "site")})
    assert r.returncode == 0, r.stderr[-3000:]
    claims = json.loads((tmp_path / "out" / "claims.json").read_text())
    from experiments.claims.catalog import CLAIMS
    judged = [c.id for c in CLAIMS if c.task in ("pretrain", "grasp", "refer")]      # the catalogue's, controls too
    assert [c["id"] for c in claims] == judged and len(judged) == 14
    assert all(c["gate"]["sensitive"] for c in claims if c["task"] in ("grasp", "refer"))   # the committed gates
    assert not any(c["id"].endswith("-control") for c in claims)
    assert "SMOKE" in (tmp_path / "out" / "report.md").read_text()
    assert (tmp_path / "out" / "claims-gpu.tar.gz").stat().st_size > 0
