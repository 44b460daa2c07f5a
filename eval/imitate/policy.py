"""The keyframe policy: frozen features (+ language) -> MAP ⊕ proprioception ⊕ keyframe index -> MLP ->
the next waypoint, one network for every task.

Outputs, per query:
- the hand's displacement to the next waypoint (``waypoint.xyz - hand``), standardised by the training
  displacements' per-axis mean and std. A displacement, not an absolute position: a frame shows where
  the object is relative to the hand, and a hold (a query after the last keyframe) is then "stay"
  (displacement ~0) wherever within its tolerance the controller stopped. Standardising makes the
  loss weigh x, y and z alike although the tasks move mostly along one axis.
- the gripper command, classified among the commands the demos used (-1, +0.5 for coffee-push's
  grasp, +1): the controller replays the magnitude, since grasps depend on how fast the fingers
  close, and regressed commands came out between the classes (0.2-0.45 for coffee-push's 0.5 grasp
  with oracle features), a grip no demo used.
Proprioception (hand xyz and finger opening, ``obs[:4]``) is standardised with training statistics;
the keyframe index enters one-hot, so a task's k-th waypoint need not be inferred from the image alone.
"""
from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

from models import Encoded

from ..heads import Pooler, capped_width

PROPRIO = 4        # hand xyz, gripper opening: Meta-World's obs[:4]


class WaypointPolicy(nn.Module):
    def __init__(self, dim: int, heads: int, max_keyframes: int, gripper_values, text_dim: int | None = None,
                 hidden: int = 256, extractor: str = "map", max_width: int | None = None):
        super().__init__()
        self.max_keyframes = max_keyframes
        self.register_buffer("gripper_values", torch.as_tensor(sorted({round(float(g), 2) for g in gripper_values})))
        self.pooler = Pooler(extractor, dim, 1, heads, text_dim, capped_width(extractor, dim, max_width))
        self.mlp = nn.Sequential(nn.Linear(self.pooler.out_dim + PROPRIO + max_keyframes, hidden), nn.ReLU(),
                                 nn.Linear(hidden, hidden), nn.ReLU(), nn.Linear(hidden, 3 + len(self.gripper_values)))
        for name, size in (("proprio_mean", PROPRIO), ("proprio_std", PROPRIO), ("delta_mean", 3), ("delta_std", 3)):
            self.register_buffer(name, torch.zeros(size) if name.endswith("mean") else torch.ones(size))

    def set_statistics(self, proprio: torch.Tensor, delta: torch.Tensor) -> None:
        """Standardisation from the training set's proprioception [E, 4] and displacements [E, 3]."""
        for name, x in (("proprio", proprio), ("delta", delta)):
            getattr(self, f"{name}_mean").copy_(x.mean(0))
            getattr(self, f"{name}_std").copy_(x.std(0).clamp(min=1e-3) if len(x) > 1 else torch.ones(x.shape[1]))

    def forward(self, vis: Encoded, text: Encoded | None, proprio: torch.Tensor, k: torch.Tensor) -> torch.Tensor:
        """-> [B, 3 + classes]: standardised displacement, then gripper-command logits."""
        pooled = self.pooler(vis, text).flatten(1)
        p = (proprio - self.proprio_mean) / self.proprio_std
        index = F.one_hot(k.clamp(max=self.max_keyframes - 1), self.max_keyframes).to(p.dtype)
        return self.mlp(torch.cat([pooled, p, index], 1))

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
