"""Training throughput: examples/s, tokens/s, model TFLOP/s and MFU (Lightning's ThroughputMonitor),
logged to every logger but the CSV, which `dvc plots` hashes (timings differ run to run).

The FLOPs of one training step are counted once, on the first batch, by PyTorch's FlopCounterMode
over the network's forward and backward (matrix products, convolutions and attention from their
shapes: the analytic count, frozen parts without weight gradients); the peak the MFU divides by is
Lightning's table for the device and compute dtype (none on CPU, so no MFU there)."""
from __future__ import annotations

from typing import Any

import torch
from lightning.fabric.utilities.throughput import measure_flops
from lightning.pytorch.callbacks import ThroughputMonitor
from lightning.pytorch.loggers import CSVLogger

NAMES = {"device/samples_per_sec": "examples_per_s", "device/items_per_sec": "tokens_per_s",
         "device/flops_per_sec": "tflops_per_s", "device/mfu": "mfu"}


def batch_size(batch: dict) -> int:
    return batch["frames"].shape[0]


def tokens(batch: dict, patch: int) -> int:
    """Input tokens of a batch: every frame's patches (before masking) plus the caption tokens."""
    b, t, _, h, w = batch["frames"].shape
    text = batch["input_ids"].numel() if "input_ids" in batch else 0
    return b * t * (h // patch) * (w // patch) + text


def step_flops(net: torch.nn.Module, batch: dict, seed: int = 0) -> int:
    """FLOPs of one forward + backward of `net` on `batch`, leaving no trace: compiled blocks run eagerly,
    buffers (batch-norm statistics) are put back and gradients cleared, the draws come from their own
    generator."""
    buffers = {k: v.clone() for k, v in net.named_buffers()}
    with torch.compiler.set_stance("force_eager"):
        flops = measure_flops(net, lambda: net(batch, generator=torch.Generator().manual_seed(seed)),
                              lambda out: out["loss"])
    with torch.no_grad():
        for k, v in net.named_buffers():
            v.copy_(buffers[k])
    net.zero_grad(set_to_none=True)
    return flops


class Throughput(ThroughputMonitor):
    def __init__(self, patch: int, window_size: int = 20):
        super().__init__(batch_size_fn=batch_size, length_fn=lambda b: tokens(b, patch), window_size=window_size)

    def on_train_batch_start(self, trainer, pl_module, batch: Any, batch_idx: int) -> None:
        if getattr(pl_module, "flops_per_batch", None) is None:
            pl_module.flops_per_batch = step_flops(pl_module.net, batch)
            if trainer.is_global_zero:
                print(f"one training step: {pl_module.flops_per_batch / 1e9:.1f} GFLOP (forward + backward of "
                      f"this batch of {batch_size(batch)})", flush=True)

    def _compute(self, trainer, iter_num: int | None = None) -> None:
        if not trainer._logger_connector.should_update_logs or trainer.state.stage.value != "train":
            return
        raw = self._throughputs[trainer.state.stage].compute()
        metrics = {f"train/{NAMES[k]}": v / (1e12 if k.endswith("flops_per_sec") else 1)
                   for k, v in raw.items() if k in NAMES}
        for logger in trainer.loggers:
            if metrics and not isinstance(logger, CSVLogger):
                logger.log_metrics(metrics, step=trainer.global_step)
