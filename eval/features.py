"""Frozen features, computed once per (backbone, data, preprocessing) and cached; heads train on them.

A task describes its data as *items* (distinct network inputs: an image, or an image with its
expression for language-taking backbones) and *examples* (what the head is trained on), each example
pointing at one item. Vision-only backbones thus encode each image once however many expressions
refer to it, and get the expression as separate frozen text tokens from `LanguagePathway`.

The cache file is ``<cache>/<task>/<key>.safetensors`` where the key is the sha256 of everything the
features depend on: the featurizer's identity (weights digest), the data's content digest, the task's
preprocessing version and the language inputs. The pathway's text tokens depend only on the pathway
and the sentences, so they are cached apart (``<cache>/text/<key>.safetensors``) and computed once
for every vision-only backbone, baseline and calibration rung that reads the same sentences (on the
refer proxy ~50 s each on 2 cores). Tokens are stored fp16 (as the reference's precision-agnostic
heads need only that), written atomically.
"""
from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import torch
from pipeline.progress import progress
from safetensors.torch import load_file, save_file

from models import Encoded
from pipeline.io import atomic_output, write_json

from .featurizer import LanguagePathway


def cache_root(override: str | os.PathLike | None = None) -> Path:
    """$VOLTRON_EVAL_CACHE, else ~/.cache/voltron-repro/eval (or `override`)."""
    if override is not None:
        return Path(override)
    env = os.environ.get("VOLTRON_EVAL_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "voltron-repro" / "eval"


@dataclass
class FeatureTable:
    tokens: torch.Tensor              # [M, N, D] fp16, one row per item
    mask: torch.Tensor                # [M, N] bool
    index: torch.Tensor               # [E] long: example -> item row
    text: torch.Tensor | None = None  # [E, L, Dt] fp16 language-pathway tokens, or None
    text_mask: torch.Tensor | None = None
    n_cls: int = 0
    grid: tuple[int, int] | None = None

    def __len__(self) -> int:
        return len(self.index)

    def batch(self, ids: torch.Tensor) -> tuple[Encoded, Encoded | None]:
        rows = self.index[ids]
        vis = Encoded(self.tokens[rows].float(), self.mask[rows], self.n_cls, self.grid)
        txt = None if self.text is None else Encoded(self.text[ids].float(), self.text_mask[ids])
        return vis, txt

    def standardized(self, rows: torch.Tensor) -> "FeatureTable":
        """This table with every visual token dimension z-scored by the mean and standard deviation of
        the real tokens of item `rows` (the training items), so heads meet every backbone at one scale;
        constant dimensions become 0. Fixed statistics, not trained: the head stays a probe."""
        rows = torch.unique(rows)
        std, mean = torch.std_mean(self.tokens[rows][self.mask[rows]].float(), dim=0)
        std = torch.where(std > 1e-6, std, torch.ones_like(std))
        tokens = torch.empty_like(self.tokens)
        for i in range(0, len(tokens), 1024):
            part = (self.tokens[i:i + 1024].float() - mean) / std
            tokens[i:i + 1024] = part.masked_fill(~self.mask[i:i + 1024, :, None], 0).to(tokens.dtype)
        return replace(self, tokens=tokens)

    @property
    def dim(self) -> int:
        return self.tokens.shape[-1]

    @property
    def text_dim(self) -> int | None:
        return None if self.text is None else self.text.shape[-1]


_STANDARDIZED: list = []       # [(table, rows digest, standardized table)]: at most one entry


def standardized(table: FeatureTable, rows: torch.Tensor) -> FeatureTable:
    """`table.standardized(rows)`, computed once per (table, rows) in a process: every head seed of
    a run shares its training split. The entry holds the table itself, not its `id`: an id is reused
    once its object is freed, and a later table would get another table's statistics and grid."""
    digest = hashlib.sha256(torch.unique(rows).numpy().tobytes()).hexdigest()
    if not (_STANDARDIZED and _STANDARDIZED[0][0] is table and _STANDARDIZED[0][1] == digest):
        _STANDARDIZED[:] = [(table, digest, table.standardized(rows))]
    return _STANDARDIZED[0][2]


def cache_key(parts: dict) -> str:
    return hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()[:32]


def text_features(pathway: LanguagePathway, texts: Sequence[str], cache: str | os.PathLike | None = None,
                  chunk: int = 256) -> tuple[torch.Tensor, torch.Tensor]:
    """The pathway's tokens [E, L, Dt] (fp16) and mask of `texts`, cached by the pathway and the
    sentences. Each distinct sentence is encoded once (the refer proxy's 12,096 expressions hold
    3,791), in chunks of `chunk`: the frozen LM encodes each row alone, so its bytes do not depend on
    which rows share its batch (tests/test_eval_harness.py checks)."""
    digest = hashlib.sha256(json.dumps(list(texts)).encode()).hexdigest()
    path = cache_root(cache) / "text" / f"{cache_key({'pathway': pathway.identity, 'texts': digest, 'chunk': chunk})}.safetensors"
    if path.is_file():
        t = load_file(str(path))
        return t["text"], t["text_mask"].bool()
    distinct = list(dict.fromkeys(texts))
    row = {t: i for i, t in enumerate(distinct)}
    chunks = [pathway(distinct[i:i + chunk]) for i in range(0, len(distinct), chunk)]
    where = torch.tensor([row[t] for t in texts], dtype=torch.long)
    text = torch.cat([c.tokens for c in chunks]).to(torch.float16)[where]
    mask = torch.cat([c.mask for c in chunks])[where]
    with atomic_output(path) as tmp:
        save_file({"text": text.contiguous(), "text_mask": mask.to(torch.uint8).contiguous()}, str(tmp))
    return text, mask


def compute(featurizer, load_item: Callable[[int], tuple[torch.Tensor, str | None]], n_items: int,
            batch_size: int = 32, precision: str = "fp32",
            reduce: Callable[[Encoded, range], Encoded] | None = None) -> tuple[torch.Tensor, torch.Tensor, int, tuple[int, int] | None]:
    """Run the frozen backbone over items 0..n_items-1; `load_item(i)` -> (uint8 [3, 224, 224], text).
    `precision="bf16"` runs it under CPU bf16 autocast (ResNet-50 at 224 px: ~4x faster with AMX).
    `reduce(encoded, items)` maps each batch's tokens to what is kept (e.g. one vector per object
    region), so a table of many (image, sentence) items never holds every patch token."""
    tokens, masks, n_cls, grid = [], [], 0, None
    starts = range(0, n_items, batch_size)
    for start in progress(starts, len(starts), f"features {getattr(featurizer, 'name', 'backbone')}", "batch"):
        loaded = [load_item(i) for i in range(start, min(start + batch_size, n_items))]
        x = featurizer.preprocess(torch.stack([img for img, _ in loaded]))
        texts = [t for _, t in loaded]
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=precision == "bf16"):
            enc = featurizer(x, texts if featurizer.accepts_language and texts[0] is not None else None)
        if reduce is not None:
            enc = reduce(Encoded(enc.tokens.float(), enc.mask, enc.n_cls, enc.grid), range(start, start + len(loaded)))
        tokens.append(enc.tokens.to(torch.float16))
        masks.append(enc.mask.bool())
        n_cls, grid = enc.n_cls, enc.grid
    return torch.cat(tokens), torch.cat(masks), n_cls, grid


def features(task: str, featurizer, *, items: int, load_item: Callable[[int], tuple[torch.Tensor, str | None]],
             index: Sequence[int], texts: Sequence[str] | None, data_digest: str, preprocessing: str,
             pathway: LanguagePathway | None = None, cache: str | os.PathLike | None = None,
             batch_size: int = 32, precision: str = "fp32", reduce: Callable[[Encoded, range], Encoded] | None = None,
             reduction: str | None = None) -> tuple[FeatureTable, Path, bool]:
    """The cached (or freshly computed) FeatureTable, its file, and whether it came from the cache.
    `texts` (one per example) go through `pathway` when the backbone takes no language; `reduce`
    (see `compute`), named by `reduction` in the cache key, shrinks each batch before it is kept."""
    if (reduce is None) != (reduction is None):
        raise ValueError("a reduce function needs its reduction name (it keys the cache), and vice versa")
    use_pathway = texts is not None and not featurizer.accepts_language
    if use_pathway and pathway is None:
        raise ValueError(f"{featurizer.name} takes no language and no language pathway was given")
    key = cache_key({"task": task, "featurizer": featurizer.identity, "data": data_digest,
                     "preprocessing": preprocessing, "items": items,
                     "pathway": pathway.identity if use_pathway else None,
                     **({"precision": precision} if precision != "fp32" else {}),
                     **({"reduction": reduction} if reduction else {})})
    path = cache_root(cache) / task / f"{key}.safetensors"
    text = text_features(pathway, texts, cache) if use_pathway else (None, None)
    if path.is_file():
        t = load_file(str(path))
        meta = json.loads(path.with_suffix(".json").read_text())
        return FeatureTable(t["tokens"], t["mask"].bool(), t["index"], *text, meta["n_cls"],
                            tuple(meta["grid"]) if meta["grid"] else None), path, True
    tok, mask, n_cls, grid = compute(featurizer, load_item, items, batch_size, precision, reduce)
    table = FeatureTable(tok, mask, torch.as_tensor(list(index), dtype=torch.long), *text, n_cls=n_cls, grid=grid)
    tensors = {"tokens": table.tokens, "mask": table.mask.to(torch.uint8), "index": table.index}
    write_json(path.with_suffix(".json"), {"task": task, "featurizer": featurizer.identity, "data": data_digest,
                                           "preprocessing": preprocessing, "n_cls": n_cls, "grid": grid})
    with atomic_output(path) as tmp:
        save_file({k: v.contiguous() for k, v in tensors.items()}, str(tmp))
    return table, path, False
