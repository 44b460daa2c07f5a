"""The contract a frozen backbone meets to be evaluated, and adapters for every model in `models/`.

A featurizer turns uint8 images (already padded/resized to 224 by the task) and optional language into
token features. The harness only ever calls:

    x = f.preprocess(uint8 [B, 3, 224, 224])        # the backbone's own normalisation
    enc = f(x, language)                            # -> models.Encoded(tokens [B, N, D], mask [B, N])

and reads `f.embed_dim`, `f.n_heads` (MAP head count), `f.n_frames`, `f.accepts_language` and
`f.identity` (a string that changes whenever the features would: it keys the feature cache).

Single images go to two-frame models (V-Dual, V-Gen) as the pair (image, image): a static scene is a
video whose first and current frame agree. Episodic tasks may pass pairs instead, uint8
[B, 2, 3, H, W] = (the episode's first frame, the current frame), to `preprocess` and the call: two-frame
models take them as they were pretrained (initial, later frame of one clip); one-frame models use
the current frame. Backbones that take no language (R-MVP, R-R3M) get the
task's text through `LanguagePathway` instead (frozen text tokens concatenated before pooling, as the
paper did for its vision-only baselines), so language tasks are fair to them.

Any `nn.Module` plugs in through `ModuleFeaturizer`:

    f = ModuleFeaturizer(my_net, embed_dim=512, name="my-net", preprocess=my_transform)
    # my_net(images [B, 3, 224, 224]) -> [B, N, 512] tokens (or [B, 512], taken as one token);
    # N = side^2 tokens are read as a row-major side x side patch grid

From the command line, `--model package.module:factory` imports `factory` and evaluates what it
returns (`eval/plugins.py`).
"""
from __future__ import annotations

import hashlib
import json
import math
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

import torch
import torch.nn as nn

import models
from models import Encoded

GRASP_PROMPT = "picking something up"      # the reference's language for grasping


def _tensor_digest(module: nn.Module) -> str:
    h = hashlib.sha256()
    for k, v in sorted(module.state_dict().items()):
        h.update(k.encode())
        h.update(v.detach().to("cpu").contiguous().numpy().tobytes())
    return h.hexdigest()[:16]


def _per_frame(preprocess: Callable, images: torch.Tensor) -> torch.Tensor:
    """`preprocess` of [B, 3, H, W], or of each frame of [B, F, 3, H, W]."""
    if images.dim() != 5:
        return preprocess(images)
    B, F_ = images.shape[:2]
    x = preprocess(images.flatten(0, 1))
    return x.view(B, F_, *x.shape[1:])


class _RememberedLM(nn.Module):
    """A frozen language model that encodes each distinct sentence (row of ids and mask) once and
    returns its earlier output after: rollouts encode one instruction (or the <NULL> caption) at every
    step, and refer's 12,096 (image, expression) items hold 3,791 sentences; the frozen LM took more
    than half of a tiny V-Cond's time per query. The LM encodes each row alone (attention within the
    row), so a row's bytes do not depend on its batch-mates (tests/test_eval_harness.py checks)."""

    def __init__(self, lm: nn.Module, size: int = 8192):
        super().__init__()
        self.inner, self.size, self._memo = lm, size, OrderedDict()

    def forward(self, ids: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        keys = [(r.numpy().tobytes(), m.numpy().tobytes()) for r, m in zip(ids.cpu(), mask.cpu())]
        first: dict = {}                    # each unseen sentence's first row in this batch
        for i, k in enumerate(keys):
            if k not in self._memo:
                first.setdefault(k, i)
        new = list(first.values())
        if new:
            out = self.inner(ids[new], mask[new])
            for i, row in zip(new, out):
                self._memo[keys[i]] = row
        rows = []
        for k in keys:
            self._memo.move_to_end(k)
            rows.append(self._memo[k])
        while len(self._memo) > self.size:
            self._memo.popitem(last=False)
        return torch.stack(rows)

    def __getattr__(self, name: str):
        try:
            return super().__getattr__(name)
        except AttributeError:
            return getattr(super().__getattr__("inner"), name)


class ModelFeaturizer:
    """A network from `models/` (as `models.load` returns it) behind the featurizer contract.

    `interface="released"` (R-R3M only) gives what the authors' R3M models return: one mean-pooled
    vector per image (`R3M.embed`), instead of the patch tokens (ViT) or final-map cells (ResNet-50)."""

    def __init__(self, model: nn.Module, preprocess: Callable, name: str, identity: str | None = None,
                 interface: str = "tokens"):
        self.model, self._preprocess, self.name = model.eval(), preprocess, name
        cfg = model.cfg
        if interface not in ("tokens", "released"):
            raise ValueError(f"unknown interface {interface!r}; choose tokens or released")
        if interface == "released" and not cfg.arch.startswith("r3m"):
            raise ValueError(f"--interface released is R-R3M's one-vector output; {name} is {cfg.arch}")
        self.interface = interface
        self.embed_dim = model.embed_dim
        self.n_heads = map_heads(self.embed_dim, 2 * (model.n_heads or 8))
        self.n_frames = cfg.frames if cfg.arch == "voltron" else 1
        # R3M's language only shapes its reward head; its encoder is vision-only
        self.accepts_language = cfg.arch in ("voltron", "m3ae") and model.has_language
        self.identity = (identity or f"{name}:{_tensor_digest(model)}") + ("|released" if interface == "released" else "")
        if self.accepts_language and cfg.arch == "voltron" and isinstance(getattr(model, "lm", None), nn.Module):
            model.lm = _RememberedLM(model.lm)      # after the identity: it digests the weights by name

    def preprocess(self, images: torch.Tensor) -> torch.Tensor:
        return _per_frame(self._preprocess, images)

    @torch.no_grad()
    def __call__(self, x: torch.Tensor, language: Sequence[str] | None = None) -> Encoded:
        if x.dim() == 5:                          # (context, current) pairs
            x = x if self.n_frames == 2 else x[:, -1]
        elif self.n_frames == 2:
            x = torch.stack([x, x], dim=1)
        if self.accepts_language:
            return self.model.encode(x, list(language) if language is not None else None, mode="multimodal")
        if self.interface == "released":
            v = self.model.embed(x[:, 0] if x.dim() == 5 else x)[:, None]
            return Encoded(v, torch.ones(v.shape[:2], dtype=torch.bool, device=v.device))
        return self.model.encode(x, mode="visual")


class ModuleFeaturizer:
    """Any frozen `nn.Module` mapping images [B, 3, H, W] to tokens [B, N, D] (or vectors [B, D])."""

    def __init__(self, module: nn.Module, embed_dim: int, name: str, preprocess: Callable | None = None,
                 n_heads: int = 8, accepts_language: bool = False, identity: str | None = None):
        self.module, self.embed_dim, self.name = module.eval().requires_grad_(False), embed_dim, name
        self._preprocess = preprocess or models.make_preprocess(models.ModelConfig())
        self.n_heads, self.n_frames, self.accepts_language = map_heads(embed_dim, n_heads), 1, accepts_language
        self.identity = identity or f"{name}:{_tensor_digest(module)}"

    def preprocess(self, images: torch.Tensor) -> torch.Tensor:
        return _per_frame(self._preprocess, images)

    @torch.no_grad()
    def __call__(self, x: torch.Tensor, language: Sequence[str] | None = None) -> Encoded:
        x = x[:, -1] if x.dim() == 5 else x       # one frame: the current one of a pair
        out = self.module(x, list(language)) if self.accepts_language else self.module(x)
        if not isinstance(out, torch.Tensor):
            raise ValueError(f"{self.name} returned {type(out).__name__}, expected a tensor [B, N, {self.embed_dim}]")
        out = out[:, None] if out.dim() == 2 else out
        if out.dim() != 3 or out.shape[0] != len(x) or out.shape[-1] != self.embed_dim:
            raise ValueError(f"{self.name} returned {tuple(out.shape)} for {len(x)} images, expected "
                             f"[{len(x)}, N, {self.embed_dim}] (or [{len(x)}, {self.embed_dim}])")
        side = math.isqrt(out.shape[1])            # N = side^2 tokens are taken as a row-major patch grid
        grid = (side, side) if out.shape[1] > 1 and side * side == out.shape[1] else None
        return Encoded(out.float(), torch.ones(out.shape[:2], dtype=torch.bool, device=out.device), grid=grid)


class LanguagePathway:
    """Frozen text tokens for backbones without language: the bundled all-MiniLM-L6-v2 (384-d) by
    default, or any `pipeline.language` source (e.g. "distilbert" when it is in the local HF cache)."""

    def __init__(self, source: str = "minilm", max_length: int = 20, config: dict | None = None):
        from pipeline.language import FrozenLanguageModel, load_tokenizer
        self.source, self.max_length = source, max_length
        self.lm = FrozenLanguageModel(source, config)
        self.tokenizer = load_tokenizer(source)
        self.dim = self.lm.dim
        self.identity = f"text:{source}:{max_length}:{_tensor_digest(self.lm)}"

    @torch.no_grad()
    def __call__(self, texts: Sequence[str]) -> Encoded:
        t = self.tokenizer(list(texts), padding="max_length", truncation=True, max_length=self.max_length,
                           return_tensors="pt")
        return Encoded(self.lm(t["input_ids"], t["attention_mask"]), t["attention_mask"].bool())


def map_heads(dim: int, wanted: int) -> int:
    """The largest head count <= wanted that divides dim (the reference uses 2 x backbone heads)."""
    return next(h for h in range(max(1, wanted), 0, -1) if dim % h == 0)


def random_featurizer(seed: int = 0, arch: str = "v-cond") -> ModelFeaturizer:
    """A randomly initialised, frozen tiny network: the 'no learned features' baseline."""
    torch.manual_seed(seed)
    cfg = models.preset(arch, size="tiny", language="random")
    net = models.build(cfg).eval().requires_grad_(False)
    return ModelFeaturizer(net, models.make_preprocess(cfg), f"random-{arch}")


def input_preprocess(cfg: models.ModelConfig, resolution: int | None, name: str) -> Callable:
    """The model's own preprocessing, at `resolution` instead of its training resolution if given.
    Convolutional backbones take any size; a ViT's position table fixes its input to cfg.resolution."""
    if resolution is None or resolution == cfg.resolution:
        return models.make_preprocess(cfg)
    if cfg.arch != "r3m-rn50":
        raise ValueError(f"{name} ({cfg.arch}) was trained at {cfg.resolution} px and its position table fixes "
                         f"that size; it cannot be fed {resolution} px")
    return models.make_preprocess(replace(cfg, resolution=resolution))


def load_featurizer(name_or_path: str | Path, seed: int = 0, resolution: int | None = None,
                    interface: str = "tokens") -> ModelFeaturizer:
    """`random` (see `random_featurizer`), `pixels` (each patch's pixels), or anything `models.load` takes: a model name in the cache,
    a checkpoint folder, or the authors' `.pt`. The identity is the checkpoint's recorded sha256 and
    the input resolution. `resolution` (None: the model's own) is the side the backbone is fed."""
    if str(name_or_path) == "random":
        return random_featurizer(seed)
    if str(name_or_path) == "pixels":               # the raw-pixel floor (eval/ladder.py)
        from .ladder import PatchPixels
        return ModuleFeaturizer(PatchPixels(), PatchPixels.embed_dim, "pixels", identity="pixels:v1")
    model, _ = models.load(name_or_path)
    path = Path(name_or_path)
    meta = path / "config.json"
    digest = json.loads(meta.read_text()).get("weights_sha256") if meta.is_file() else None
    name = path.parent.name if path.name == "export" else path.name
    preprocess = input_preprocess(model.cfg, resolution, name)
    res = resolution or model.cfg.resolution
    identity = f"{name}:{digest}" if digest else f"{name}:{_tensor_digest(model)}"
    f = ModelFeaturizer(model, preprocess, name + ("-released" if interface == "released" else ""),
                        identity=identity + (f"|{res}px" if res != model.cfg.resolution else ""), interface=interface)
    f.resolution = res
    return f
