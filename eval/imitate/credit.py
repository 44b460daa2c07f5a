"""Partial credit for an imitation episode: 0.25 per milestone, reach -> interact -> transport -> complete.

A milestone counts if it held at any step of the episode, and the score is monotone: it is 0.25 x
the furthest milestone reached, so reaching a later one implies the earlier ones. A success thus
scores 1.0 even if an earlier test missed (say the hand pushed the object without entering the
reach radius); `Credit.reached` keeps the raw per-milestone flags. Milestones, from Meta-World's
per-step ``info``:

- reach: ``near_object``, except where that flag never fires, or not on every seed, for the scripted
  expert (drawer-close wants the TCP within 1 cm of the handle, the expert's TCP stays >= 2.0 cm away;
  coffee-button wants it within 5 cm of the button site, which stays >= 12 cm from the TCP while
  pressing; faucet-open / -close want the TCP within 1 cm of the handle end, reached on 12 / 0 of 20
  seeds). There reach is ``hand_to_obj <= radius``, the observation's hand-to-object distance that
  `with_hand_to_obj` adds (expert minima, the largest over seeds: drawer-close 2.1 cm, coffee-button
  8.1 cm, faucet-open 4.0 cm, faucet-close 3.7 cm; radii 5, 10, 6 and 6 cm).
- interact: the object made 10% of the way to its target (``obj_to_target <= 0.9 x`` the first
  step's), or for grasping tasks ``grasp_success``. Button, drawer and faucet tasks have no grasp, and
  their ``grasp_success`` is a constant or "gripper open", so only progress counts there.
- transport: ``obj_to_target <= 0.5 x`` the first step's.
- complete: ``success``.

Only tasks whose flags were checked against expert rollouts are listed; a new task needs a row.
The scene tasks (drawer-open / -close, faucet-open / -close) were checked from the shared start
(`scenes.py`), 20 seeds of 150 expert steps: every milestone held on every seed. From the half-open
drawer, drawer-close's success (within 6.5 cm of the closed handle) comes before its transport
(half the start's 10.3 cm), so its credit goes 0.5 -> 1.0 at success.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

MILESTONES = ("reach", "interact", "transport", "complete")
INTERACT_FRACTION, TRANSPORT_FRACTION = 0.9, 0.5

# task -> (reach radius on hand_to_obj in metres, or None for near_object; grasp_success counts)
TASK_RULES: dict[str, tuple[float | None, bool]] = {
    "drawer-open": (None, False),
    "drawer-close": (0.05, False),
    "button-press-topdown": (None, False),
    "coffee-button": (0.10, False),
    "coffee-push": (None, True),
    "faucet-open": (0.06, False),
    "faucet-close": (0.06, False),
}


@dataclass(frozen=True)
class Credit:
    score: float                       # 0, 0.25, 0.5, 0.75 or 1
    reached: dict[str, bool]           # raw flag per milestone
    first_step: dict[str, int | None]  # first step index at which it held


def with_hand_to_obj(info: dict, obs: np.ndarray) -> dict:
    """`info` plus ``hand_to_obj`` = |obs[4:7] - obs[:3]|: first object to end effector, from the
    observation `env.step` returned with `info`."""
    return {**info, "hand_to_obj": float(np.linalg.norm(np.asarray(obs[4:7]) - np.asarray(obs[:3])))}


def partial_credit(infos: Sequence[dict], task: str) -> Credit:
    """Score one episode from its per-step infos (``hand_to_obj`` added where the task needs it)."""
    if task not in TASK_RULES:
        raise ValueError(f"no credit rule for {task!r}; known: {sorted(TASK_RULES)}")
    if not infos:
        raise ValueError(f"{task}: no steps to score")
    radius, grasp = TASK_RULES[task]
    if radius is not None and any("hand_to_obj" not in i for i in infos):
        raise ValueError(f"{task}: reach needs 'hand_to_obj' in each info (use with_hand_to_obj(info, obs))")
    start = float(infos[0]["obj_to_target"])
    if not start > 0:
        raise ValueError(f"{task}: obj_to_target is {start} at the first step, so progress is undefined")
    dist = np.array([float(i["obj_to_target"]) for i in infos])
    flags = {
        "reach": (np.array([i["hand_to_obj"] for i in infos]) <= radius if radius is not None
                  else np.array([float(i["near_object"]) >= 1 for i in infos])),
        "interact": (dist <= INTERACT_FRACTION * start)
                    | (np.array([bool(i["grasp_success"]) for i in infos]) & grasp),
        "transport": dist <= TRANSPORT_FRACTION * start,
        "complete": np.array([bool(i["success"]) for i in infos]),
    }
    first = {m: (int(np.argmax(f)) if f.any() else None) for m, f in flags.items()}
    furthest = max((k + 1 for k, m in enumerate(MILESTONES) if first[m] is not None), default=0)
    return Credit(furthest / len(MILESTONES), {m: first[m] is not None for m in MILESTONES}, first)
