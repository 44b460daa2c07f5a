"""Voltron: one language-driven masked autoencoder for V-Cond, V-Dual, V-Gen and the no-language ablation.

Parametrised by the number of frames k (1: V-Cond; 2: V-Dual, V-Gen), the generation probability
alpha (> 0 adds the language-generation decoder of V-Gen) and whether language is used at all.

Encoder: patch tokens of every frame (+ 2-D sin-cos PE, + frame embedding when k = 2, + image modality
token), one random mask per example shared by its frames, followed by the projected language tokens
(+ language modality token). Decoder: visible tokens + mask tokens back in raster order (+ decoder PE
and frame embedding), reconstructing normalised pixels of the masked patches; for V-Gen also the
caption, predicted word by word under a prefix mask (patches see patches; word t sees all patches and
words <= t), while the encoder gets the <NULL> caption for those generation examples.

`reference_compat=True` reproduces the authors' numerics (query-row padding masks, the LM loss over
the [SEP] -> [PAD] step); the default fixes both (key-padding masks; no loss on the step after
[SEP]). Same
losses for less work: training drops caption columns no example uses (default mode: padding is
inert there) and decodes words only for the examples that generate (`Block`'s two-stream prefix LM).
"""
from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

from .api import AuthorsCall
from .blocks import Block, RMSNorm, attention_mask, reference_init
from .config import ModelConfig
from .features import Encoded, frames_of
from pipeline.language import FrozenLanguageModel, load_tokenizer, null_language
from .patches import PatchEmbed, gather_tokens, masked_mse, normalized_targets, random_masking, sincos_2d


class Voltron(AuthorsCall, nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        if cfg.frames not in (1, 2):
            raise ValueError(f"Voltron takes k = 1 or 2 frames, got {cfg.frames}")
        if cfg.alpha > 0 and (cfg.frames != 2 or not cfg.use_language):
            raise ValueError("language generation (alpha > 0) needs k = 2 frames and language")
        self.cfg = cfg
        self.k, self.generates, self.has_language = cfg.frames, cfg.alpha > 0, cfg.use_language
        self.embed_dim, self.n_heads, self.patch = cfg.width, cfg.heads, cfg.patch
        D, Dd = cfg.width, cfg.decoder_width
        self.patch2embed = PatchEmbed(cfg.resolution, cfg.patch, D)
        self.n_patches = self.patch2embed.grid ** 2
        self.register_buffer("encoder_pe", sincos_2d(D, self.patch2embed.grid)[None])
        self.register_buffer("decoder_pe", sincos_2d(Dd, self.patch2embed.grid)[None])
        self.img_token = nn.Parameter(torch.zeros(1, 1, D))
        self.mask_token = nn.Parameter(torch.zeros(1, 1, Dd))
        if self.k == 2:
            self.ctx_enc_pe = nn.Parameter(torch.randn(1, 2, 1, D))
            self.ctx_dec_pe = nn.Parameter(torch.randn(1, 2, 1, Dd))
        self.encoder_blocks = nn.ModuleList(Block(D, cfg.heads, cfg.mlp_ratio) for _ in range(cfg.depth))
        self.encoder_norm = RMSNorm(D)
        self.encoder2decoder = nn.Linear(D, Dd)
        self.decoder_blocks = nn.ModuleList(Block(Dd, cfg.decoder_heads, cfg.mlp_ratio)
                                            for _ in range(cfg.decoder_depth))
        self.decoder_norm = RMSNorm(Dd)
        self.decoder_prediction = nn.Linear(Dd, cfg.patch ** 2 * 3)
        if self.has_language:
            self.lang_token = nn.Parameter(torch.zeros(1, 1, D))
        self._init_weights()
        if self.has_language:      # after the init pass, so the language model keeps its weights
            self.lm = FrozenLanguageModel(cfg.language, cfg.language_config)
            self.lang2encoder = nn.Linear(self.lm.dim, D)
            reference_init(self.lang2encoder)
            if self.generates:
                self.lang2decoder = nn.Linear(self.lm.dim, Dd)
                self.decoder_lang_prediction = nn.Linear(Dd, self.lm.vocab_size)
                for m in (self.lang2decoder, self.decoder_lang_prediction):
                    reference_init(m)
        self._tokenizer = None

    # --- initialisation (the reference's: Xavier-uniform Linear weights, tokens N(0, 0.02²)) ----------
    def _init_weights(self) -> None:
        self.apply(reference_init)
        for p in (self.img_token, self.mask_token, getattr(self, "lang_token", None)):
            if p is not None:
                nn.init.normal_(p, std=0.02)

    # --- language ------------------------------------------------------------------------------------
    @property
    def tokenizer(self):
        if self._tokenizer is None:
            self._tokenizer = load_tokenizer("minilm" if self.cfg.language == "random" else self.cfg.language)
        return self._tokenizer

    def tokenize(self, texts: list[str], device=None) -> tuple[torch.Tensor, torch.Tensor]:
        enc = self.tokenizer(list(texts), padding="max_length", truncation=True,
                             max_length=self.cfg.max_lang_len, return_tensors="pt")
        return enc["input_ids"].to(device), enc["attention_mask"].to(device)

    def _language(self, ids, mask, features=None) -> torch.Tensor:
        """Projected language tokens for the encoder (+ modality token)."""
        feats = features if features is not None else self.lm(ids, mask)
        return self.lang2encoder(feats.to(self.lang2encoder.weight.dtype)) + self.lang_token

    # --- encoder -------------------------------------------------------------------------------------
    def _patch_tokens(self, frames: torch.Tensor) -> torch.Tensor:
        """[B, k, 3, H, W] -> [B, k, N, D] with PE and frame embeddings."""
        B, k = frames.shape[:2]
        x = self.patch2embed(frames.flatten(0, 1)).view(B, k, self.n_patches, -1) + self.encoder_pe[:, None]
        return x + self.ctx_enc_pe if self.k == 2 else x

    def forward_encoder(self, patches: torch.Tensor, lang: torch.Tensor | None, lang_mask: torch.Tensor | None):
        """patches [B, k, M, D] (visible or all) and language tokens -> normalised patch outputs [B, k, M, D]
        and the language outputs (or None)."""
        B, k, M, D = patches.shape
        x = (patches + self.img_token[:, None]).reshape(B, k * M, D)
        mask = None
        if lang is not None:
            x = torch.cat([x, lang], dim=1)
            keep = torch.cat([torch.ones(B, k * M, dtype=torch.bool, device=x.device), lang_mask.bool()], 1)
            mask = attention_mask(keep, x.dtype, self.cfg.reference_compat)
        for block in self.encoder_blocks:
            x = block(x, mask)
        x = self.encoder_norm(x)
        return x[:, :k * M].reshape(B, k, M, D), (x[:, k * M:] if lang is not None else None)

    # --- decoder -------------------------------------------------------------------------------------
    def forward_decoder(self, visible: torch.Tensor, restore: torch.Tensor, gen: torch.Tensor | None = None,
                        gen_mask: torch.Tensor | None = None, gen_rows: torch.Tensor | None = None):
        """visible [B, k, M, D] -> patch predictions [B, k, N, P*P*3] (+ language logits [G, L, V] for the
        generation inputs `gen` [G, L, lm.dim] of batch rows `gen_rows`, None = all B)."""
        B, k, M, _ = visible.shape
        x = self.encoder2decoder(visible)
        x = torch.cat([x, self.mask_token[:, None].expand(B, k, self.n_patches - M, -1)], dim=2)
        x = gather_tokens(x, restore) + self.decoder_pe[:, None]
        if self.k == 2:
            x = x + self.ctx_dec_pe
        x = x.reshape(B, k * self.n_patches, -1)
        logits = None
        if gen is None:
            for block in self.decoder_blocks:
                x = block(x)
        else:    # prefix LM: patches see patches; word t sees all patches and words <= t
            words, L = self.lang2decoder(gen), gen.shape[1]
            causal = attention_mask(gen_mask.bool(), x.dtype,
                                    allowed=torch.ones(L, L, dtype=torch.bool, device=x.device).tril())
            mask = torch.cat([causal.new_ones(*causal.shape[:3], x.shape[1]), causal], dim=-1)
            for block in self.decoder_blocks:
                x, words = block(x, mask, words, gen_rows)
            logits = self.decoder_lang_prediction(self.decoder_norm(words))
        patches = self.decoder_prediction(self.decoder_norm(x)).view(B, k, self.n_patches, -1)
        return patches, logits

    # --- losses --------------------------------------------------------------------------------------
    def reconstruction_loss(self, frames: torch.Tensor, pred: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """Mean over frames of the masked normalised-pixel MSE (the mask is shared by the frames)."""
        losses = [masked_mse(pred[:, f], normalized_targets(frames[:, f], self.patch), mask) for f in range(self.k)]
        return sum(losses) / self.k

    def language_loss(self, logits: torch.Tensor, ids: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """Next-token cross-entropy averaged per caption, then over the generating captions given.
        Fixed mode counts real target tokens only; compat also trains the step after [SEP]."""
        ce = F.cross_entropy(logits[:, :-1].transpose(1, 2), ids[:, 1:], reduction="none")
        tok = (mask[:, :-1] if self.cfg.reference_compat else mask[:, 1:]).to(ce.dtype)
        per_example = (ce * tok).sum(1) / tok.sum(1).clamp(min=1)
        return per_example.mean()

    def _trim(self, ids: torch.Tensor, mask: torch.Tensor, *feats: torch.Tensor, extra: int = 0):
        """Drop trailing columns no caption uses (+ `extra` more, for the step after [SEP]). Exact when
        padded keys are masked: padding then changes nothing that is kept."""
        used = mask.bool().any(0).nonzero()
        n = min(int(used.max()) + 1 + extra if len(used) else 1, mask.shape[1])
        return (ids[:, :n], mask[:, :n], *(f[:, :n] if f is not None else None for f in feats))

    # --- the training forward ------------------------------------------------------------------------
    def forward(self, batch: dict, generator: torch.Generator | None = None) -> dict[str, torch.Tensor]:
        frames = frames_of(batch, self.k)
        B = frames.shape[0]
        keep_idx, restore, mask = random_masking(self.n_patches, B, self.cfg.mask_ratio, frames.device,
                                                 noise=batch.get("noise"), generator=generator)
        visible = gather_tokens(self._patch_tokens(frames), keep_idx)
        lang = lang_mask = gen = gen_mask = rows = None
        if self.has_language:
            ids, lang_mask = batch["input_ids"], batch["attention_mask"]
            features = batch.get("lang_features")
            if self.generates:
                weight = batch["generate"].bool()
                rows = weight.nonzero().squeeze(1)                          # the examples that generate
                if len(rows):
                    gen, gen_mask = self._trim(ids[rows], lang_mask[rows], extra=1)
                null_ids, null_mask = null_language(B, ids.shape[1], ids.device)
                w = weight[:, None]                                        # they condition on <NULL>
                ids, lang_mask = torch.where(w, null_ids, ids), torch.where(w, null_mask, lang_mask)
            if not self.cfg.reference_compat:       # compat: valid tokens attend to padding, keep it all
                ids, lang_mask, features = self._trim(ids, lang_mask, features)
            if self.generates and features is not None:                    # <NULL>'s features, as wide
                n = ids.shape[1]
                null_feats = self.lm(null_ids[:1, :n], null_mask[:1, :n]).to(features.dtype)
                features = torch.where(w[:, :, None], null_feats, features)
            lang = self._language(ids, lang_mask, features)
        latent, _ = self.forward_encoder(visible, lang, lang_mask)
        pred, logits = self.forward_decoder(latent, restore, None if gen is None else self.lm.embed(gen),
                                            gen_mask, rows)
        out = {"recon": self.reconstruction_loss(frames, pred, mask)}
        out["loss"] = self.cfg.recon_weight * out["recon"]
        if self.generates:
            lm_loss = self.language_loss(logits, gen, gen_mask) if gen is not None else pred.new_zeros(())
            out.update(lm=lm_loss, ppl=torch.exp(lm_loss.detach()), gen_fraction=weight.float().mean())
            out["loss"] = out["loss"] + self.cfg.lm_weight * lm_loss
        return out

    # --- representations -----------------------------------------------------------------------------
    def _language_input(self, language, B: int, device):
        if language is None:
            return null_language(B, self.cfg.max_lang_len, device)
        if isinstance(language, (list, tuple)) and language and isinstance(language[0], str):
            if len(language) not in (1, B):
                raise ValueError(f"{len(language)} captions for {B} images")
            ids, mask = self.tokenize(language, device)
            return (ids.expand(B, -1), mask.expand(B, -1)) if len(language) == 1 else (ids, mask)
        ids, mask = language
        return ids.to(device), mask.to(device)

    def encode(self, frames: torch.Tensor, language=None, mode: str = "multimodal") -> Encoded:
        """Token features of the unmasked encoder. k = 2 models take [B, 2, 3, H, W] and return the
        later frame's patches (the first frame's are dropped, as the reference does). `language`: a
        list of captions (one is tiled), (input_ids, attention_mask), or None (the <NULL> caption).
        mode "multimodal": patches then language tokens; "visual": the patch rows only."""
        if mode not in ("multimodal", "visual"):
            raise ValueError(f"mode must be 'multimodal' or 'visual', got {mode!r}")
        x = frames[:, None] if frames.dim() == 4 else frames
        x = frames_of({"frames": x}, self.k)
        B = x.shape[0]
        lang = lang_mask = None
        if self.has_language:
            ids, lang_mask = self._language_input(language, B, x.device)
            lang = self._language(ids, lang_mask)
        patches, lang_out = self.forward_encoder(self._patch_tokens(x), lang, lang_mask)
        tokens = patches[:, -1]
        keep = torch.ones(B, tokens.shape[1], dtype=torch.bool, device=x.device)
        if mode == "multimodal" and lang_out is not None:
            tokens, keep = torch.cat([tokens, lang_out], 1), torch.cat([keep, lang_mask.bool()], 1)
        return Encoded(tokens, keep, grid=(self.patch2embed.grid,) * 2)

    @torch.no_grad()
    def score(self, frames: torch.Tensor, utterances: list[str], reduction: str = "mean") -> torch.Tensor:
        """V-Gen's log-likelihood of each utterance given (first, current) frames: [B, U].
        reduction "mean" (per token, as the reference's score) or "sum" (the caption's total)."""
        if not self.generates:
            raise ValueError("score() needs a language-generating model (v-gen)")
        x = frames_of({"frames": frames[None] if frames.dim() == 4 else frames}, self.k)
        B, U = x.shape[0], len(utterances)
        ids0, mask0 = null_language(B, self.cfg.max_lang_len, x.device)
        latent, _ = self.forward_encoder(self._patch_tokens(x), self._language(ids0, mask0), mask0)
        ids, mask = self._trim(*self.tokenize(utterances, x.device), extra=1)
        latent = latent.repeat_interleave(U, 0)
        ids, mask = ids.repeat(B, 1), mask.repeat(B, 1)
        restore = torch.arange(self.n_patches, device=x.device).expand(B * U, -1)
        _, logits = self.forward_decoder(latent, restore, self.lm.embed(ids), mask)
        logp = -F.cross_entropy(logits[:, :-1].transpose(1, 2), ids[:, 1:], reduction="none")
        tok = (mask[:, :-1] if self.cfg.reference_compat else mask[:, 1:]).to(logp.dtype)
        total = (logp * tok).sum(1)
        out = total / tok.sum(1).clamp(min=1) if reduction == "mean" else total
        return out.view(B, U)

