"""The keyframe policy, as the paper's (paper l.980): frozen features -> MAP (⊕ the sentence embedding
for backbones without language) ⊕ proprioception -> BatchNorm1d -> 2-layer MLP (d = 64, ReLU) -> the
next waypoint, one network for every task.

Outputs, per query:
- the hand's displacement to the next waypoint (``waypoint.xyz - hand``), regressed with MSE,
  standardised by the training displacements' per-axis mean and std. A displacement, not an absolute
  position: a frame shows where the object is relative to the hand, and a hold (a query after the
  last keyframe) is then "stay" (displacement ~0) wherever within its tolerance the controller
  stopped. Standardising makes the loss weigh x, y and z alike although the tasks move mostly along
  one axis.
- the gripper command, classified among the commands the demos used (-1, +0.5 for coffee-push's
  grasp, +1) with cross-entropy: a deviation from the paper's MSE on every target. The controller
  replays the magnitude, since grasps depend on how fast the fingers close, and regressed commands
  came out between the classes (0.2-0.45 for coffee-push's 0.5 grasp with oracle features), a grip
  no demo used.
Proprioception is the hand xyz and finger opening (``obs[:4]``); the BatchNorm standardises it with
the pooled features. `phases` > 0 (the ``--phase`` ablation) appends the query's keyframe index
one-hot, which tells the policy how far along the demo it is without looking.
"""
from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

from models import Encoded

from ..heads import Pooler, capped_width

PROPRIO = 4        # hand xyz, gripper opening: Meta-World's obs[:4]


class WaypointPolicy(nn.Module):
    def __init__(self, dim: int, heads: int, gripper_values, text_dim: int | None = None, hidden: int = 64,
                 extractor: str = "map", max_width: int | None = None, phases: int = 0):
        super().__init__()
        self.phases = phases
        self.register_buffer("gripper_values", torch.as_tensor(sorted({round(float(g), 2) for g in gripper_values})))
        self.pooler = Pooler(extractor, dim, 1, heads, text_dim, capped_width(extractor, dim, max_width),
                             fusion="concat")
        self.in_dim = self.pooler.out_dim + PROPRIO + phases
        self.norm = nn.BatchNorm1d(self.in_dim)
        self.mlp = nn.Sequential(nn.Linear(self.in_dim, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(),
                                 nn.Linear(hidden, 3 + len(self.gripper_values)))
        self.register_buffer("delta_mean", torch.zeros(3))
        self.register_buffer("delta_std", torch.ones(3))

    def set_statistics(self, delta: torch.Tensor) -> None:
        """Target standardisation from the training set's displacements [E, 3]."""
        self.delta_mean.copy_(delta.mean(0))
        self.delta_std.copy_(delta.std(0).clamp(min=1e-3) if len(delta) > 1 else torch.ones(3))

    def inputs(self, vis: Encoded, text: Encoded | None, proprio: torch.Tensor,
               k: torch.Tensor | None = None) -> torch.Tensor:
        """The MLP's input before the BatchNorm: [B, in_dim] = pooled ⊕ proprio (⊕ keyframe one-hot)."""
        parts = [self.pooler(vis, text).flatten(1), proprio.float()]
        if self.phases:
            if k is None:
                raise ValueError("this policy was built with phases: it needs the keyframe index k")
            parts.append(F.one_hot(k.clamp(max=self.phases - 1), self.phases).float())
        return torch.cat(parts, 1)

    def forward(self, vis: Encoded, text: Encoded | None, proprio: torch.Tensor,
                k: torch.Tensor | None = None) -> torch.Tensor:
        """-> [B, 3 + classes]: standardised displacement, then gripper-command logits."""
        return self.mlp(self.norm(self.inputs(vis, text, proprio, k)))

    def targets(self, proprio: torch.Tensor, xyz: torch.Tensor,
                gripper: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Training targets for waypoints (xyz [B, 3], gripper [B]) queried at `proprio`: the
        standardised displacement [B, 3] and the gripper class [B]."""
        cls = (gripper[:, None] - self.gripper_values).abs().argmin(1)
        return (xyz - proprio[:, :3] - self.delta_mean) / self.delta_std, cls

    def decode(self, out: torch.Tensor, proprio: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Network output -> (waypoint xyz [B, 3] in metres, gripper command [B])."""
        xyz = proprio[:, :3] + out[:, :3] * self.delta_std + self.delta_mean
        return xyz, self.gripper_values[out[:, 3:].argmax(1)]


def waypoint_loss(out: torch.Tensor, delta: torch.Tensor, gripper_class: torch.Tensor) -> torch.Tensor:
    """MSE on the standardised displacement plus cross-entropy on the gripper command."""
    return F.mse_loss(out[:, :3], delta) + F.cross_entropy(out[:, 3:], gripper_class)
