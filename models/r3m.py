"""R-R3M: R3M's objectives (time contrast + language-conditioned progress reward) on Sth-Sth quintets,
with a ViT-S ("r3m-vit", the reference's `VR3M`) or a ResNet-50 ("r3m-rn50", `VRN3M`) encoder
(voltron-robotics 1.1.0's `voltron/models/reproductions/vr3m.py` and `vrn3m.py`).

Inputs are pixel values in 0-255 as floats, *not* normalised (the R3M models' preprocessing).
A frame's representation is the mean of its encoder tokens (ViT: 196 patch tokens after the final
LayerNorm; ResNet: the 7x7 cells of the last feature map, i.e. global average pooling).

Language. The caption's sentence vector is the frozen LM's last hidden state averaged over positions.
By default only real tokens are averaged (attention mask); `cfg.reference_compat=True` averages all L
positions, padding included, as the reference does (needed to reproduce its released weights).

Randomness. The cross-batch negatives come from random batch permutations, drawn from the `generator`
passed to `forward` (else torch's global one) in a fixed order: 3 for TCN, then 3 for each of the three
language terms.
"""
from __future__ import annotations

import math

import torch
import torch.nn as nn

from . import draws
from .api import AuthorsCall
from .blocks import Block, reference_init
from .config import ModelConfig
from .features import Encoded, frames_of
from pipeline.language import FrozenLanguageModel, load_tokenizer
from .patches import PatchEmbed, sincos_2d
from .resnet import resnet50

ARCHS = ("r3m-vit", "r3m-rn50")


def reward_head(in_dim: int, hidden: int = 1024) -> nn.Sequential:
    """concat(z_initial, z_t, l) -> progress reward in (0, 1): 4 x (Linear, ReLU), Linear, Sigmoid."""
    layers, d = [], in_dim
    for _ in range(4):
        layers += [nn.Linear(d, hidden), nn.ReLU()]
        d = hidden
    return nn.Sequential(*layers, nn.Linear(hidden, 1), nn.Sigmoid())


def pool_language(features: torch.Tensor, mask: torch.Tensor | None, masked: bool = True) -> torch.Tensor:
    """[B, L, D] -> [B, D]: mean over real tokens (`masked` and a mask given) or over all L positions."""
    if not masked or mask is None:
        return features.mean(dim=1)
    m = mask.to(features.dtype)[..., None]
    return (features * m).sum(dim=1) / m.sum(dim=1).clamp(min=1.0)


def info_nce(pos: torch.Tensor, hard: torch.Tensor, negs: torch.Tensor, eps: float = 1e-8) -> torch.Tensor:
    """Per example -log(eps + e^pos / (eps + e^pos + e^hard + sum e^negs)), the reference's form.
    pos, hard [B]; negs [B, n]."""
    num = torch.exp(pos)
    den = eps + num + torch.exp(hard) + torch.exp(negs).sum(dim=-1)
    return -torch.log(eps + num / den)


def similarity(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """TCN similarity: negative Euclidean distance."""
    return -torch.linalg.vector_norm(a - b, dim=-1)


def permutations(n: int, count: int, device, generator: torch.Generator | None = None) -> list[torch.Tensor]:
    """`count` random permutations of the batch (an example may be paired with itself, as in the reference)."""
    return [draws.randperm(n, device=device, generator=generator) for _ in range(count)]


def tcn_loss(zi, zj, zk, perms, eps: float = 1e-8) -> tuple[torch.Tensor, torch.Tensor]:
    """Time contrast on (s_i, s_j, s_k), i < j < k: anchors s_i (positive s_j) and s_j (positive s_k),
    shared hard negative (s_i, s_k), cross-batch negatives (s_i, s_i[p]) / (s_j, s_j[p]).
    Returns (loss, accuracy = fraction of anchors whose positive beats the hard negative)."""
    pos_i, pos_j, hard = similarity(zi, zj), similarity(zj, zk), similarity(zi, zk)
    neg_i = torch.stack([similarity(zi, zi[p]) for p in perms], dim=-1)
    neg_j = torch.stack([similarity(zj, zj[p]) for p in perms], dim=-1)
    loss = ((info_nce(pos_i, hard, neg_i, eps) + info_nce(pos_j, hard, neg_j, eps)) / 2).mean()
    acc = ((pos_i > hard).float().mean() + (pos_j > hard).float().mean()) / 2
    return loss, acc.detach()


def alignment_loss(reward, z0, zi, zj, zk, zg, lang, perms, eps: float = 1e-8
                   ) -> tuple[torch.Tensor, torch.Tensor]:
    """Language alignment: for each (positive, in-context negative) of (R(0, g), R(0, 0)), (R(0, j), R(0, i)),
    (R(0, k), R(0, j)), plus cross-batch negatives R(0[p], later[p]) with the anchor's caption kept;
    `perms` holds 3 lists, one per term. Returns (mean loss over the terms, mean accuracy pos > in-context)."""
    terms = ((zg, z0), (zj, zi), (zk, zj))
    losses, accs = [], []
    for (later, earlier), ps in zip(terms, perms):
        pos, hard = reward(z0, later, lang), reward(z0, earlier, lang)
        negs = torch.stack([reward(z0[p], later[p], lang) for p in ps], dim=-1)
        losses.append(info_nce(pos, hard, negs, eps).mean())
        accs.append((pos > hard).float().mean())
    return torch.stack(losses).mean(), torch.stack(accs).mean().detach()


class R3M(AuthorsCall, nn.Module):
    """R3M on a ViT-S or ResNet-50 encoder, built from a `ModelConfig` (`arch` "r3m-vit" | "r3m-rn50";
    the ResNet ignores width/depth/heads/patch)."""

    has_language = True

    def __init__(self, cfg: ModelConfig, reward_dim: int = 1024, n_negatives: int = 3, eps: float = 1e-8,
                 l1_weight: float = 1e-5, l2_weight: float = 1e-5, tcn_weight: float = 1.0,
                 lang_weight: float = 1.0):
        super().__init__()
        if cfg.arch not in ARCHS:
            raise ValueError(f"R3M needs arch in {ARCHS}, got {cfg.arch!r}")
        self.cfg, self.arch, self.reference_compat = cfg, cfg.arch, cfg.reference_compat
        self._tokenizer = None
        self.n_negatives, self.eps = n_negatives, eps
        self.l1_weight, self.l2_weight = l1_weight, l2_weight
        self.tcn_weight, self.lang_weight = tcn_weight, lang_weight
        lm = FrozenLanguageModel(cfg.language, cfg.language_config)   # assigned last: keeps its weights

        if cfg.arch == "r3m-vit":
            self.embed_dim, self.n_heads = cfg.width, cfg.heads
            self.patch2embed = PatchEmbed(cfg.resolution, cfg.patch, cfg.width)
            self.pe = nn.Parameter(sincos_2d(cfg.width, self.patch2embed.grid)[None], requires_grad=False)
            self.blocks = nn.ModuleList([Block(cfg.width, cfg.heads, cfg.mlp_ratio, voltron=False)
                                         for _ in range(cfg.depth)])
            self.norm = nn.LayerNorm(cfg.width, eps=1e-6)
        else:
            self.resnet = resnet50()
            self.embed_dim, self.n_heads = self.resnet.out_dim, None
        self.language_reward = reward_head(2 * self.embed_dim + lm.dim, reward_dim)
        self.apply(reference_init)
        self.lm = lm

    # --- vision ---------------------------------------------------------------------------------
    def tokens(self, x: torch.Tensor) -> torch.Tensor:
        """[N, 3, H, W] (0-255) -> encoder tokens [N, T, E] (ViT patches / ResNet final-map cells)."""
        if self.arch == "r3m-rn50":
            return self.resnet(x).flatten(2).transpose(1, 2)
        x = self.patch2embed(x) + self.pe
        for block in self.blocks:
            x = block(x)
        return self.norm(x)

    def embed(self, x: torch.Tensor) -> torch.Tensor:
        """[N, 3, H, W] -> the R3M representation [N, E] (mean of the tokens)."""
        return self.tokens(x).mean(dim=1)

    def encode(self, frames: torch.Tensor, language=None, mode: str = "visual") -> Encoded:
        """frames [B, 3, H, W] or [B, 1, 3, H, W] -> Encoded(tokens [B, T, E]). `language` is accepted for
        API uniformity and ignored: R3M encodes vision only."""
        if mode != "visual":
            raise ValueError(f"R3M encodes vision only: mode must be 'visual', got {mode!r} "
                             f"(it has no multimodal tokens)")
        x = frames_of({"frames": frames}, 1)[:, 0]
        t = self.tokens(x)
        side = math.isqrt(t.shape[1])          # ViT patches or the ResNet's final map, both square
        return Encoded(t, torch.ones(t.shape[:2], dtype=torch.bool, device=t.device), grid=(side, side))

    # --- language -------------------------------------------------------------------------------
    def tokenize(self, texts, device=None) -> tuple[torch.Tensor, torch.Tensor]:
        """Captions -> (input_ids, attention_mask) [B, max_lang_len], padded as in training."""
        if self._tokenizer is None:
            self._tokenizer = load_tokenizer(self.cfg.language)
        texts = [texts] if isinstance(texts, str) else list(texts)
        enc = self._tokenizer(texts, padding="max_length", truncation=True, max_length=self.cfg.max_lang_len,
                              return_tensors="pt")
        return enc["input_ids"].to(device), enc["attention_mask"].to(device)

    def sentence(self, input_ids=None, attention_mask=None, features=None) -> torch.Tensor:
        """The caption vector [B, D_lm]: pooled cached `features` [B, L, D_lm] if given, else the LM's."""
        if features is None:
            features = self.lm(input_ids, attention_mask)
        return pool_language(features, attention_mask, masked=not self.reference_compat)

    def reward(self, z_initial: torch.Tensor, z_t: torch.Tensor, lang: torch.Tensor) -> torch.Tensor:
        """Progress reward [B] in (0, 1) of reaching z_t from z_initial under caption vector `lang`."""
        return self.language_reward(torch.cat([z_initial, z_t, lang], dim=-1)).squeeze(-1)

    def score(self, frames_initial: torch.Tensor, frames_current: torch.Tensor, language) -> torch.Tensor:
        """Reward [B] for (initial, current, caption); frames [B, 3, H, W] or [B, 1, 3, H, W].
        `language`: a caption or list of captions; (input_ids, attention_mask); (cached features
        [B, L, D_lm], attention_mask); or cached features alone ([B, L, D_lm], averaged over all L, or an
        already pooled [B, D_lm]). One caption is broadcast to every frame pair."""
        z0 = self.embed(frames_of({"frames": frames_initial}, 1)[:, 0])
        zt = self.embed(frames_of({"frames": frames_current}, 1)[:, 0])
        if isinstance(language, str) or (isinstance(language, (list, tuple)) and isinstance(language[0], str)):
            language = self.tokenize(language, z0.device)
        if isinstance(language, (tuple, list)):
            first, mask = language
            lang = self.sentence(features=first, attention_mask=mask) if first.is_floating_point() \
                else self.sentence(first, mask)
        elif language.dim() == 3:
            lang = pool_language(language, None)
        else:
            lang = language
        return self.reward(z0, zt, lang.expand(z0.shape[0], -1))

    # --- training -------------------------------------------------------------------------------
    def forward(self, batch: dict, generator: torch.Generator | None = None) -> dict[str, torch.Tensor]:
        """Quintet batch (frames [B, 5, 3, H, W] = initial, s_i, s_j, s_k, final; input_ids, attention_mask;
        optional lang_features) -> losses and accuracies."""
        frames = frames_of(batch, 5)
        B = frames.shape[0]
        z = self.embed(frames.flatten(0, 1)).view(B, 5, -1)
        lang = self.sentence(batch.get("input_ids"), batch.get("attention_mask"), batch.get("lang_features"))
        z0, zi, zj, zk, zg = z.unbind(dim=1)

        perms = permutations(B, self.n_negatives, z.device, generator)
        tcn, tcn_acc = tcn_loss(zi, zj, zk, perms, self.eps)
        lang_perms = [permutations(B, self.n_negatives, z.device, generator) for _ in range(3)]
        align, lang_acc = alignment_loss(self.reward, z0, zi, zj, zk, zg, lang, lang_perms, self.eps)

        l1 = z.abs().sum(dim=-1).mean()
        l2 = torch.linalg.vector_norm(z, dim=-1).mean()
        loss = self.l1_weight * l1 + self.l2_weight * l2 + self.tcn_weight * tcn + self.lang_weight * align
        return {"loss": loss, "tcn": tcn, "lang": align, "l1": l1, "l2": l2,
                "tcn_accuracy": tcn_acc, "lang_accuracy": lang_acc}
