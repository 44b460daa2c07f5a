"""What a featurizer reads of the simulation at a query, and the oracle that reads the state itself.

Rollouts need live features, so the harness never hands a featurizer images directly: `Inputs` turns
(MuJoCo data, observation) into the featurizer's input, a rendered frame (uint8 [3, H, W]) for image
backbones or the observation (float [39]) for featurizers with ``reads_state``. The same input goes
through ``preprocess`` and the call, for training (cached, via `eval.features.features`) and for
rollouts alike, so the oracle needs no side channel.

`StateOracle` bounds what the policy can do with perfect features: one token holding the true
positions of the task's object(s), its goal and the hand (Meta-World's obs[4:7], obs[11:14], obs[-3:],
obs[:3]). It accepts the instruction and ignores it: the true goal already says what was asked, and
pooling the one exact token with language-pathway tokens blurred it (10 demos a task, 2000 steps:
train loss 0.08 against 0.001, mean held-out waypoint errors 13-33 mm against 3-12 mm without text).
Its token is not pooled by a MAP either (``extractor = "mean"``, the identity on one token): a
12-wide MAP squeezes the state through its RMSNorms, and with the 64-wide policy MLP that cost
drawer-open most of its credit (8 demos a task, 800 steps, 3 seeds: 0.55 against 1.0).
"""
from __future__ import annotations

import torch

from models import Encoded
from pipeline.sample.rollout import TaskSim

from .distractors import SceneRenderer


def open_sim(task: str, resolution: int) -> TaskSim:
    """A task's env and expert with a `SceneRenderer` (so distractor objects can be drawn)."""
    sim = TaskSim(task, 8, 8)
    sim.renderer.close()
    sim.renderer = SceneRenderer(sim.env.model, resolution, resolution)
    return sim


class StateOracle:
    name, identity = "oracle", "oracle-state:v1"
    n_frames, embed_dim, n_heads = 1, 12, 4
    accepts_language, reads_state = True, True
    reads_language = False      # takes the instruction, never looks at it
    extractor = "mean"          # its one token is the state: pooling it is the identity

    def preprocess(self, x: torch.Tensor) -> torch.Tensor:
        return x.float()

    def __call__(self, x: torch.Tensor, language=None) -> Encoded:
        tokens = torch.cat([x[:, 4:7], x[:, 11:14], x[:, -3:], x[:, :3]], 1)[:, None]
        return Encoded(tokens, torch.ones(tokens.shape[:2], dtype=torch.bool))


class Inputs:
    """The featurizer's input for the current state: the observation, or a render from `camera`;
    for two-frame backbones the pair (the episode's first render, this one). `begin()` starts an
    episode: the next render is its first frame."""

    def __init__(self, featurizer, renderer: SceneRenderer, camera: str, resolution: int):
        self.reads_state = getattr(featurizer, "reads_state", False)
        self.pairs = not self.reads_state and getattr(featurizer, "n_frames", 1) == 2
        self.renderer, self.camera, self.resolution = renderer, camera, resolution
        self._first: torch.Tensor | None = None

    def begin(self) -> None:
        self._first = None

    def __call__(self, data, obs) -> torch.Tensor:
        if self.reads_state:
            return torch.as_tensor(obs, dtype=torch.float32)
        frame = torch.from_numpy(self.renderer.render(data, self.camera, self.resolution)).permute(2, 0, 1)
        frame = frame.contiguous()
        if not self.pairs:
            return frame
        if self._first is None:
            self._first = frame
        return torch.stack([self._first, frame])
