"""R-R3M (ViT and ResNet-50): shapes, parameter counts, the losses at init, determinism, training signal."""
import math

import pytest
import torch

from models.config import preset
from pipeline.language import CLS_ID, SEP_ID
from models.r3m import R3M, info_nce, pool_language, reward_head, tcn_loss
from models.resnet import resnet50

RES, B, L = 64, 4, 20


def n_params(m: torch.nn.Module) -> int:
    return sum(p.numel() for p in m.parameters())


def captions(b: int = B, lengths=(10, 5, 20, 3)) -> tuple[torch.Tensor, torch.Tensor]:
    """[CLS] words [SEP] pad..., real lengths as given (20 = no padding)."""
    g = torch.Generator().manual_seed(1)
    ids, mask = torch.zeros(b, L, dtype=torch.long), torch.zeros(b, L, dtype=torch.long)
    for r, n in enumerate(lengths[:b]):
        ids[r, 0], ids[r, n - 1] = CLS_ID, SEP_ID
        ids[r, 1:n - 1] = torch.randint(1000, 30000, (n - 2,), generator=g)
        mask[r, :n] = 1
    return ids, mask


def quintets(b: int = B, res: int = RES, seed: int = 0) -> torch.Tensor:
    """[b, 5, 3, res, res] in 0-255: one random base image per video plus per-frame noise."""
    g = torch.Generator().manual_seed(seed)
    base = torch.rand(b, 1, 3, res, res, generator=g) * 255
    return (base + 20 * torch.randn(b, 5, 3, res, res, generator=g)).clamp(0, 255)


def batch(b: int = B, res: int = RES) -> dict:
    ids, mask = captions(b)
    return {"frames": quintets(b, res), "input_ids": ids, "attention_mask": mask}


def build(arch: str = "r-r3m-vit", **kw) -> R3M:
    torch.manual_seed(0)
    return R3M(preset(arch, size="tiny", resolution=RES, language="random", **kw))


@pytest.fixture(scope="module")
def vit() -> R3M:
    return build()


@pytest.fixture(scope="module")
def rn50() -> R3M:
    return build("r-r3m-rn50")


def test_resnet50_trunk_matches_torchvision_count():
    net = resnet50()
    assert n_params(net) == 23_508_032            # torchvision resnet50 without fc
    assert len(net.state_dict()) == 318          # torchvision's 320 keys less fc.{weight,bias}
    assert net(torch.rand(1, 3, RES, RES)).shape == (1, 2048, 2, 2)
    zero = resnet50(zero_init_residual=True)
    assert all(not b.bn3.weight.detach().any() for s in (zero.layer1, zero.layer4) for b in s)


def test_reward_head_counts():
    assert n_params(reward_head(2 * 384 + 768)) == 4_723_713
    assert n_params(reward_head(2 * 2048 + 768)) == 8_131_585


def test_vit_s_encoder_count():
    m = R3M(preset("r-r3m-vit", language="random"))  # ViT-S 224/16, tiny random LM
    enc = {k: p for k, p in m.named_parameters() if not k.startswith(("lm.", "language_reward."))}
    assert sum(p.numel() for p in enc.values()) == 21_664_896
    assert sum(p.numel() for p in enc.values() if p.requires_grad) == 21_664_896 - 196 * 384
    assert list(dict.fromkeys(k.split(".")[0] for k in m.state_dict())) == \
        ["pe", "patch2embed", "blocks", "norm", "language_reward", "lm"]
    assert (m.embed_dim, m.n_heads, m.has_language) == (384, 6, True)


def test_encode_shapes(vit, rn50):
    x = quintets(2)[:, 0]
    e = vit.encode(x)
    assert e.tokens.shape == (2, (RES // 16) ** 2, 64) and e.n_cls == 0 and e.mask.dtype == torch.bool
    assert bool(e.mask.all())
    assert torch.allclose(vit.encode(x[:, None]).tokens, e.tokens)
    assert torch.allclose(e.tokens.mean(1), vit.embed(x))
    rn50.eval()
    r = rn50.encode(x, language=captions(2))
    rn50.train()
    assert r.tokens.shape == (2, (RES // 32) ** 2, 2048) and rn50.embed_dim == 2048 and rn50.n_heads is None
    with pytest.raises(ValueError, match="vision only"):
        vit.encode(x, mode="multimodal")


def test_uniform_similarities_give_log5():
    z = torch.ones(3, 8)
    perms = [torch.randperm(3) for _ in range(3)]
    loss, _ = tcn_loss(z, z, z, perms)
    assert loss.item() == pytest.approx(math.log(5), abs=1e-6)
    r = torch.full((3,), 0.5)
    assert info_nce(r, r, r[:, None].expand(3, 3)).mean().item() == pytest.approx(math.log(5), abs=1e-6)


@pytest.mark.parametrize("arch", ["vit", "rn50"])
def test_init_losses(arch, request):
    m = request.getfixturevalue(arch)
    out = m(batch(), generator=torch.Generator().manual_seed(0))
    assert set(out) == {"loss", "tcn", "lang", "l1", "l2", "tcn_accuracy", "lang_accuracy"}
    assert all(torch.isfinite(v) and v.dim() == 0 for v in out.values())
    # the reward is ~0.5 everywhere at init, so 1 positive among 5 equal logits: log 5
    assert out["lang"].item() == pytest.approx(math.log(5), abs=0.05)
    if arch == "vit":   # ViT embeddings are LayerNorm-bounded; ResNet distances are large (TCN ~ 6-18)
        assert 0.5 < out["tcn"].item() < 4.0
    assert out["tcn"].item() > 0
    for k in ("tcn_accuracy", "lang_accuracy"):
        assert 0.0 <= out[k].item() <= 1.0
    assert out["l1"] >= out["l2"] > 0
    total = 1e-5 * out["l1"] + 1e-5 * out["l2"] + out["tcn"] + out["lang"]
    assert out["loss"].item() == pytest.approx(total.item(), rel=1e-6)
    out["loss"].backward()
    assert all(p.grad is None for p in m.lm.parameters())
    m.zero_grad(set_to_none=True)


def test_generator_makes_negatives_reproducible(vit):
    b = batch()
    with torch.no_grad():
        a = vit(b, generator=torch.Generator().manual_seed(3))
        c = vit(b, generator=torch.Generator().manual_seed(3))
        d = vit(b, generator=torch.Generator().manual_seed(4))
    assert all(torch.equal(a[k], c[k]) for k in a)
    assert not (torch.equal(a["tcn"], d["tcn"]) and torch.equal(a["lang"], d["lang"]))


def test_adam_reduces_loss_on_fixed_batch():
    m = build()
    opt = torch.optim.Adam([p for p in m.parameters() if p.requires_grad], lr=1e-3)
    b, losses = batch(), []
    for _ in range(8):
        out = m(b, generator=torch.Generator().manual_seed(0))
        opt.zero_grad()
        out["loss"].backward()
        opt.step()
        losses.append(out["loss"].item())
    assert losses[-1] < losses[0] - 0.1, losses


def test_cached_language_features_match(vit):
    b = batch()
    with torch.no_grad():
        run = vit(b, generator=torch.Generator().manual_seed(0))
        cached = vit({**b, "lang_features": vit.lm(b["input_ids"], b["attention_mask"])},
                     generator=torch.Generator().manual_seed(0))
    assert all(torch.allclose(run[k], cached[k]) for k in run)


def test_masked_and_reference_mean_differ_only_with_padding():
    ref = build(reference_compat=True)
    fixed = build()
    ids, mask = captions(4, lengths=(20, 20, 7, 3))
    with torch.no_grad():
        a, b = fixed.sentence(ids, mask), ref.sentence(ids, mask)
    assert torch.allclose(a[:2], b[:2], atol=1e-6)                 # no padding: identical
    assert (a[2:] - b[2:]).abs().amax(dim=1).min() > 1e-3          # padded: differ
    f = torch.randn(2, 5, 3)
    m = torch.tensor([[1, 1, 0, 0, 0], [1, 1, 1, 1, 1]])
    assert torch.allclose(pool_language(f, m)[0], f[0, :2].mean(0))
    assert torch.allclose(pool_language(f, m, masked=False), f.mean(1))


def test_score_shape_and_range(vit):
    q = quintets(3)
    ids, mask = captions(3)
    with torch.no_grad():
        s = vit.score(q[:, 0], q[:, 4], (ids, mask))
        cached = vit.score(q[:, 0, None], q[:, 4, None], (vit.lm(ids, mask), mask))
        one = vit.score(q[:, 0], q[:, 4], (ids[:1], mask[:1]))
    assert s.shape == (3,) and bool(((s > 0) & (s < 1)).all())
    assert torch.allclose(s, cached)
    assert one.shape == (3,) and torch.allclose(one[0], s[0])
    with torch.no_grad():
        texts = ["open the drawer", "close the door", "push the block left"]
        text, ref = vit.score(q[:, 0], q[:, 4], texts), vit.score(q[:, 0], q[:, 4], vit.tokenize(texts))
    assert text.shape == (3,) and torch.equal(text, ref)
