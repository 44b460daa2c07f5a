"""benchmarks/gpu_step.py, the prepared device check, in the CPU mode CI runs: every preset takes a
timed training step on synthetic batches shaped as the data module's, and bad input is one line, exit 2."""
import importlib.util
import json
from pathlib import Path

import pytest
import torch

from models.config import PRESETS

spec = importlib.util.spec_from_file_location("gpu_step", Path(__file__).resolve().parents[1] / "benchmarks" / "gpu_step.py")
gpu_step = importlib.util.module_from_spec(spec)
spec.loader.exec_module(gpu_step)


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
                                           (["--device", "bogus"], "--device bogus")])
def test_bad_input_is_one_line_and_exit_2(argv, message, capsys):
    assert gpu_step.main(["--size", "tiny", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and message in err and "\n" not in err
