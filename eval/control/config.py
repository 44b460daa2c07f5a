"""What one control run does (`python -m eval control`'s protocol options), apart from the harness that
runs it (`bc.py`), so a domain's own variant (`dmc/config.py`) can derive from it."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from .demos import DEFAULT_TASKS


@dataclass
class ControlConfig:
    env: str = "metaworld"            # metaworld (Meta-World v3), kitchen (FrankaKitchen-v1, user-supplied demos) or dmc:DOMAIN-TASK (DeepMind Control, e.g. dmc:reacher-easy)
    tasks: tuple[str, ...] = DEFAULT_TASKS               # tasks to run (paper: R3M's five Meta-World tasks)
    cameras: tuple[str, ...] = ("corner", "corner4")     # cameras, left and right as R3M's *_cap2 pair
    demos_per_task: tuple[int, ...] = (5, 10, 25)        # demo counts, one run each (paper: 5 10 25)
    seeds: tuple[int, ...] = (0, 1, 2)   # run seeds: policy initialisation, minibatches, held-out episodes
    steps: int = 20_000               # BC training steps per run (paper: 20000)
    eval_every: int = 5_000           # training steps between held-out evaluations (paper l.976; R3M's code: 1000)
    episodes: int = 50                # held-out episodes per evaluation (paper: 50)
    horizon: int = 500                # most env steps per episode (paper: 500)
    resolution: int = 256             # rendered frame side in px, demos included (paper: 256)
    batch_size: int = 32              # BC minibatch size (paper: 32)
    lr: float = 1e-3                  # Adam learning rate (paper: 1e-3)
    hidden: tuple[int, ...] = (256, 256)   # the policy MLP's hidden widths (R3M: 256 256)
    max_width: int | None = None      # cap on the MAP's width (None: the backbone's)
    extractor: Literal["map", "mean", "cls"] = "map"   # how the frozen tokens are pooled (paper l.916)
    demo_seed: int = 0                # seeds the demos' resets (made once, shared by every run)
    language: bool = False            # the task's instruction to backbones that take language (an ablation)
    envs: int = 8                     # environments stepped in lockstep, their frames encoded as one batch (eval/control/rollout.py)
