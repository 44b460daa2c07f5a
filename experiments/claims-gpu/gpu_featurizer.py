"""`--model gpu_featurizer:from_env`: a trained claims-gpu model as an evaluation plug-in (eval/plugins.py)
whose frozen forward pass runs on the GPU, under bf16 autocast; the heads still train on the CPU.

`python -m eval` runs its featurizers on the CPU, where the feature pass of nine ViT-S evaluations
would take most of the GPU machine's time. The weights come from `$CLAIMS_GPU_MODEL` (an export
folder, or `random`), and `$CLAIMS_GPU_DEVICE` names the device (default: cuda when there is one).
The identity is the export's own plus the device and precision, so the feature cache never mixes
these features with CPU ones.
"""
from __future__ import annotations

import dataclasses
import os

import torch

from eval.featurizer import load_featurizer


class DeviceFeaturizer:
    """Any featurizer, run on `device`: inputs moved there, features returned to the CPU in fp32."""

    def __init__(self, inner, device: str, bf16: bool):
        self.inner, self.device, self.bf16 = inner, torch.device(device), bf16
        inner.model.to(self.device)
        for name in ("embed_dim", "n_heads", "n_frames", "accepts_language", "name", "resolution"):
            if hasattr(inner, name):
                setattr(self, name, getattr(inner, name))
        self.identity = f"{inner.identity}|{self.device.type}{'-bf16' if bf16 else ''}"

    def preprocess(self, images: torch.Tensor) -> torch.Tensor:
        return self.inner.preprocess(images)

    @torch.no_grad()
    def __call__(self, x: torch.Tensor, language=None):
        with torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=self.bf16):
            enc = self.inner(x.to(self.device, non_blocking=True), language)
        return dataclasses.replace(enc, tokens=enc.tokens.float().cpu(), mask=enc.mask.cpu())


def from_env() -> DeviceFeaturizer:
    spec = os.environ.get("CLAIMS_GPU_MODEL")
    if not spec:
        raise ValueError("set CLAIMS_GPU_MODEL to the export folder to evaluate (or random)")
    device = os.environ.get("CLAIMS_GPU_DEVICE") or ("cuda" if torch.cuda.is_available() else "cpu")
    return DeviceFeaturizer(load_featurizer(spec), device, bf16=device.startswith("cuda"))
