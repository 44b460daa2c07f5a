"""benchmarks/gpu_step.py, the prepared device check, in the CPU mode CI runs: every preset takes a
timed training step on synthetic batches shaped as the data module's, and bad input is one line, exit 2."""
import importlib.util
import json
import os
import subprocess
from pathlib import Path

import pytest
import torch

from models.config import PRESETS

REPO = Path(__file__).resolve().parents[1]
REF_VENV = Path(os.environ.get("VOLTRON_REF_VENV", REPO / ".venv-ref"))
spec = importlib.util.spec_from_file_location("gpu_step", REPO / "benchmarks" / "gpu_step.py")
gpu_step = importlib.util.module_from_spec(spec)
spec.loader.exec_module(gpu_step)


@pytest.mark.slow
def test_every_preset_steps_on_cpu_at_tiny_size(capsys):
    assert gpu_step.main(["--device", "cpu", "--size", "tiny", "--steps", "1"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert list(out["models"]) == list(PRESETS) and len(PRESETS) == 9
    for name, row in out["models"].items():
        assert row["batch"] == 4 and row["examples_per_s"] > 0 and row["tflops_per_s"] > 0, name
        assert row["tokens_per_s"] > row["examples_per_s"] and row["mfu"] is None and row["peak_memory_gb"] > 0


@pytest.mark.parametrize("name", ["v-gen", "r-r3m-vit", "r-m3ae"])
def test_synthetic_batches_have_what_the_data_module_gives(name):
    net = gpu_step.build(name, "tiny", 64)
    batch = gpu_step.synthetic_batch(net, 3, torch.device("cpu"))
    frames = {"v-gen": 2, "r-r3m-vit": 5, "r-m3ae": 1}[name]
    assert batch["frames"].shape == (3, frames, 3, 64, 64)
    assert ("lang_features" in batch) == (name != "r-m3ae")           # M3AE embeds its own text
    assert ("generate" in batch) == (name == "v-gen") and batch["noise"].shape == (3, 16)
    assert torch.isfinite(net(batch, generator=torch.Generator().manual_seed(0))["loss"])


@pytest.mark.parametrize("argv, message", [(["--models", "v-cond,nope"], "--models nope"),
                                           (["--device", "bogus"], "--device bogus"),
                                           (["--device", "cpu", "--reference", "/nonexistent"], "--reference /nonexistent")])
def test_bad_input_is_one_line_and_exit_2(argv, message, capsys):
    assert gpu_step.main(["--size", "tiny", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and message in err and "\n" not in err


@pytest.mark.slow
def test_reference_rows_sit_beside_ours(capsys):
    """--reference: the authors' models at our batch and precision, FLOPs counted the same way."""
    subprocess.run(["bash", str(REPO / "tests/reference/setup_ref_env.sh"), str(REF_VENV)], check=True,
                   capture_output=True)
    argv = ["--device", "cpu", "--size", "paper", "--models", "r-mvp,v-cond,v-cond-nolang", "--batch", "2",
            "--steps", "1", "--warmup", "0", "--precision", "32", "--reference", str(REF_VENV)]
    assert gpu_step.main(argv) == 0
    rows = json.loads(capsys.readouterr().out)["models"]
    assert "reference" not in rows["v-cond-nolang"]                       # voltron-robotics has no such model
    for name in ("r-mvp", "v-cond"):
        ref = rows[name]["reference"]
        assert ref["examples_per_s"] > 0 and ref["tflops_per_s"] > 0 and ref["mfu"] is None, (name, ref)
        assert rows[name]["over_reference"] == pytest.approx(rows[name]["examples_per_s"] / ref["examples_per_s"], rel=1e-2)
    # the same network, the same count, attention included (benchmarks/gpu_step.py cpu_attention_counted), less
    # the one matmul a step ours adds: PyTorch counts the fused kernel's backward recomputing the scores (~1 %)
    mvp, cond = rows["r-mvp"], rows["v-cond"]
    assert mvp["reference"]["gflop_per_example"] < mvp["gflop_per_example"] < 1.02 * mvp["reference"]["gflop_per_example"]
    # V-Cond's reference also runs its DistilBERT forward every step (6 layers of 4 x 768^2 + 2 x 768 x 3072 weights
    # over 20 tokens, 2 FLOPs a weight: 1.70 GFLOP an example); ours reads cached features
    distilbert = 2 * 20 * 6 * (4 * 768**2 + 2 * 768 * 3072) / 1e9
    assert cond["reference"]["gflop_per_example"] - cond["gflop_per_example"] == pytest.approx(distilbert, abs=0.2)
