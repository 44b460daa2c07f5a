"""Transformer building blocks: the Voltron block (RMSNorm, SwishGLU, LayerScale) and the standard ViT
block (LayerNorm, GELU), both pre-norm, with attention through `attend`: PyTorch's
`F.scaled_dot_product_attention`, except under reduced precision on a CPU, where its kernels are
2-4x slower than plain batched matrix products (benchmarks/model_step_time.py) and `attend` uses those.

Masks. `attention_mask(keep, ...)` builds what every block takes from a [B, N] bool "keep" vector:
by default a real key-padding mask (no query attends to a padded key). With `reference_compat` it
builds the authors' mask instead, which blanks the *query rows* of padded positions (their softmax
becomes uniform over all keys) while valid queries still attend to padded keys -- needed to
reproduce the released weights' features (the authors' `voltron/models/util/transformer.py` reshapes a
[B, N] mask to [B, 1, N, 1]). `Attention` applies that
one by zeroing the blanked queries, not through SDPA: see `Attention.forward`.
"""
from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F


def reference_init(m: nn.Module) -> None:
    """The reference's init pass (use with `module.apply`): Linear Xavier-uniform / zero bias, LayerNorm 1 / 0."""
    if isinstance(m, nn.Linear):
        nn.init.xavier_uniform_(m.weight)
        if m.bias is not None:
            nn.init.zeros_(m.bias)
    elif isinstance(m, nn.LayerNorm):
        nn.init.ones_(m.weight)
        nn.init.zeros_(m.bias)


def attend(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
    """softmax(q k^T / sqrt(d) + mask) v for [B, H, N, d] inputs; `mask` as SDPA's (bool: True = may attend,
    or additive). SDPA everywhere but bf16/fp16 on a CPU (see the module docstring)."""
    if q.device.type != "cpu" or q.dtype not in (torch.bfloat16, torch.float16):
        return F.scaled_dot_product_attention(q, k, v, attn_mask=mask)
    scores = (q * q.shape[-1] ** -0.5) @ k.transpose(-2, -1)
    if mask is not None:
        scores = scores.masked_fill(~mask, float("-inf")) if mask.dtype == torch.bool else scores + mask
    return scores.softmax(-1).to(v.dtype) @ v


class RMSNorm(nn.Module):
    """x / max(||x||_2 / sqrt(D), eps) * g: the reference's form (eps is a floor, not added)."""

    def __init__(self, dim: int, eps: float = 1e-8):
        super().__init__()
        self.scale, self.eps = dim ** -0.5, eps
        self.g = nn.Parameter(torch.ones(dim))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        norm = torch.linalg.vector_norm(x, dim=-1, keepdim=True) * self.scale
        return x / norm.clamp(min=self.eps) * self.g


class SwishGLU(nn.Module):
    """Linear D -> 2H, then value * SiLU(gate) (first half value, second half gate)."""

    def __init__(self, dim: int, hidden: int):
        super().__init__()
        self.project = nn.Linear(dim, 2 * hidden)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        value, gate = self.project(x).chunk(2, dim=-1)
        return value * F.silu(gate)


class LayerScale(nn.Module):
    def __init__(self, dim: int, init: float = 0.1):
        super().__init__()
        self.gamma = nn.Parameter(torch.full((dim,), init))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.gamma


class Attention(nn.Module):
    def __init__(self, dim: int, heads: int):
        super().__init__()
        if dim % heads:
            raise ValueError(f"width {dim} is not divisible by {heads} heads")
        self.heads = heads
        self.qkv = nn.Linear(dim, 3 * dim)
        self.proj = nn.Linear(dim, dim)

    def split_heads(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """[B, N, D] -> q, k, v, each [B, heads, N, D / heads]."""
        B, N, D = x.shape
        return self.qkv(x).view(B, N, 3, self.heads, D // self.heads).permute(2, 0, 3, 1, 4).unbind(0)

    def merge_heads(self, out: torch.Tensor) -> torch.Tensor:
        B, H, N, Dh = out.shape
        return self.proj(out.transpose(1, 2).reshape(B, N, H * Dh))

    def forward(self, x: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        q, k, v = self.split_heads(x)
        if mask is not None and mask.shape[-1] == 1 < mask.shape[-2]:
            # The authors' query-row mask (`attention_mask(..., reference_compat=True)`). They
            # `masked_fill` a blanked row's scores (voltron/models/util/transformer.py, Attention), so
            # the row is uniform over all keys and sends no gradient to q or k. A zero query gives the
            # same row and gradients; an additive dtype-min mask through SDPA gives the same forward but
            # leaks q/k gradients and (CPU, torch 2.13) a wrong value gradient for such rows.
            q, mask = q * mask, None
        return self.merge_heads(attend(q, k, v, mask))


class Block(nn.Module):
    """Pre-norm block. `voltron=True`: RMSNorm + SwishGLU + LayerScale; else LayerNorm + GELU MLP."""

    def __init__(self, dim: int, heads: int, mlp_ratio: float = 4.0, voltron: bool = True):
        super().__init__()
        hidden = int(mlp_ratio * dim)
        self.attn = Attention(dim, heads)
        if voltron:
            self.pre_norm_attn, self.pre_norm_mlp = RMSNorm(dim), RMSNorm(dim)
            self.mlp = nn.Sequential(SwishGLU(dim, hidden), nn.Dropout(0.0), nn.Linear(hidden, dim))
            self.layer_scale_attn, self.layer_scale_mlp = LayerScale(dim), LayerScale(dim)
        else:
            self.pre_norm_attn, self.pre_norm_mlp = nn.LayerNorm(dim, eps=1e-6), nn.LayerNorm(dim, eps=1e-6)
            self.mlp = nn.Sequential(nn.Sequential(nn.Linear(dim, hidden), nn.GELU()), nn.Dropout(0.0),
                                     nn.Linear(hidden, dim))
            self.layer_scale_attn = self.layer_scale_mlp = nn.Identity()

    def forward(self, x: torch.Tensor, mask: torch.Tensor | None = None, words: torch.Tensor | None = None,
                rows: torch.Tensor | None = None):
        """x [B, N, D] under the SDPA `mask`. With `words` [G, L, D] (of batch rows `rows`; None = all B),
        the prefix-LM pattern as two streams: x attends to itself only (no mask), words attend to
        [their row's x; words] under `mask` [G, 1, L, N + L]; returns (x, words). That equals one pass
        over the concatenation with the (N + L)^2 prefix mask, but rows without words cost nothing."""
        if words is not None:
            return self._prefix_lm(x, words, rows, mask)
        x = x + self.layer_scale_attn(self.attn(self.pre_norm_attn(x), mask))
        return self.feed_forward(x)

    def feed_forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.layer_scale_mlp(self.mlp(self.pre_norm_mlp(x)))

    def _prefix_lm(self, prefix: torch.Tensor, words: torch.Tensor, rows: torch.Tensor | None,
                   word_mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        q, k, v = self.attn.split_heads(self.pre_norm_attn(prefix))
        qw, kw, vw = self.attn.split_heads(self.pre_norm_attn(words))
        kp, vp = (k, v) if rows is None else (k[rows], v[rows])
        out_w = attend(qw, torch.cat([kp, kw], 2), torch.cat([vp, vw], 2), word_mask)
        prefix = prefix + self.layer_scale_attn(self.attn.merge_heads(attend(q, k, v)))
        words = words + self.layer_scale_attn(self.attn.merge_heads(out_w))
        return self.feed_forward(prefix), self.feed_forward(words)


def compile_blocks(model: nn.Module, **options) -> int:
    """`torch.compile` every transformer block in place (regional compilation: one graph serves all
    blocks of a shape, so it compiles in seconds, and fuses the norms, activations and residuals
    around the matrix products). Returns the number of blocks compiled."""
    blocks = [m for m in model.modules() if isinstance(m, Block)]
    for b in blocks:
        b.compile(**options)
    return len(blocks)


def attention_mask(keep: torch.Tensor, dtype: torch.dtype, reference_compat: bool = False,
                   allowed: torch.Tensor | None = None) -> torch.Tensor:
    """The SDPA mask for tokens `keep` [B, N] (True = real token) and an optional [N, N] pattern
    `allowed` (True = query may attend to key, e.g. causal).

    Default: a boolean mask of shape [B, 1, N, N] that blocks padded keys (and what `allowed`
    forbids); query rows of padded tokens keep at least their allowed keys so no row is empty.
    `reference_compat` (the encoder's, so no `allowed`): a boolean [B, 1, N, 1] (True = real
    query); `Attention` blanks the other rows as the authors' code does (uniform over all keys).
    """
    if reference_compat:
        if allowed is not None:
            raise ValueError("the authors' mask is the encoder's: it takes no `allowed` pattern")
        return keep[:, None, :, None]                                # query rows, not keys
    ok = keep[:, None, None, :]                                      # blocks keys
    fallback = torch.ones_like(ok) if allowed is None else allowed[None, None]
    if allowed is not None:
        ok = ok & allowed[None, None]
    return torch.where(keep[:, None, :, None], ok, fallback)     # a padded query keeps its allowed keys
