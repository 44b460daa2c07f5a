"""Intent scorers: `score(frames, utterances, truth=None) -> [T, U]`, each utterance's score at frame t
given (frame 0, frame t), higher meaning "more of this utterance has happened".

`frames` is uint8 [T, 3, H, W]. `truth` is ``(infos, true_index)`` of a rendered episode, read only by
the oracle (learned scorers never see it). Adapters:

- V-Gen: `Voltron.score` (the caption's mean log-likelihood given the frame pair), batched over t;
- R-R3M: the language-alignment reward head, frames embedded once per video;
- anything else with a vision-language score: `PairScorer(name, fn)` with
  ``fn(pairs [B, 2, 3, H, W], utterances) -> [B, U]``;
- baselines: `OracleScorer` (ground-truth progress, to check the metric code), `RandomScorer`
  (i.i.d. noise: chance), `TimeScorer` (the frame index for every utterance: tracks progress with
  no instruction information, the floor `spearman` must beat and `contrast` sees as 0) and
  ``random-<preset>`` (a randomly initialised tiny network).

Each scorer names the `unit` of its scores, the y axis of its figure.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import torch

import models

from .metrics import task_progress


def _frames(frames) -> torch.Tensor:
    x = torch.as_tensor(np.ascontiguousarray(frames))
    if x.dtype != torch.uint8 or x.dim() != 4 or x.shape[1] != 3 or len(x) < 1:
        raise ValueError(f"frames must be uint8 [T, 3, H, W], got {x.dtype} {tuple(x.shape)}")
    return x


def _checked(scores, frames: int, utterances: int, name: str) -> np.ndarray:
    s = np.asarray(scores, dtype=np.float64)
    if s.shape != (frames, utterances):
        raise ValueError(f"{name} returned scores {s.shape}, expected [T, U] = {(frames, utterances)}")
    return s


class PairScorer:
    """Any pairwise vision-language score, `fn(pairs [B, 2, 3, H, W], utterances) -> [B, U]`.

    `preprocess` maps uint8 [B, 3, H, W] to the model's input (left out, `fn` gets uint8)."""

    def __init__(self, name: str, fn: Callable, preprocess: Callable | None = None, batch_size: int = 16,
                 device: str | torch.device = "cpu", unit: str = "score"):
        self.name, self.fn, self.preprocess, self.unit = name, fn, preprocess, unit
        self.batch_size, self.device = batch_size, device

    @torch.no_grad()
    def score(self, frames, utterances: Sequence[str], truth=None) -> np.ndarray:
        x, out, first = _frames(frames), [], None
        for chunk in x.split(self.batch_size):
            c = (self.preprocess(chunk) if self.preprocess else chunk).to(self.device)
            first = c[:1] if first is None else first
            scores = self.fn(torch.stack([first.expand_as(c), c], 1), list(utterances))
            out.append(torch.as_tensor(scores).float().cpu())
        return _checked(torch.cat(out).numpy(), len(x), len(utterances), self.name)


class R3MScorer:
    """R-R3M's language reward ``reward(z_0, z_t, caption)``, the same numbers as `R3M.score`."""
    unit = "reward"

    def __init__(self, name: str, model, preprocess: Callable, batch_size: int = 64,
                 device: str | torch.device = "cpu"):
        self.name, self.model, self.preprocess = name, model, preprocess
        self.batch_size, self.device = batch_size, device

    @torch.no_grad()
    def score(self, frames, utterances: Sequence[str], truth=None) -> np.ndarray:
        x = _frames(frames)
        z = torch.cat([self.model.embed(self.preprocess(c).to(self.device)) for c in x.split(self.batch_size)])
        lang = self.model.sentence(*self.model.tokenize(list(utterances), self.device))
        T, U = len(z), len(lang)
        r = self.model.reward(z[:1].expand(T * U, -1), z.repeat_interleave(U, 0), lang.repeat(T, 1))
        return _checked(r.view(T, U).float().cpu().numpy(), T, U, self.name)


class OracleScorer:
    """Ground truth as a score: the true utterance scores the episode's progress, the others 0 (their
    tasks did not happen). Spearman and contrast are 1 and the true utterance wins wherever progress
    was made."""
    name, unit = "oracle", "progress (ground truth)"

    def score(self, frames, utterances: Sequence[str], truth=None) -> np.ndarray:
        if truth is None:
            raise ValueError("the oracle scorer needs ground-truth progress, which only rendered episodes have")
        infos, true_index = truth
        s = np.zeros((len(frames), len(utterances)))
        s[:, true_index] = task_progress(infos)
        return s


class RandomScorer:
    """I.i.d. normal scores, a seeded stream in call order: Spearman ~0, win rate ~1/U."""
    unit = "noise (standard normal)"

    def __init__(self, seed: int = 0):
        self.name, self.rng = "random", np.random.default_rng(seed)

    def score(self, frames, utterances: Sequence[str], truth=None) -> np.ndarray:
        return self.rng.normal(size=(len(frames), len(utterances)))


class TimeScorer:
    """Every utterance scores the frame index: high Spearman (experts progress as time passes), no
    instruction information (contrast exactly 0, the true utterance never wins: all tie)."""
    name, unit = "time", "frame index"

    def score(self, frames, utterances: Sequence[str], truth=None) -> np.ndarray:
        return np.repeat(np.arange(len(frames), dtype=np.float64)[:, None], len(utterances), axis=1)


def adapt(model, preprocess: Callable, name: str, device: str | torch.device = "cpu"):
    """The scorer for a network from `models/`; an error for one without a vision-language score."""
    cfg = model.cfg
    if cfg.arch == "voltron" and model.generates:
        return PairScorer(name, model.score, preprocess, device=device, unit="log-likelihood (nats per token)")
    if cfg.arch.startswith("r3m"):
        return R3MScorer(name, model, preprocess, device=device)
    kind = f"{cfg.arch}, frames={cfg.frames}, alpha={cfg.alpha}" if cfg.arch == "voltron" else cfg.arch
    raise ValueError(f"{name} ({kind}) has no vision-language score: intent scoring needs V-Gen's caption "
                     f"likelihood (voltron with alpha > 0) or R3M's language reward; wrap any other "
                     f"score in eval.intent.scorers.PairScorer")


BASELINES = {"time": lambda seed: TimeScorer(), "random": RandomScorer}


def load_scorer(name_or_path: str, seed: int = 0, device: str | torch.device = "cpu"):
    """"oracle", "random", "time" (eval/driver.resolve, as every task's --model), "random-<preset>"
    (e.g. random-v-gen) or anything `models.load` takes."""
    from ..driver import resolve
    return resolve(str(name_or_path), seed, OracleScorer, BASELINES, lambda spec, seed: _network(spec, seed, device))


def _network(name: str, seed: int, device):
    if name.startswith("random-") and not Path(name).exists():
        torch.manual_seed(seed)
        cfg = models.preset(name.removeprefix("random-"), size="tiny", language="random")
        model = models.build(cfg).to(device).eval().requires_grad_(False)
        return adapt(model, models.make_preprocess(cfg), name, device)
    model, preprocess = models.load(name, device=device)
    path = Path(name)
    return adapt(model, preprocess, path.parent.name if path.name == "export" else path.name, device)
