"""Random draws from an explicit generator onto any device. A generator lives on one device and CUDA
rejects `torch.rand(..., device="cuda", generator=<CPU generator>)`; the training module's generators
are CPU ones (seeded from (seed, step), so runs resume and match across hardware), so every draw is
made on the generator's device and then moved."""
from __future__ import annotations

import torch


def _where(device, generator: torch.Generator | None):
    return generator.device if generator is not None else device


def rand(*shape: int, device=None, generator: torch.Generator | None = None) -> torch.Tensor:
    """Uniform [0, 1) draws of `shape` on `device`, from `generator` (else torch's global one)."""
    return torch.rand(*shape, device=_where(device, generator), generator=generator).to(device)


def randperm(n: int, device=None, generator: torch.Generator | None = None) -> torch.Tensor:
    """A random permutation of range(n) on `device`, from `generator` (else torch's global one)."""
    return torch.randperm(n, device=_where(device, generator), generator=generator).to(device)
