"""R-M3AE (models/m3ae.py) at the tiny size: shapes, key masking, init losses, masks, determinism, learning."""
import math

import pytest
import torch

from models.config import ModelConfig, preset
from pipeline.language import CLS_ID, SEP_ID
from models.m3ae import M3AE
from models.patches import random_masking

RES, PATCH, L = 64, 16, 20
N = (RES // PATCH) ** 2
LENGTHS = [10, 5, 1, 20, 2, 12]          # real tokens per caption: 1 = the <NULL> caption, 2 = [CLS][SEP]


def cfg(**kw):
    return preset("r-m3ae", size="tiny", resolution=RES, patch=PATCH, **kw)


def make_model(seed=0, **kw):
    torch.manual_seed(seed)
    return M3AE(cfg(), **kw)


def make_batch(lengths=LENGTHS, seed=1):
    g = torch.Generator().manual_seed(seed)
    B = len(lengths)
    ids = torch.zeros(B, L, dtype=torch.long)
    am = torch.zeros(B, L, dtype=torch.long)
    for b, n in enumerate(lengths):
        ids[b, :n] = torch.randint(1000, 30000, (n,), generator=g)
        ids[b, 0] = CLS_ID
        if n > 1:
            ids[b, n - 1] = SEP_ID
        am[b, :n] = 1
    return {"frames": torch.randn(B, 1, 3, RES, RES, generator=g), "input_ids": ids, "attention_mask": am}


def gen(seed=0):
    return torch.Generator().manual_seed(seed)


def with_new_pads(batch, seed=7):
    ids = batch["input_ids"].clone()
    pads = batch["attention_mask"] == 0
    ids[pads] = torch.randint(1000, 30000, (int(pads.sum()),), generator=gen(seed))
    return {**batch, "input_ids": ids}


@pytest.fixture(scope="module")
def model():
    return make_model()


def test_attributes_and_config(model):
    assert model.has_language and model.embed_dim == 64 and model.n_heads == 2
    assert model.vocab_size == 30522 and model.text_embed.num_embeddings == 30522
    assert (model.image_mask_ratio, model.text_mask_ratio) == (0.75, ModelConfig().text_mask_ratio) == (0.75, 0.75)
    assert (model.image_weight, model.text_weight) == (1.0, 0.5)
    assert not model.encoder_pe.requires_grad and not model.decoder_text_pe.requires_grad
    with pytest.raises(ValueError):
        M3AE(preset("v-cond", size="tiny"))
    custom = M3AE(cfg(), text_mask_ratio=0.5, image_weight=2.0, text_weight=0.1)
    assert (custom.text_mask_ratio, custom.image_weight, custom.text_weight) == (0.5, 2.0, 0.1)


def test_encode_shapes(model):
    b = make_batch()
    B = len(LENGTHS)
    with torch.no_grad():
        mm = model.encode(b["frames"], (b["input_ids"], b["attention_mask"]))
        vis = model.encode(b["frames"][:, 0], (b["input_ids"], b["attention_mask"]), mode="visual")
        null = model.encode(b["frames"])
        null_vis = model.encode(b["frames"], mode="visual")
    assert mm.tokens.shape == (B, N + L, 64) and mm.mask.shape == (B, N + L) and mm.n_cls == 0
    assert mm.mask[:, :N].all() and torch.equal(mm.mask[:, N:], b["attention_mask"].bool())
    assert vis.tokens.shape == (B, N, 64) and vis.mask.all()
    assert torch.allclose(vis.tokens, mm.tokens[:, :N])
    assert null.tokens.shape == (B, N + L, 64) and null.mask[:, N:].sum(1).tolist() == [1] * B
    assert torch.allclose(null_vis.tokens, null.tokens[:, :N])
    with pytest.raises(ValueError):
        model.encode(b["frames"], mode="cls")


def test_encode_strings_match_token_ids(model):
    frames = make_batch()["frames"][:2]
    caps = ["Putting a white remote into a cardboard box", "pushing something"]
    ids, am = model.tokenize(caps, 2)
    assert ids[0, :10].tolist() == [101, 5128, 1037, 2317, 6556, 2046, 1037, 19747, 3482, 102]
    with torch.no_grad():
        a = model.encode(frames, caps).tokens
        b = model.encode(frames, (ids, am)).tokens
        tiled = model.encode(frames, caps[:1]).tokens                 # one caption for the batch
        second = model.encode(frames[1:], caps[0]).tokens
    assert torch.equal(a, b)
    assert torch.allclose(tiled[0], a[0]) and torch.allclose(tiled[1], second[0])
    assert not torch.allclose(tiled[1], a[1])


def test_pads_are_never_attended(model):
    b = make_batch()
    b2 = with_new_pads(b)
    real = torch.cat([torch.ones(len(LENGTHS), N, dtype=torch.bool), b["attention_mask"].bool()], dim=1)
    with torch.no_grad():
        x = model.encode(b["frames"], (b["input_ids"], b["attention_mask"])).tokens
        y = model.encode(b["frames"], (b2["input_ids"], b2["attention_mask"])).tokens
        assert (x[~real] - y[~real]).abs().max() > 0            # the pads themselves did change
        assert torch.allclose(x[real], y[real], atol=1e-6)      # every real token did not
        lx, ly = model(b, gen(3)), model(b2, gen(3))
    for k in ("loss", "recon", "mlm", "mlm_accuracy"):
        assert torch.allclose(lx[k], ly[k], atol=1e-6), k


def test_masked_text_is_removed_from_the_encoder(model):
    """Changing the ids of masked tokens changes only the text targets: the image reconstruction
    (which sees the text only through the encoder and decoder) is untouched; a visible token is not."""
    b = make_batch()
    m = model.sample_masks(b, gen(5))
    masked_ids = b["input_ids"].clone()
    masked_ids[m.text_mask] = (masked_ids[m.text_mask] + 17) % 30000 + 1000
    visible = m.text_visible & (b["input_ids"] != CLS_ID)
    visible_ids = b["input_ids"].clone()
    r, c = visible.nonzero()[0]
    visible_ids[r, c] = (visible_ids[r, c] + 17) % 30000 + 1000
    with torch.no_grad():
        base = model(b, gen(5))
        changed_masked = model({**b, "input_ids": masked_ids}, gen(5))
        changed_visible = model({**b, "input_ids": visible_ids}, gen(5))
    assert torch.equal(model.sample_masks({**b, "input_ids": masked_ids}, gen(5)).text_mask, m.text_mask)
    assert torch.equal(base["recon"], changed_masked["recon"])            # bit for bit
    assert not torch.allclose(base["mlm"], changed_masked["mlm"])
    assert not torch.equal(base["recon"], changed_visible["recon"])


def test_init_losses(model):
    with torch.no_grad():
        out = model(make_batch(), gen(0))
    assert set(out) == {"loss", "recon", "mlm", "mlm_accuracy", "mlm_ppl"}
    assert abs(out["mlm"].item() - math.log(30522)) < 0.05
    assert 0.5 < out["recon"].item() < 2.0                      # normalised pixels vs ~0 predictions
    assert torch.allclose(out["loss"], out["recon"] + 0.5 * out["mlm"])
    assert torch.allclose(out["mlm_ppl"], out["mlm"].exp())
    assert 0.0 <= out["mlm_accuracy"].item() <= 1.0


def test_mask_counts(model):
    b = make_batch()
    m = model.sample_masks(b, gen(0))
    B = len(LENGTHS)
    assert m.image_mask.shape == (B, N) and m.image_mask.sum(1).tolist() == [N * 0.75] * B
    assert m.keep_idx.shape == (B, N // 4)
    assert torch.equal(torch.gather(m.image_mask, 1, m.keep_idx), torch.zeros(B, N // 4))
    ids, real = b["input_ids"], b["attention_mask"].bool()
    assert not (m.text_mask & ~real).any()                      # pads never predicted
    assert not (m.text_mask & ((ids == CLS_ID) | (ids == SEP_ID))).any()
    for row, n_real in enumerate(LENGTHS):
        words = max(n_real - 2, 0)
        expect = 0 if words == 0 else max(1, words - math.floor(words * 0.25))
        assert m.text_mask[row].sum().item() == expect, (row, n_real)
    assert m.text_mask[0].sum().item() == 6 and LENGTHS[0] - 2 == 8            # 75 % of 8 words
    assert m.text_mask[3].sum().item() == 14                                    # 18 words
    # at least one token even at ratio 0; all words at ratio 1
    low = make_model(text_mask_ratio=0.0).sample_masks(b, gen(0)).text_mask.sum(1)
    high = make_model(text_mask_ratio=1.0).sample_masks(b, gen(0)).text_mask.sum(1)
    assert low.tolist() == [1 if max(n - 2, 0) else 0 for n in LENGTHS]
    assert high.tolist() == [max(n - 2, 0) for n in LENGTHS]


def test_realised_text_ratio_over_many_draws(model):
    b = make_batch(lengths=[18] * 8)                            # 16 words each
    m = model.sample_masks(b, gen(0))
    assert m.text_mask.sum(1).tolist() == [12] * 8              # exactly 75 %
    positions = torch.stack([model.sample_masks(b, gen(s)).text_mask for s in range(50)]).float().mean((0, 1))
    assert positions[0] == 0 and positions[17] == 0 and positions[18:].sum() == 0
    assert (positions[1:17] > 0.5).all()                        # every word position gets masked


def test_determinism_and_noise(model):
    b = make_batch()
    with torch.no_grad():
        a, a2, c = model(b, gen(11)), model(b, gen(11)), model(b, gen(12))
    assert all(torch.equal(a[k], a2[k]) for k in a)
    assert not torch.equal(a["loss"], c["loss"])
    m1, m2 = model.sample_masks(b, gen(11)), model.sample_masks(b, gen(11))
    assert torch.equal(m1.image_mask, m2.image_mask) and torch.equal(m1.text_mask, m2.text_mask)
    # batch["noise"] fixes the image mask, identically to random_masking on the same draws
    noise = torch.rand(len(LENGTHS), N, generator=gen(4))
    ref = random_masking(N, len(LENGTHS), 0.75, generator=gen(4))
    mine = random_masking(N, len(LENGTHS), 0.75, noise=noise)
    assert all(torch.equal(x, y) for x, y in zip(ref, mine))
    fixed = model.sample_masks({**b, "noise": noise}, gen(99))
    assert torch.equal(fixed.image_mask, ref[2])
    text_noise = torch.rand(len(LENGTHS), L, generator=gen(8))
    t1 = model.sample_masks({**b, "text_noise": text_noise}, gen(1)).text_mask
    t2 = model.sample_masks({**b, "text_noise": text_noise}, gen(2)).text_mask
    assert torch.equal(t1, t2)


def test_frames_without_time_axis(model):
    b = make_batch()
    with torch.no_grad():
        x = model(b, gen(0))
        y = model({**b, "frames": b["frames"][:, 0]}, gen(0))
    assert torch.equal(x["loss"], y["loss"])


def test_all_null_captions():
    model = make_model()
    b = make_batch(lengths=[1, 1, 2])
    out = model(b, gen(0))
    assert out["mlm"].item() == 0.0 and torch.isfinite(out["loss"])
    out["loss"].backward()


def test_gradients_reach_text_embedding():
    model = make_model()
    b = make_batch()
    model(b, gen(0))["loss"].backward()
    g = model.text_embed.weight.grad
    m = model.sample_masks(b, gen(0))
    seen = b["input_ids"][m.text_visible].unique()
    assert g[seen].abs().sum(1).gt(0).all()                     # every visible token's row
    hidden = b["input_ids"][~m.text_visible].unique()
    hidden = hidden[~torch.isin(hidden, seen)]
    assert len(hidden) > 5 and g[hidden].abs().sum() == 0      # ids only at masked / pad positions
    for name in ("mask_token", "text_mask_token", "lang_token", "img_token", "dec_lang_token"):
        assert getattr(model, name).grad.abs().sum() > 0, name
    assert model.decoder_lang_prediction.weight.grad.abs().sum() > 0
    assert model.encoder_pe.grad is None


def test_adamw_reduces_loss_of_a_fixed_batch():
    model = make_model()
    b = make_batch()
    opt = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=3e-3,
                            betas=(0.9, 0.95), weight_decay=0.05)
    losses = []
    for _ in range(10):
        out = model(b, gen(0))
        opt.zero_grad()
        out["loss"].backward()
        opt.step()
        losses.append((out["loss"].item(), out["recon"].item(), out["mlm"].item()))
    assert losses[-1][0] < 0.9 * losses[0][0]
    assert all(b < a for (a, _, _), (b, _, _) in zip(losses, losses[1:]))
    assert losses[-1][1] < losses[0][1] and losses[-1][2] < losses[0][2]


def test_save_load_round_trip(model, tmp_path):
    from models.hub import build, load, save
    assert isinstance(build(cfg()), M3AE)
    save(model, tmp_path / "m3ae")
    loaded, preprocess = load(tmp_path / "m3ae")
    frames = preprocess(torch.randint(0, 256, (2, 3, 80, 96), dtype=torch.uint8))
    assert frames.shape == (2, 3, RES, RES)
    with torch.no_grad():
        assert torch.equal(loaded.encode(frames).tokens, model.encode(frames).tokens)
