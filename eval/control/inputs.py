"""What the policy sees at each step: frozen features of the camera frame, or the true object state.

Both kinds take the same two things, the rendered frame and the env observation, so rollouts and
demo tables are built one way whatever the backbone:

- `ImageInput`, any featurizer (`eval.featurizer`): R3M's image pipeline, then the backbone. R3M
  renders 256 x 256, resizes to 256 and centre-crops 224; here the frame's central 7/8 is kept
  (224/256 at any render size) and the featurizer's own preprocess resizes and normalises it.
  Demo frames go through the feature cache (`eval.features`) once; live frames are encoded on the
  fly and rounded to fp16 as the cached training features were. No backbone gets language: the paper
  trains single-task control policies without language input (paper l.389), so V-models encode
  with their <NULL> caption. `language=True` (the CLI's ``--language``, an ablation) gives backbones that
  take language the task's instruction (`instruction`, e.g. "open the drawer"); vision-only ones
  still get none, nor a language pathway (R3M's BC has none).
  Two-frame backbones (V-Dual, V-Gen) see (the episode's first frame, the current frame), the pair
  they were pretrained on; a demo's first frame plays the episode's first in training.
- `StateInput`, the oracle: one token of the env's true object state (`env.state(obs)`), ignoring
  the image; no rendering is needed, so its rollouts are fast.
"""
from __future__ import annotations

import hashlib

import numpy as np
import torch

from models import Encoded

from ..features import FeatureTable, features

ORACLE = "oracle"
CROP = 224 / 256
INSTRUCTIONS = {                       # R3M's five Meta-World tasks, as a person would ask for them
    "assembly": "put the ring on the peg",
    "bin-picking": "move the puck from one bin to the other",
    "button-press-topdown": "press the button from the top",
    "drawer-open": "open the drawer",
    "hammer": "hammer the nail in",
}


def instruction(task: str) -> str:
    return INSTRUCTIONS.get(task, task.replace("-", " "))


def center_crop(images: torch.Tensor, fraction: float = CROP) -> torch.Tensor:
    """The central `fraction` of [..., H, W] (R3M's CenterCrop(224) after Resize(256))."""
    h, w = images.shape[-2:]
    ch, cw = round(h * fraction), round(w * fraction)
    top, left = (h - ch) // 2, (w - cw) // 2
    return images[..., top:top + ch, left:left + cw]


def _chw(image: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.ascontiguousarray(image)).permute(2, 0, 1)


def _ones(tokens: torch.Tensor) -> torch.Tensor:
    return torch.ones(tokens.shape[:2], dtype=torch.bool)


class ImageInput:
    uses_images = True

    def __init__(self, featurizer, task: str, language: bool = False):
        self.featurizer, self.name = featurizer, featurizer.name
        self.language = instruction(task) if language and featurizer.accepts_language else None
        self.embed_dim, self.n_heads = featurizer.embed_dim, featurizer.n_heads
        self.identity = featurizer.identity
        self.pairs = getattr(featurizer, "n_frames", 1) == 2

    def _input(self, image: np.ndarray, first: np.ndarray | None) -> torch.Tensor:
        x = center_crop(_chw(image))
        return torch.stack([center_crop(_chw(first)), x]) if self.pairs else x

    def table(self, paths: list[dict], cache=None) -> tuple[FeatureTable, str | None, bool]:
        """Features of every frame of `paths` in order, cached by the frames' content."""
        images = [(img, p["images"][0]) for p in paths for img in p["images"]]
        digest = hashlib.sha256()
        for p in paths:
            digest.update(np.ascontiguousarray(p["images"]).tobytes())
        context = "|context=first" if self.pairs else ""
        table, path, hit = features(
            "control", self.featurizer, items=len(images), index=range(len(images)), texts=None,
            load_item=lambda i: (self._input(*images[i]), self.language),
            data_digest=digest.hexdigest(),
            preprocessing=f"center-crop-{CROP}|language={self.language}{context}", cache=cache)
        return table, str(path), hit

    def encode(self, image: np.ndarray, obs: np.ndarray, first: np.ndarray | None = None) -> Encoded:
        """Features of the live frame; `first`: the episode's first frame (two-frame backbones)."""
        return self.encode_batch([image], obs[None], [first])

    @torch.no_grad()
    def encode_batch(self, images: list[np.ndarray], obs: np.ndarray, firsts: list) -> Encoded:
        """`encode` of several live frames (one per lockstep episode) in one forward pass."""
        x = torch.stack([self._input(img, first if first is not None else img) for img, first in zip(images, firsts)])
        enc = self.featurizer(self.featurizer.preprocess(x), [self.language] * len(images) if self.language is not None else None)
        return Encoded(enc.tokens.to(torch.float16).float(), enc.mask.bool(), enc.n_cls, enc.grid)


class StateInput:
    uses_images = False
    name = identity = ORACLE
    language = None
    n_heads = 4

    def __init__(self, state_fn, state_dim: int):
        self.state_fn, self.embed_dim = state_fn, state_dim

    def table(self, paths: list[dict], cache=None) -> tuple[FeatureTable, str | None, bool]:
        obs = np.concatenate([p["observations"] for p in paths])
        tokens = torch.as_tensor(self.state_fn(obs), dtype=torch.float32)[:, None]
        return FeatureTable(tokens, _ones(tokens), torch.arange(len(tokens))), None, False

    def encode(self, image: np.ndarray | None, obs: np.ndarray, first=None) -> Encoded:
        return self.encode_batch([image], obs[None], [first])

    def encode_batch(self, images: list, obs: np.ndarray, firsts: list) -> Encoded:
        tokens = torch.as_tensor(self.state_fn(obs), dtype=torch.float32)[:, None]
        return Encoded(tokens, _ones(tokens))


def frame_input(model, task: str, env, example_obs: np.ndarray, language: bool = False):
    """`model` is a featurizer or ORACLE; `example_obs` (one observation) sizes the oracle's token."""
    if isinstance(model, str):
        if model != ORACLE:
            raise ValueError(f"unknown input {model!r}: pass a featurizer or {ORACLE!r}")
        return StateInput(env.state, int(env.state(example_obs).shape[-1]))
    return ImageInput(model, task, language)
