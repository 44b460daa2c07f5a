"""The evaluation's CPU precision: `auto` is bf16 autocast only where the CPU does bf16 arithmetic in
hardware (AVX512-BF16 or AMX), fp32 elsewhere.

Without those instructions PyTorch emulates bf16 matrix products: on an AVX2-only EPYC a 1024^3
bf16 product ran at 0.8 GFLOP/s against 73 for fp32, and the sample profile's grasp oracle took
10.5 min under bf16 against 2.2 min in fp32. The resolved value is what the config (details.json)
records, so a result says which precision made it.
"""
from __future__ import annotations

import torch

CHOICES = ("auto", "fp32", "bf16")


def native_bf16() -> bool:
    """True when this CPU has bf16 dot-product instructions (AVX512-BF16 or AMX tiles)."""
    return bool(torch.cpu._is_avx512_bf16_supported() or torch.cpu._is_amx_tile_supported())


def resolve(precision: str) -> str:
    """`fp32` or `bf16` for a requested `precision` (one of CHOICES)."""
    if precision not in CHOICES:
        raise ValueError(f"unknown precision {precision!r}; choose from {', '.join(CHOICES)}")
    if precision == "auto":
        return "bf16" if native_bf16() else "fp32"
    return precision
