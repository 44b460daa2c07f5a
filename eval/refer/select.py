"""Referring by selection (`python -m eval refer --protocol select`): the candidates are the image's
annotated objects and a head picks the one the sentence names.

Why a second protocol: the paper's box regression (eval/refer/task.py) gives no partial credit, and a
vision-only backbone's pooled vector meets the sentence only after pooling, so it cannot depend on
which object is named; on the proxy no features beat the mean box. Here every candidate is one object
of the image's instance label map (OCID's layout, so real OCID-Ref runs too). Its region feature is
the mean of the backbone's patch tokens weighted by how much of each patch its tight box covers (at
token resolution: a 16-px ViT's 14 x 14 grid, ResNet-50's 7 x 7 map), followed by the box itself
(x, y, w, h) / 224, so that a featurizer without image content still knows where each candidate is
and scores at the sentence-and-position floor, not below it. Backbones that take language encode
each (image, sentence); vision-only ones encode each image once and the frozen language pathway's
sentence vector meets every region before the choice (`SelectHead`). The head is trained with
cross-entropy over the image's candidates; `acc` is the fraction of test sentences whose object is
chosen, per clutter level (and per sentence type in details.json), with chance (the mean 1 / N)
beside it. `--blind true` trains the same head without the sentence (and the backbone without it):
the sentence-blind baseline on the same region features.

A sentence's object is the candidate whose box best matches the sentence's box (IoU >= MATCH_IOU; the
proxy's boxes are the segmentation's own); sentences without one are counted in details.json
("unmatched") and left out, never silently.
"""
from __future__ import annotations

import functools
import hashlib
from dataclasses import dataclass, replace

import torch
import torch.nn as nn
import torch.nn.functional as F

from models import Encoded

from ..features import features, standardized
from ..featurizer import map_heads
from ..fit import fit, predict
from . import data as ocid
from .data import CLUTTER
from .metrics import pairwise_iou

MATCH_IOU = 0.5
BOX = 4                 # a region's last dimensions: its box (x, y, w, h) / 224
HEADLINE = {"acc": ("acc", None), "acc_free": ("free_acc", 0), "acc_touching": ("touching_acc", 1),
            "acc_stacked": ("stacked_acc", 2)}     # name -> (test key, clutter split)
SIDE = ocid.IMAGE_RES


def coverage(boxes: torch.Tensor, grid: tuple[int, int], side: int = SIDE) -> torch.Tensor:
    """[K, gh * gw] weights: the fraction of each box (x, y, w, h in `side`-px units; at least 1 px)
    that falls in each cell of a row-major gh x gw grid over the image."""
    gh, gw = grid
    x1, y1 = boxes[:, 0].float(), boxes[:, 1].float()
    x2, y2 = x1 + boxes[:, 2].float().clamp(min=1), y1 + boxes[:, 3].float().clamp(min=1)

    def overlap(lo, hi, n):        # [K, n] length of [lo, hi) inside each of n cells
        edges = torch.arange(n + 1, dtype=torch.float32) * (side / n)
        return (torch.minimum(hi[:, None], edges[None, 1:]) - torch.maximum(lo[:, None], edges[None, :-1])).clamp(min=0)

    w = (overlap(y1, y2, gh)[:, :, None] * overlap(x1, x2, gw)[:, None, :]).flatten(1)
    return w / w.sum(1, keepdim=True).clamp(min=1e-12)


class SelectData:
    """The OCID-Ref split as selection examples: each matched sentence, its image's candidates and the
    index of its object among them."""

    def __init__(self, sp):
        self.sp, self.ds, self.root, self.digest = sp, sp.ds, sp.root, sp.digest
        objects = {s: ocid.object_boxes(sp.ds.image_path(s)) for s in sp.ds.scenes}
        self.scenes = list(sp.ds.scenes)
        self.row = {s: i for i, s in enumerate(self.scenes)}
        self.kmax = max(len(v) for v in objects.values())
        self.boxes = torch.zeros(len(self.scenes), self.kmax, 4)
        self.count = torch.zeros(len(self.scenes), dtype=torch.long)
        self.instance = torch.zeros(len(self.scenes), self.kmax, dtype=torch.long)
        for s, objs in objects.items():
            r = self.row[s]
            self.count[r] = len(objs)
            for k, (iid, box) in enumerate(objs):
                self.boxes[r, k], self.instance[r, k] = torch.tensor(box, dtype=torch.float32), iid
        self.candidates = torch.arange(self.kmax)[None] < self.count[:, None]          # [S, K]
        self.exprs, target, self.unmatched, self.bounds = [], [], [], {}
        for split in ocid.SPLITS:
            start = len(self.exprs)
            for i in sp.bounds[split].tolist():
                e, r = sp.exprs[i], self.row[sp.exprs[i].scene_path]
                iou = pairwise_iou(self.boxes[r, :self.count[r]], sp.boxes[i].expand(int(self.count[r]), 4))
                if len(iou) == 0 or float(iou.max()) < MATCH_IOU:
                    self.unmatched.append(e.sentence_id)
                    continue
                self.exprs.append(e)
                target.append(int(iou.argmax()))
            self.bounds[split] = torch.arange(start, len(self.exprs))
        if not len(self.bounds["test"]) or not len(self.bounds["train"]):
            raise ocid.DataError(f"{sp.root}: no sentence of the train or test split matches an object of its "
                                 f"label image (IoU >= {MATCH_IOU})")
        self.target = torch.tensor(target)
        self.scene_of = torch.tensor([self.row[e.scene_path] for e in self.exprs])
        self.clutter = torch.tensor([e.clutter for e in self.exprs])
        self.kinds = sorted({e.kind for e in self.exprs if e.kind})
        self.kind = torch.tensor([self.kinds.index(e.kind) if e.kind else -1 for e in self.exprs])
        test = self.bounds["test"]
        self.groups = sorted({self.exprs[i].scene_path for i in test.tolist()})
        where = {s: g for g, s in enumerate(self.groups)}
        self.group_of = torch.tensor([where[self.exprs[i].scene_path] for i in test.tolist()])
        self.labels_digest = hashlib.sha256(self.boxes.numpy().tobytes() + self.count.numpy().tobytes()).hexdigest()[:16]
        self.about = (f"{', '.join(f'{s} {len(v)}' for s, v in self.bounds.items())} sentences over "
                      f"{len(self.scenes)} images, up to {self.kmax} objects an image")

    def inputs(self) -> "SelectInputs":
        return SelectInputs(self.target, self.bounds, self.clutter[self.bounds["test"]], self.kind[self.bounds["test"]],
                            self.group_of, len(self.groups), self.kinds,
                            self.count[self.scene_of[self.bounds["test"]]])


@dataclass
class SelectInputs:
    """What one seed's head needs besides the table (pickled to workers: tensors only)."""
    target: torch.Tensor              # [E] the object's index among its image's candidates
    bounds: dict                      # split -> example ids
    clutter: torch.Tensor             # [T] clutter level of each test sentence
    kind: torch.Tensor                # [T] sentence type index (-1: none)
    group_of: torch.Tensor            # [T] test image of each test sentence
    n_groups: int
    kinds: list
    n_candidates: torch.Tensor        # [T] candidates of each test sentence's image

    def counts(self, hits: torch.Tensor) -> tuple[dict, dict]:
        """Per headline metric and per sentence type: hits and sentences of each test image."""
        def per_group(keep):
            num = torch.zeros(self.n_groups).index_add_(0, self.group_of, (hits & keep).float())
            den = torch.zeros(self.n_groups).index_add_(0, self.group_of, keep.float())
            return [int(v) for v in num], [int(v) for v in den]
        every = torch.ones_like(hits)
        headline = {name: per_group(every if split is None else self.clutter == split)
                    for name, (_, split) in HEADLINE.items()}
        return headline, {f"acc_{k}": per_group(self.kind == i) for i, k in enumerate(self.kinds)}

    def scores(self, hits: torch.Tensor) -> dict:
        out = {"acc": float(hits.float().mean())}
        for c, name in enumerate(CLUTTER):
            sel = self.clutter == c
            if sel.any():
                out[f"{name}_acc"] = float(hits[sel].float().mean())
        return out


class Context(nn.Module):
    """One pre-norm self-attention layer over an image's candidates (absent ones masked): lets a
    candidate's score depend on the others (relations, superlatives). Written out because CPU
    `nn.TransformerEncoderLayer` with a padding mask is ~10x slower at this size."""

    def __init__(self, width: int, heads: int):
        super().__init__()
        self.heads, self.norm, self.qkv, self.out = heads, nn.LayerNorm(width), nn.Linear(width, 3 * width), nn.Linear(width, width)

    def forward(self, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        B, K, W = x.shape
        q, k, v = self.qkv(self.norm(x)).view(B, K, 3, self.heads, W // self.heads).permute(2, 0, 3, 1, 4)
        a = torch.einsum("bhid,bhjd->bhij", q, k) * (W // self.heads) ** -0.5
        a = a.masked_fill(~mask[:, None, None, :], -1e9).softmax(-1)
        return x + self.out(torch.einsum("bhij,bhjd->bhid", a, v).transpose(1, 2).reshape(B, K, W))


class SelectHead(nn.Module):
    """Candidate regions [B, K, D + 4] (and the sentence's frozen text tokens) -> a score per candidate [B, K]:
    each region's pooled tokens and its box are projected apart and summed (so the 4 box numbers keep
    their say beside hundreds of token dimensions: measured on the proxy at 2 seeds, position-only
    tokens 0.432 -> 0.450 acc, raw pixels 0.525 -> 0.536, noise 0.393 -> 0.421); given a sentence,
    it is multiplied with and added to that (the sentence meets every region before the choice),
    then one self-attention layer lets candidates be compared (relations, superlatives) before a
    linear score; absent candidates score -inf.
    `sentence_row`: row 0 of the regions is the backbone's own sentence vector (a language-taking
    backbone's language tokens, pooled), which then plays the pathway's part."""

    def __init__(self, dim: int, text_dim: int | None, width: int = 64, heads: int = 4, sentence_row: bool = False):
        super().__init__()
        if sentence_row and text_dim:
            raise ValueError("the sentence comes either from the backbone (sentence_row) or from the pathway, not both")
        self.sentence_row = sentence_row
        text_dim = dim if sentence_row else text_dim
        self.region, self.box, self.region_norm = nn.Linear(dim - BOX, width), nn.Linear(BOX, width), nn.LayerNorm(width)
        self.sentence = nn.Linear(text_dim, width) if text_dim else None
        self.meet = nn.Sequential(nn.Linear(2 * width if text_dim else width, width), nn.GELU())
        self.context = Context(width, map_heads(width, heads))
        self.score = nn.Sequential(nn.LayerNorm(width), nn.Linear(width, 1))

    def forward(self, vis: Encoded, text: Encoded | None = None) -> torch.Tensor:
        if self.sentence_row:
            text = Encoded(vis.tokens[:, :1], vis.mask[:, :1])
            vis = Encoded(vis.tokens[:, 1:], vis.mask[:, 1:])
        t = vis.tokens
        h = self.region_norm(self.region(t[..., :-BOX]) + self.box(t[..., -BOX:]))
        if self.sentence is not None:
            if text is None:
                raise ValueError("this head was built to read the sentence but got no text tokens")
            w = text.mask.to(text.tokens.dtype)[..., None]
            q = self.sentence((text.tokens * w).sum(1) / w.sum(1).clamp(min=1))[:, None].expand_as(h)
            h = self.meet(torch.cat([h * q, h + q], -1))
        else:
            h = self.meet(h)
        h = self.context(h, vis.mask)
        return self.score(h).squeeze(-1).masked_fill(~vis.mask, float("-inf"))


def regions(enc: Encoded, rows: torch.Tensor, data: SelectData, weights: dict, sentence: bool = False) -> Encoded:
    """Each item's candidates as [B, K, D + 4] (pooled tokens, then the box / 224) with mask [B, K].
    Tokens without a patch grid (one vector, R-R3M's released interface) give every candidate their
    mean. `sentence`: a first row holds the mean of the tokens after the patch grid (a language-taking
    backbone's language tokens; zeros if it returns none)."""
    patches = enc.tokens[:, enc.n_cls:]
    grid = enc.grid
    gridded = grid is not None and grid[0] * grid[1] <= patches.shape[1]
    if gridded:
        if grid not in weights:
            weights[grid] = torch.stack([coverage(b, grid) for b in data.boxes])          # [S, K, G]
        pooled = torch.einsum("bkg,bgd->bkd", weights[grid][rows], patches[:, :grid[0] * grid[1]].float())
    else:
        m = enc.mask.float()[..., None]
        pooled = ((enc.tokens.float() * m).sum(1) / m.sum(1).clamp(min=1))[:, None].expand(-1, data.kmax, -1)
    mask = data.candidates[rows]
    tokens = torch.cat([pooled, data.boxes[rows] / SIDE], -1) * mask[..., None]
    if sentence:
        after = enc.n_cls + (grid[0] * grid[1] if gridded else enc.tokens.shape[1])
        m = enc.mask[:, after:].float()[..., None]
        vec = (enc.tokens[:, after:].float() * m).sum(1) / m.sum(1).clamp(min=1)
        tokens = torch.cat([F.pad(vec, (0, BOX))[:, None], tokens], 1)
        mask = torch.cat([torch.ones(len(mask), 1, dtype=torch.bool), mask], 1)
    return Encoded(tokens, mask, n_cls=int(sentence))


def select_features(model, data: SelectData, cfg, cache, pathway):
    """Language-taking backbones: one item per (image, sentence); the others one per image, the
    sentence through the pathway (unless blind). Items are kept as their candidates' regions."""
    ds, exprs = data.ds, data.exprs
    image = functools.lru_cache(maxsize=None)(lambda scene: ocid.load_image(ds.image_path(scene)))
    language = model.accepts_language and not cfg.blind
    if language:
        items, index, texts = len(exprs), range(len(exprs)), None
        rows = data.scene_of
        load_item = lambda i: (image(exprs[i].scene_path), exprs[i].sentence)  # noqa: E731
    else:
        items, index, rows = len(data.scenes), data.scene_of.tolist(), torch.arange(len(data.scenes))
        texts = None if cfg.blind else [e.sentence for e in exprs]
        load_item = lambda i: (image(data.scenes[i]), None)  # noqa: E731
    weights: dict = {}
    reduce = lambda enc, items_: regions(enc, rows[torch.tensor(list(items_))], data, weights, language)  # noqa: E731
    table, path, hit = features("refer", model, items=items, load_item=load_item, index=index, texts=texts,
                                data_digest=ds.digest, preprocessing=ocid.PREPROCESSING,
                                pathway=None if cfg.blind else pathway, cache=cache, precision=cfg.precision,
                                reduce=reduce, reduction=f"select-regions-v1:box-coverage{':sentence-row' if language else ''}:{data.labels_digest}"
                                + (":blind" if cfg.blind else ""))
    return table, path, hit, {"candidates": data.kmax, "sentence": "backbone" if language else
                              None if cfg.blind else "pathway"}


def evaluate(head: nn.Module, table, ids: torch.Tensor, target: torch.Tensor, batch_size: int) -> tuple[dict, torch.Tensor]:
    scores = predict(head, table, ids, batch_size)
    hits = scores.argmax(1) == target[ids]
    return {"loss": float(F.cross_entropy(scores, target[ids])), "acc": float(hits.float().mean())}, hits


def train_seed(heads: int, table, si: SelectInputs, cfg, seed: int) -> dict:
    train, val, test = si.bounds["train"], si.bounds["val"], si.bounds["test"]
    t = standardized(table, table.index[train]) if cfg.standardize else table
    torch.manual_seed(seed)
    own = t.n_cls == 1                  # row 0: a language backbone's own sentence vector
    head = SelectHead(t.dim, None if cfg.blind or own else t.text_dim, cfg.width or 64, heads, sentence_row=own)
    validate = (lambda h: evaluate(h, t, val, si.target, cfg.eval_batch_size)[0]) if len(val) else \
        (lambda h: {"acc": 0.0})
    result = fit(head, t, train, si.target, F.cross_entropy, validate, "acc", replace(cfg, seed=seed))
    head.load_state_dict(result.state)
    test_scores, hits = evaluate(head, t, test, si.target, cfg.eval_batch_size)
    headline, by_type = si.counts(hits)
    return {"seed": seed, "selected_epoch": result.epoch, "validation": validate(head),
            "test": {**si.scores(hits), "loss": test_scores["loss"]}, "history": result.history,
            "counts": headline, "breakdown_counts": by_type}


def baseline_runs(name: str, data: SelectData, cfg, seeds: list[int]) -> list[dict]:
    """random-object (a uniform candidate) and newest-object (the largest instance id), sentence-blind."""
    si, test = data.inputs(), data.bounds["test"]
    rows, runs = data.scene_of[test], []
    for seed in seeds:
        if name == "newest-object":
            pick = data.instance[rows].argmax(1)
        elif name == "random-object":
            gen = torch.Generator().manual_seed(seed)
            pick = (torch.rand(len(test), generator=gen) * data.count[rows]).long()
        else:
            raise ValueError(f"{name} is not a selection baseline; choose random-object or newest-object")
        hits = pick == data.target[test]
        headline, by_type = si.counts(hits)
        runs.append({"seed": seed, "test": si.scores(hits), "counts": headline, "breakdown_counts": by_type})
    return runs


def details(data: SelectData, cfg, pathway) -> dict:
    """Chance (the mean of 1 / N over test sentences, per clutter level) and the protocol's counts."""
    si = data.inputs()
    inverse = 1.0 / si.n_candidates.float()
    chance = {"acc": round(float(inverse.mean()), 4)}
    for c, name in enumerate(CLUTTER):
        if (si.clutter == c).any():
            chance[f"acc_{name}"] = round(float(inverse[si.clutter == c].mean()), 4)
    return {"protocol": "select", "chance": chance, "n": {s: len(v) for s, v in data.bounds.items()},
            "test_images": len(data.groups), "unmatched": {"count": len(data.unmatched), "sentence_ids": data.unmatched[:50]},
            "candidates": {"max": data.kmax, "mean": round(float(data.count.float().mean()), 2)},
            "sentence_types": {k: int((data.kind == i).sum()) for i, k in enumerate(data.kinds)},
            "blind": cfg.blind, "language_pathway": None if pathway is None or cfg.blind else pathway.identity,
            "selection": {"epoch": "max validation acc"}}


def describe(r: dict) -> str:
    return (f"epoch {r['selected_epoch']}, val acc {r['validation'].get('acc', float('nan')):.3f}, "
            f"test acc {r['test'].get('acc', float('nan')):.3f}")
