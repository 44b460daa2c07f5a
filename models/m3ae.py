"""R-M3AE: the paper's data-equivalent reproduction of M3AE (Geng et al., 2022, "Multimodal Masked
Autoencoders Learn Transferable Representations") in the Voltron model family.

The reference repository has no M3AE code (only V-Gen's comments cite M3AE); this module follows M3AE's
public JAX implementation (young-geng/m3ae_public, `m3ae/model.py`, `m3ae/m3ae_main.py`, README)
for the objective and V-Cond (models/voltron.py, after the authors' `VCond`) for everything else, so
that a comparison with V-Cond / V-Gen isolates the objective, not the architecture.

Objective (M3AE). One shared transformer encoder over the *visible* image patches and the *visible*
caption tokens; a shallow decoder over all positions of both modalities (mask tokens re-inserted)
that regresses the masked patches and classifies the masked tokens over the vocabulary:

    loss = IMAGE_LOSS_WEIGHT * recon + TEXT_LOSS_WEIGHT * mlm

Ratios and weights, with their sources:
  * image mask ratio 0.75 (`cfg.mask_ratio`): M3AE `get_default_config` "Tuned default mask ratio"
    `image_mask_ratio = 0.75` and its README pre-training command; also the MAE/Voltron value.
    Confidence: high (read from the public code and README).
  * text mask ratio 0.75 (`ModelConfig.text_mask_ratio`): same sources (`text_mask_ratio = 0.75`); the paper's
    finding is that M3AE benefits from a high text mask ratio (50-90 %, abstract), unlike BERT's 15 %.
    Confidence: high.
  * loss weights image 1.0, text 0.5 (`IMAGE_LOSS_WEIGHT`, `TEXT_LOSS_WEIGHT`; taken from
    `cfg.recon_weight` / `cfg.lm_weight`, whose defaults are these values): M3AE README pre-training
    command (`--image_loss_weight=1.0 --text_loss_weight=0.5`); the Voltron reference's V-Gen
    docstring cites exactly these as "borrowed from the M3AE paper as *rough* guide". Note the flag
    *default* in `m3ae_main.py` is `text_loss_weight=0.1`; the README (documented recipe) says 0.5.
    I could read the code/README but not the paper's appendix table, so: confidence medium-high
    that 0.5 is what the paper's runs used, high that it is what Voltron intended.

Design choices (M = as in M3AE's code, V = as in V-Cond, D = decided here):
  * Blocks: Voltron blocks (RMSNorm, SwishGLU, LayerScale; `models.blocks.Block(voltron=True)`) in
    encoder and decoder, final RMSNorms, no CLS token [V] (M3AE uses vanilla ViT blocks and a CLS
    token; R-M3AE keeps the V-family architecture so only the objective differs).
  * Image: patch embedding, fixed 2-D sin-cos positions, random per-example mask (argsort of uniform
    noise, `models.patches.random_masking`; `batch["noise"]` [B, N] fixes it) [V/M].
  * Text: a LEARNED token embedding of the tokenizer's vocabulary (30522, the uncased WordPiece vocab
    of both MiniLM and DistilBERT), init N(0, 1) [M: `nn.Embed(..., normal(stddev=1.0))`; at std 1 the
    token identity is on the scale of the patch tokens and the position table instead of drowned by
    it], plus FIXED 1-D sin-cos positions (the MAE formula) [M]. No frozen language model at all:
    M3AE learns its text pathway from scratch.
  * Modality ("type") embeddings, init std 0.02, added to every token of each modality in the
    encoder [M, V] *and* in the decoder [M; V-Cond has none, but its decoder sees only patches].
  * Text masking [D, deviates from M]: `text_mask_ratio` of the REAL tokens excluding [CLS] and [SEP]
    is masked, per example: n_mask = n - floor(n * (1 - ratio)) (the image rule), at least one when
    n > 0; a caption with no word tokens (the <NULL> caption) masks nothing and is left out of the
    text loss. M3AE instead draws one mask per *batch* over all padded positions (pads included, so
    the realised ratio of real tokens varies) and may mask [CLS]/[SEP], which are trivially
    predictable here (position 0 is always [CLS]). Pads are never predicted (as in M).
  * Masked text tokens are REMOVED from the encoder input (MAE style) [M]: the visible tokens are
    compacted (original order and positions kept), padded to the batch's longest visible count, and
    those pad slots are masked as keys. The decoder gets separate image / text mask tokens [M].
  * Attention: a real key-padding mask (`models.blocks.attention_mask`), so no query ever attends a
    pad (or a removed) token [M; `cfg.reference_compat` is ignored: the reference has no M3AE].
  * Heads: Linear(D_dec -> P*P*3) and an untied Linear(D_dec -> vocab) [M, V-Gen]. Logits are only
    computed at masked text positions.
  * Image loss: Voltron's per-patch normalised pixel MSE on masked patches
    (`models.patches.normalized_targets`, `masked_mse`) [V]; M3AE's code regresses the
    (dataset-normalised) pixels without per-patch normalisation.
  * Text loss: cross-entropy at masked positions, averaged per example, then over the examples that
    have at least one masked token [M averages per example; D: examples without targets excluded].
    "mlm_accuracy" is averaged the same way; "mlm_ppl" = exp(mlm).
  * Init as the reference: Xavier-uniform Linear weights, zero biases, modality / mask tokens
    N(0, 0.02^2), LayerScale 0.1, RMSNorm gain 1; the vocabulary embedding N(0, 1) (see above).

`encode()` runs the unmasked encoder over all patches and the caption tokens (patches first, then
text, as V-Cond's `get_representations`): "multimodal" -> [B, N + L, D] with pads False in the mask,
"visual" -> the N patch rows (language-conditioned when a caption is given; with language=None both
modes use the <NULL> caption, so "visual" is always the first N rows of "multimodal").
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn as nn
import torch.nn.functional as F

from models import draws
from models.api import AuthorsCall
from models.blocks import Block, RMSNorm, attention_mask, reference_init
from models.config import ModelConfig
from models.features import Encoded, frames_of
from pipeline.language import CLS_ID, SEP_ID, load_tokenizer, null_language
from models.patches import (PatchEmbed, gather_tokens, masked_mse, normalized_targets, random_masking,
                            sincos_1d, sincos_2d)


IMAGE_LOSS_WEIGHT = 1.0     # M3AE README; = ModelConfig.recon_weight default
TEXT_LOSS_WEIGHT = 0.5      # M3AE README (flag default 0.1); = ModelConfig.lm_weight default
VOCAB_SIZE = 30522          # bert-base-uncased WordPiece (MiniLM and DistilBERT tokenizers)
EMBED_INIT_STD = 1.0        # M3AE's text embedding init


@dataclass
class M3AEMasks:
    keep_idx: torch.Tensor      # [B, n_keep] visible patch indices
    restore_idx: torch.Tensor   # [B, N] un-shuffles [visible, masked] to raster order
    image_mask: torch.Tensor    # [B, N] float, 1 = masked (predicted)
    text_mask: torch.Tensor     # [B, L] bool, True = masked (removed from the encoder, predicted)
    text_real: torch.Tensor     # [B, L] bool, True = a real (non-pad) token

    @property
    def text_visible(self) -> torch.Tensor:
        return self.text_real & ~self.text_mask


class M3AE(AuthorsCall, nn.Module):
    has_language = True

    def __init__(self, cfg: ModelConfig, text_mask_ratio: float | None = None, image_weight: float | None = None,
                 text_weight: float | None = None, vocab_size: int | None = None):
        super().__init__()
        if cfg.arch != "m3ae":
            raise ValueError(f"M3AE needs cfg.arch == 'm3ae', got {cfg.arch!r}")
        self.cfg = cfg
        self.image_mask_ratio = cfg.mask_ratio
        self.text_mask_ratio = (text_mask_ratio if text_mask_ratio is not None
                                else cfg.text_mask_ratio)
        self.image_weight = cfg.recon_weight if image_weight is None else image_weight
        self.text_weight = cfg.lm_weight if text_weight is None else text_weight
        self.vocab_size = vocab_size or VOCAB_SIZE
        if not 0.0 <= self.image_mask_ratio < 1.0 or not 0.0 <= self.text_mask_ratio <= 1.0:
            raise ValueError(f"mask ratios out of range: image {self.image_mask_ratio}, text {self.text_mask_ratio}")
        self.patch, self.max_len = cfg.patch, cfg.max_lang_len
        D, Dd = cfg.width, cfg.decoder_width
        self.embed_dim, self.n_heads = D, cfg.heads
        self._tokenizer = None

        # encoder
        self.patch2embed = PatchEmbed(cfg.resolution, cfg.patch, D)
        self.n_patches = self.patch2embed.grid ** 2
        self.encoder_pe = nn.Parameter(sincos_2d(D, self.patch2embed.grid)[None], requires_grad=False)
        self.encoder_text_pe = nn.Parameter(sincos_1d(D, self.max_len)[None], requires_grad=False)
        self.text_embed = nn.Embedding(self.vocab_size, D)
        self.img_token = nn.Parameter(torch.zeros(1, 1, D))
        self.lang_token = nn.Parameter(torch.zeros(1, 1, D))
        self.encoder_blocks = nn.ModuleList(Block(D, cfg.heads, cfg.mlp_ratio, voltron=True) for _ in range(cfg.depth))
        self.encoder_norm = RMSNorm(D)

        # decoder
        self.encoder2decoder = nn.Linear(D, Dd)
        self.mask_token = nn.Parameter(torch.zeros(1, 1, Dd))
        self.text_mask_token = nn.Parameter(torch.zeros(1, 1, Dd))
        self.dec_img_token = nn.Parameter(torch.zeros(1, 1, Dd))
        self.dec_lang_token = nn.Parameter(torch.zeros(1, 1, Dd))
        self.decoder_pe = nn.Parameter(sincos_2d(Dd, self.patch2embed.grid)[None], requires_grad=False)
        self.decoder_text_pe = nn.Parameter(sincos_1d(Dd, self.max_len)[None], requires_grad=False)
        self.decoder_blocks = nn.ModuleList(Block(Dd, cfg.decoder_heads, cfg.mlp_ratio, voltron=True)
                                            for _ in range(cfg.decoder_depth))
        self.decoder_norm = RMSNorm(Dd)
        self.decoder_patch_prediction = nn.Linear(Dd, cfg.patch * cfg.patch * 3)
        self.decoder_lang_prediction = nn.Linear(Dd, self.vocab_size)
        self._init_weights()

    # ----------------------------------------------------------------------------------------- init
    def _init_weights(self) -> None:
        self.apply(reference_init)
        w = self.patch2embed.proj.weight.data          # PatchEmbed already does this; kept explicit
        nn.init.xavier_uniform_(w.view(w.shape[0], -1))
        for t in (self.img_token, self.lang_token, self.mask_token, self.text_mask_token,
                  self.dec_img_token, self.dec_lang_token):
            nn.init.normal_(t, std=0.02)
        nn.init.normal_(self.text_embed.weight, std=EMBED_INIT_STD)

    # ------------------------------------------------------------------------------------- language
    @property
    def tokenizer(self):
        if self._tokenizer is None:
            tok = load_tokenizer(self.cfg.language)
            if len(tok) > self.vocab_size:
                raise ValueError(f"tokenizer has {len(tok)} tokens, the embedding only {self.vocab_size}")
            self._tokenizer = tok
        return self._tokenizer

    def tokenize(self, captions, batch: int, device=None) -> tuple[torch.Tensor, torch.Tensor]:
        if isinstance(captions, str):
            captions = [captions]
        captions = list(captions)
        if len(captions) == 1 and batch > 1:                 # one caption for the whole batch
            captions = captions * batch
        if len(captions) != batch:
            raise ValueError(f"{len(captions)} captions for {batch} images")
        enc = self.tokenizer(captions, padding="max_length", truncation=True, max_length=self.max_len,
                             return_tensors="pt")
        return enc["input_ids"].to(device), enc["attention_mask"].to(device)

    def _language(self, language, batch: int, device) -> tuple[torch.Tensor, torch.Tensor]:
        if language is None:
            return null_language(batch, self.max_len, device=device)
        if isinstance(language, str) or (isinstance(language, (list, tuple)) and len(language)
                                         and isinstance(language[0], str)):
            return self.tokenize(language, batch, device)
        ids, mask = language
        return ids.to(device), mask.to(device)

    def _text_tokens(self, ids: torch.Tensor) -> torch.Tensor:
        L = ids.shape[1]
        if L > self.max_len:
            raise ValueError(f"captions of {L} tokens; the position table holds cfg.max_lang_len = {self.max_len}")
        return self.text_embed(ids) + self.encoder_text_pe[:, :L] + self.lang_token

    # -------------------------------------------------------------------------------------- masking
    def sample_masks(self, batch: dict, generator: torch.Generator | None = None) -> M3AEMasks:
        """The image and text masks of one forward pass. Draw order: image noise [B, N], then text
        noise [B, L], both from `generator` unless given as batch["noise"] / batch["text_noise"]."""
        ids = batch["input_ids"]
        real = batch["attention_mask"].to(ids.device).bool()
        B, L = ids.shape
        device = ids.device
        noise = batch.get("noise")
        keep_idx, restore, image_mask = random_masking(self.n_patches, B, self.image_mask_ratio, device=device,
                                                       noise=None if noise is None else noise.to(device),
                                                       generator=generator)
        text_noise = batch.get("text_noise")
        if text_noise is None:
            text_noise = draws.rand(B, L, device=device, generator=generator)
        candidate = real & (ids != CLS_ID) & (ids != SEP_ID)
        n = candidate.sum(dim=1)
        n_keep = torch.floor(n.double() * (1 - self.text_mask_ratio) + 1e-9).long()
        n_mask = torch.where(n > 0, (n - n_keep).clamp(min=1), torch.zeros_like(n))
        rank = text_noise.to(device).masked_fill(~candidate, 2.0).argsort(dim=1).argsort(dim=1)
        text_mask = rank < n_mask[:, None]
        return M3AEMasks(keep_idx, restore, image_mask, text_mask, real)

    # -------------------------------------------------------------------------------------- forward
    def _encoder(self, seq: torch.Tensor, keep: torch.Tensor) -> torch.Tensor:
        mask = attention_mask(keep, seq.dtype)
        for blk in self.encoder_blocks:
            seq = blk(seq, mask)
        return self.encoder_norm(seq)

    def forward(self, batch: dict, generator: torch.Generator | None = None) -> dict:
        img = frames_of(batch, 1)[:, 0]
        ids = batch["input_ids"].to(img.device)
        batch = {**batch, "input_ids": ids, "attention_mask": batch["attention_mask"].to(img.device)}
        m = self.sample_masks(batch, generator)
        B, L = ids.shape
        N, n_keep, Dd = self.n_patches, m.keep_idx.shape[1], self.cfg.decoder_width

        # encoder: visible patches, then the visible text tokens compacted to the left
        patches = gather_tokens(self.patch2embed(img) + self.encoder_pe, m.keep_idx) + self.img_token
        visible = m.text_visible
        Lv = max(int(visible.sum(dim=1).max()), 1)
        pos = torch.arange(L, device=ids.device)
        text_idx = torch.argsort((~visible).long() * L + pos, dim=1)[:, :Lv]   # visible first, in order
        text_keep = torch.gather(visible, 1, text_idx)
        text = gather_tokens(self._text_tokens(ids), text_idx) * text_keep[..., None]
        keep = torch.cat([torch.ones(B, n_keep, dtype=torch.bool, device=ids.device), text_keep], dim=1)
        z = self.encoder2decoder(self._encoder(torch.cat([patches, text], dim=1), keep))

        # decoder: both modalities at all positions, mask tokens where removed
        zi = torch.cat([z[:, :n_keep], self.mask_token.expand(B, N - n_keep, -1)], dim=1)
        zi = gather_tokens(zi, m.restore_idx) + self.decoder_pe + self.dec_img_token
        zt = torch.zeros(B, L, Dd, dtype=z.dtype, device=z.device).scatter(
            1, text_idx[..., None].expand(-1, -1, Dd), z[:, n_keep:])
        zt = torch.where(visible[..., None], zt, self.text_mask_token.expand(B, L, -1))
        zt = zt + self.decoder_text_pe[:, :L] + self.dec_lang_token
        dkeep = torch.cat([torch.ones(B, N, dtype=torch.bool, device=ids.device), m.text_real], dim=1)
        dmask = attention_mask(dkeep, z.dtype)
        d = torch.cat([zi, zt], dim=1)
        for blk in self.decoder_blocks:
            d = blk(d, dmask)
        d = self.decoder_norm(d)

        # losses
        recon = masked_mse(self.decoder_patch_prediction(d[:, :N]), normalized_targets(img, self.patch),
                           m.image_mask)
        where = m.text_mask.nonzero(as_tuple=True)
        logits = self.decoder_lang_prediction(d[:, N:][where])               # [M, V]
        targets = ids[where]
        ce = F.cross_entropy(logits.float(), targets, reduction="none")
        correct = (logits.argmax(dim=-1) == targets).float()
        count = m.text_mask.sum(dim=1)
        has = count > 0
        if bool(has.any()):
            per_ex = torch.zeros(B, dtype=ce.dtype, device=ce.device).index_add(0, where[0], ce)
            per_acc = torch.zeros(B, dtype=ce.dtype, device=ce.device).index_add(0, where[0], correct)
            mlm = (per_ex[has] / count[has]).mean()
            acc = (per_acc[has] / count[has]).mean()
        else:                                                               # no word token anywhere
            mlm = ce.sum() * 0.0 + d.sum() * 0.0
            acc = torch.zeros((), device=d.device)
        loss = self.image_weight * recon + self.text_weight * mlm
        return {"loss": loss, "recon": recon, "mlm": mlm, "mlm_accuracy": acc.detach(),
                "mlm_ppl": torch.exp(mlm.detach())}

    # --------------------------------------------------------------------------------------- encode
    def encode(self, frames: torch.Tensor, language=None, mode: str = "multimodal") -> Encoded:
        """Unmasked encoder over all patches (+ caption tokens). `language`: None (the <NULL>
        caption), (input_ids, attention_mask) tensors, or captions (str / list of str, tokenised to
        cfg.max_lang_len; a single caption is tiled to the batch)."""
        if mode not in ("multimodal", "visual"):
            raise ValueError(f"mode must be 'multimodal' or 'visual', got {mode!r}")
        img = frames_of({"frames": frames}, 1)[:, 0]
        B, N = img.shape[0], self.n_patches
        ids, am = self._language(language, B, img.device)
        patches = self.patch2embed(img) + self.encoder_pe + self.img_token
        keep = torch.cat([torch.ones(B, N, dtype=torch.bool, device=img.device), am.bool()], dim=1)
        out = self._encoder(torch.cat([patches, self._text_tokens(ids)], dim=1), keep)
        if mode == "visual":
            return Encoded(out[:, :N], keep[:, :N], grid=(self.patch2embed.grid,) * 2)
        return Encoded(out, keep, grid=(self.patch2embed.grid,) * 2)
