"""models.blocks.attend: SDPA, or under bf16/fp16 on a CPU the same attention as batched matrix products."""
import pytest
import torch
import torch.nn.functional as F

from models.blocks import attend


@pytest.mark.parametrize("mask_kind", [None, "bool", "additive"])
def test_reduced_precision_cpu_attention_matches_sdpa(mask_kind):
    g = torch.Generator().manual_seed(0)
    q, k, v = (torch.randn(2, 3, 7, 8, generator=g) for _ in range(3))
    mask = None
    if mask_kind:
        keep = torch.rand(2, 1, 7, 7, generator=g) > 0.3
        keep[..., 0] = True                                       # no empty row
        mask = keep if mask_kind == "bool" else torch.zeros(keep.shape).masked_fill(~keep, float("-inf"))
    exact = F.scaled_dot_product_attention(q, k, v, attn_mask=mask)
    assert torch.equal(attend(q, k, v, mask), exact)                          # fp32: SDPA itself
    half = [t.bfloat16().requires_grad_() for t in (q, k, v)]
    out = attend(*half, mask if mask_kind != "additive" else mask.bfloat16())
    assert out.dtype == torch.bfloat16 and torch.allclose(out.float(), exact, atol=3e-2)
    out.float().sum().backward()
    ref = [t.clone().requires_grad_() for t in (q, k, v)]
    F.scaled_dot_product_attention(*ref, attn_mask=mask).sum().backward()
    for a, b in zip(half, ref):
        assert torch.allclose(a.grad.float(), b.grad, atol=6e-2)
