"""The Voltron family and R-MVP: shapes, masks, losses at init, optimisation, save/load, load errors."""
import math

import pytest
import torch
import torch.nn.functional as F

import models
from models.blocks import Block, attention_mask
from pipeline.language import null_language
from models.patches import gather_tokens, random_masking

RES = 64


def cfg(name, **kw):
    return models.preset(name, size="tiny", language="random", resolution=RES, **kw)


def batch_for(model, B=3, seed=0):
    g = torch.Generator().manual_seed(seed)
    k = getattr(model, "k", 1)
    ids = torch.zeros(B, 20, dtype=torch.long)
    mask = torch.zeros(B, 20, dtype=torch.long)
    for b in range(B):
        n = 4 + 3 * b
        ids[b, :n] = torch.randint(1000, 5000, (n,), generator=g)
        ids[b, 0], ids[b, n - 1] = 101, 102
        mask[b, :n] = 1
    return {"frames": torch.randn(B, k, 3, RES, RES, generator=g), "input_ids": ids, "attention_mask": mask,
            "generate": torch.arange(B) % 2 == 0,
            "noise": torch.rand(B, (RES // 16) ** 2, generator=g)}


@pytest.fixture(scope="module", params=["v-cond", "v-dual", "v-gen", "v-cond-nolang", "r-mvp"])
def model(request):
    torch.manual_seed(0)
    return models.build(cfg(request.param))


def test_encode_shapes_every_mode(model):
    b = batch_for(model)
    n = (RES // 16) ** 2
    frames = b["frames"] if getattr(model, "k", 1) == 2 else b["frames"][:, 0]
    vis = model.encode(frames, mode="visual")
    multi = model.encode(frames, ["open the drawer"], mode="multimodal")
    n_cls = 1 if isinstance(model, models.hub.build.__globals__.get("MVP", type(None))) else vis.n_cls
    assert vis.tokens.shape == (3, n + n_cls, model.embed_dim) and vis.mask.all()
    if model.has_language:
        assert multi.tokens.shape == (3, n + 20, model.embed_dim)
        assert multi.mask[:, :n].all() and multi.mask[:, n:].sum(1).tolist() == [5] * 3   # "open the drawer" + CLS/SEP
    else:
        assert multi.tokens.shape == vis.tokens.shape
    for ex in (models.MAPExtractor(model.embed_dim, 3, heads=2), models.MeanExtractor(model.embed_dim)):
        assert ex(multi).shape == (3, ex.n_latents, ex.out_dim)
    with pytest.raises(ValueError, match="mode"):
        model.encode(frames, mode="both")


def test_losses_sane_at_init(model):
    out = model(batch_for(model))
    assert 0.5 < out["recon"].item() < 2.0          # normalised targets: ~1 for an untrained decoder
    if "lm" in out:
        assert abs(out["lm"].item() - math.log(30522)) < 0.3
        assert out["gen_fraction"].item() == pytest.approx(2 / 3)
    assert torch.isfinite(out["loss"])


def test_few_steps_reduce_the_loss_of_a_fixed_batch(model):
    torch.manual_seed(1)
    m = models.build(model.cfg)
    b = batch_for(m)
    opt = torch.optim.AdamW([p for p in m.parameters() if p.requires_grad], lr=3e-3)
    first = m(b)["loss"].item()
    for _ in range(30):
        opt.zero_grad()
        m(b)["loss"].backward()
        opt.step()
    assert m(b)["loss"].item() < 0.85 * first


def test_save_load_round_trip(model, tmp_path):
    model.eval()
    models.save(model, tmp_path / "ckpt")
    loaded, preprocess = models.load(tmp_path / "ckpt")
    b = batch_for(model)
    frames = b["frames"] if getattr(model, "k", 1) == 2 else b["frames"][:, 0]
    lang = (b["input_ids"], b["attention_mask"])
    assert torch.equal(model.encode(frames, lang).tokens, loaded.encode(frames, lang).tokens)
    assert not any(p.requires_grad for p in loaded.parameters())
    img = torch.randint(0, 256, (2, 3, 90, 120), dtype=torch.uint8)
    assert preprocess(img).shape == (2, 3, RES, RES)


def test_padding_changes_nothing_it_must_not():
    """Key masking: changing token ids at padded positions leaves every real token's output alone;
    the reference's query-row masking (compat) lets them leak into the image patches."""
    torch.manual_seed(0)
    for compat in (False, True):
        m = models.build(cfg("v-cond", reference_compat=compat)).eval()
        b = batch_for(m)
        frames = b["frames"][:, 0]
        ids2 = b["input_ids"].clone()
        ids2[b["attention_mask"] == 0] = 7592
        a = m.encode(frames, (b["input_ids"], b["attention_mask"]))
        c = m.encode(frames, (ids2, b["attention_mask"]))
        real = a.mask
        diff = (a.tokens - c.tokens).abs().amax(-1)[real].max().item()
        assert (diff < 1e-6) if not compat else (diff > 1e-4)


def test_prefix_mask_blocks_future_words():
    torch.manual_seed(0)
    m = models.build(cfg("v-gen")).eval()
    B, n = 2, 2 * (RES // 16) ** 2
    latent = torch.randn(B, 2, 4, m.embed_dim)
    restore = torch.stack([torch.randperm(16) for _ in range(B)])
    gen = torch.randn(B, 20, m.lm.dim)
    gen_mask = torch.ones(B, 20, dtype=torch.long)
    p1, l1 = m.forward_decoder(latent, restore, gen, gen_mask)
    gen2 = gen.clone()
    gen2[:, 7] += 1.0
    p2, l2 = m.forward_decoder(latent, restore, gen2, gen_mask)
    assert torch.allclose(l1[:, :7], l2[:, :7], atol=1e-6) and not torch.allclose(l1[:, 7:], l2[:, 7:])
    assert torch.allclose(p1, p2, atol=1e-6), "patches never see language"
    allowed = torch.ones(5, 5, dtype=torch.bool).tril()
    mask = attention_mask(torch.tensor([[True, True, True, False, False]]), torch.float32, False, allowed)
    assert mask[0, 0].tolist()[2] == [True, True, True, False, False]


def test_two_stream_prefix_lm_equals_one_masked_pass():
    """Block(x, mask, words, rows) == Block on [x; words] under the (N + L)^2 prefix mask, for the rows
    with words (real word rows); rows without words are a plain unmasked pass."""
    torch.manual_seed(0)
    block = Block(32, 4)
    B, N, L = 3, 10, 6
    x, words, rows = torch.randn(B, N, 32), torch.randn(2, L, 32), torch.tensor([0, 2])
    keep = torch.ones(2, L, dtype=torch.bool)
    keep[0, 4:] = False
    allowed = torch.ones(N + L, N + L, dtype=torch.bool).tril()
    allowed[:N, :N] = True
    joint = block(torch.cat([x[rows], words], 1),
                  attention_mask(torch.cat([torch.ones(2, N, dtype=torch.bool), keep], 1), torch.float32,
                                 allowed=allowed))
    causal = attention_mask(keep, torch.float32, allowed=torch.ones(L, L, dtype=torch.bool).tril())
    xs, ws = block(x, torch.cat([causal.new_ones(2, 1, L, N), causal], -1), words, rows)
    assert torch.allclose(xs[rows], joint[:, :N], atol=1e-6)
    assert torch.allclose(ws[keep], joint[:, N:][keep], atol=1e-6)
    assert torch.allclose(xs[1], block(x[1:2])[0], atol=1e-6)


@pytest.mark.parametrize("name", ["v-cond", "v-gen"])
def test_training_loss_equals_the_full_padding_computation(name):
    """The training forward trims padding columns no caption uses and runs the language decoder on
    generating rows only; in the default (key-masked) mode both are exact: same losses as the
    full 20-column computation over every row."""
    torch.manual_seed(0)
    m = models.build(cfg(name)).eval()
    b = batch_for(m)
    ids, mask, B = b["input_ids"], b["attention_mask"], 3
    keep_idx, restore, patch_mask = random_masking(m.n_patches, B, m.cfg.mask_ratio, "cpu", noise=b["noise"])
    frames = b["frames"]
    visible = gather_tokens(m._patch_tokens(frames), keep_idx)
    w = b["generate"][:, None] if name == "v-gen" else torch.zeros(B, 1, dtype=torch.bool)
    null_ids, null_mask = null_language(B, 20)
    con_ids, con_mask = torch.where(w, null_ids, ids), torch.where(w, null_mask, mask)
    with torch.no_grad():
        out = m(b)
        latent, _ = m.forward_encoder(visible, m._language(con_ids, con_mask), con_mask)
        gen_ids, gen_mask = torch.where(w, ids, null_ids), torch.where(w, mask, null_mask)
        pred, logits = m.forward_decoder(latent, restore, m.lm.embed(gen_ids) if name == "v-gen" else None,
                                         gen_mask)
    assert torch.allclose(out["recon"], m.reconstruction_loss(frames, pred, patch_mask), atol=1e-6)
    if name == "v-gen":
        ce = F.cross_entropy(logits[:, :-1].transpose(1, 2), gen_ids[:, 1:], reduction="none")
        tok = gen_mask[:, 1:].float()
        per_example = (ce * tok).sum(1) / tok.sum(1).clamp(min=1)
        lm = (per_example * w[:, 0]).sum() / (1e-8 + w.sum())
        assert torch.allclose(out["lm"], lm, atol=1e-5)


@pytest.mark.slow       # torch.compile of every block: about a minute on 2 cores
def test_compiled_blocks_train_to_the_same_loss():
    torch.manual_seed(0)
    m = models.build(cfg("v-gen"))
    b = batch_for(m)
    eager = m(b)["loss"]
    assert models.compile_blocks(m) == m.cfg.depth + m.cfg.decoder_depth
    compiled = m(b)["loss"]
    compiled.backward()
    assert torch.allclose(eager, compiled, atol=1e-5) and m.encoder_blocks[0].attn.qkv.weight.grad is not None


def test_generation_examples_condition_on_null_and_cached_features_match():
    torch.manual_seed(0)
    m = models.build(cfg("v-gen"))
    b = batch_for(m)
    torch.manual_seed(5)
    ref = m(b)
    feats = m.lm(b["input_ids"], b["attention_mask"])
    torch.manual_seed(5)
    cached = m({**b, "lang_features": feats})
    assert torch.allclose(ref["loss"], cached["loss"], atol=1e-5)
    ids, mask = null_language(2, 20)
    assert ids[0, 0] == 101 and mask.sum() == 2
    none_gen = m({**b, "generate": torch.zeros(3, dtype=torch.bool)})
    assert none_gen["lm"].item() == 0.0


def test_score_prefers_nothing_at_init_but_has_the_right_shape():
    torch.manual_seed(0)
    m = models.build(cfg("v-gen")).eval()
    s = m.score(torch.randn(2, 2, 3, RES, RES), ["open the drawer", "close the door", "push the block left"])
    assert s.shape == (2, 3) and torch.all(s < 0)
    with pytest.raises(ValueError, match="language-generating"):
        models.build(cfg("v-dual")).score(torch.randn(1, 2, 3, RES, RES), ["x"])


def test_presets_and_sizes():
    c = models.preset("v-cond-base")
    assert (c.depth, c.width, c.heads, c.decoder_depth, c.decoder_width, c.decoder_heads) == (12, 768, 12, 8, 512, 16)
    s = models.preset("v-gen")
    assert (s.depth, s.width, s.heads, s.decoder_depth, s.decoder_width, s.frames, s.alpha) == \
        (12, 384, 6, 6, 192, 2, 0.5)
    with pytest.raises(ValueError, match="unknown model"):
        models.preset("v-nope")
    with pytest.raises(ValueError, match="k = 2"):
        models.build(models.preset("v-cond", size="tiny", alpha=0.5, language="random"))


def test_load_errors_say_which_file_to_put_where(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"v-cond/config\.json .*v-cond/v-cond-config\.json .*v-cond/v-cond\.pt"):
        models.load("v-cond", cache=tmp_path)
    with pytest.raises(FileNotFoundError, match="neither a path nor a model name"):
        models.load("no-such-model", cache=tmp_path)
    with pytest.raises(FileNotFoundError, match=r"`dvc repro pretrain@v-gen` trains it"):    # the next step
        models.load(tmp_path / "runs" / "v-gen" / "export", cache=tmp_path)
    torch.manual_seed(0)
    m = models.build(cfg("v-cond"))
    models.save(m, tmp_path / "x")
    (tmp_path / "x" / "model.safetensors").write_bytes(b"garbage")
    with pytest.raises(ValueError, match="sha256"):
        models.load(tmp_path / "x")
    (tmp_path / "x" / "model.safetensors").unlink()
    with pytest.raises(FileNotFoundError, match="model.safetensors is missing"):
        models.load(tmp_path / "x")


def test_the_packaged_language_model_is_checked_against_its_recorded_digests(tmp_path):
    import shutil
    from pipeline.language_files import BUNDLED_SHA256, IntegrityError, bundled_dir, verified
    folder = bundled_dir()                                    # the installed package passes
    copy = tmp_path / "model"
    shutil.copytree(folder, copy)
    expected = tuple(sorted(BUNDLED_SHA256.items()))
    assert verified(copy, expected) == copy
    data = bytearray((copy / "vocab.txt").read_bytes())
    data[10] ^= 1
    (copy / "vocab.txt").write_bytes(bytes(data))
    verified.cache_clear()
    with pytest.raises(IntegrityError, match=r"vocab.txt: sha256 \w+ is not the recorded"):
        verified(copy, expected)
    (copy / "model.safetensors").unlink()
    verified.cache_clear()
    with pytest.raises(IntegrityError, match="missing"):
        verified(copy, expected)
