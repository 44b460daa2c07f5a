"""`--precision auto` (the sample profile's): bf16 only on CPUs with bf16 instructions."""
import pytest
import torch

from eval import precision
from eval.cli import UsageError, build
from eval.driver import head_config


def parsed(task: str, *argv: str):
    return build(task, ["--model", "m", "--data", "d", *argv])[1][1]


def task_config(task: str, cfg):
    return head_config(task, cfg), None


@pytest.mark.parametrize("native, expected", [(True, "bf16"), (False, "fp32")])
def test_auto_follows_the_cpu(monkeypatch, native, expected):
    monkeypatch.setattr(torch.cpu, "_is_avx512_bf16_supported", lambda: native)
    monkeypatch.setattr(torch.cpu, "_is_amx_tile_supported", lambda: False)
    assert precision.resolve("auto") == expected
    for task in ("grasp", "refer"):
        cfg, _ = task_config(task, parsed(task, "--profile", "sample"))
        assert cfg.precision == expected          # what details.json records: never "auto"


def test_amx_alone_counts_as_native(monkeypatch):
    monkeypatch.setattr(torch.cpu, "_is_avx512_bf16_supported", lambda: False)
    monkeypatch.setattr(torch.cpu, "_is_amx_tile_supported", lambda: True)
    assert precision.resolve("auto") == "bf16"


@pytest.mark.parametrize("native", [True, False])
def test_explicit_precision_wins(monkeypatch, native):
    monkeypatch.setattr(precision, "native_bf16", lambda: native)
    for value in ("fp32", "bf16"):
        cfg, _ = task_config("grasp", parsed("grasp", "--profile", "sample", "--precision", value))
        assert cfg.precision == value
    cfg, _ = task_config("grasp", parsed("grasp"))             # the paper profile stays fp32
    assert cfg.precision == "fp32"


def test_unknown_precision_is_refused():
    with pytest.raises(ValueError, match="fp16"):
        precision.resolve("fp16")
    with pytest.raises(UsageError, match="fp16"):
        parsed("grasp", "--precision", "fp16")
