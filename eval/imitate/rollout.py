"""One evaluation episode: query the policy at each keyframe, drive the hand to its waypoint, repeat up
to `max_keyframes` times, then score the whole episode with partial credit, under the instructed
task and under its scene partners (`which_task.py`).

Features are computed live from the state the episode is in (`Inputs`), rounded to fp16 as the cached
training features were, so the policy sees the same numbers a training example of that state would.
"""
from __future__ import annotations

from collections.abc import Sequence

import torch

from models import Encoded

from .credit import partial_credit
from .waypoints import Waypoint, WaypointController
from .which_task import Scored, Shadow, credit_or_zero, which_task


class LiveFeatures:
    """Features of the current state and an instruction, as the policy was trained on them."""

    def __init__(self, featurizer, inputs, pathway=None):
        self.featurizer, self.inputs, self.pathway = featurizer, inputs, pathway
        self._text: dict[str, Encoded] = {}

    @torch.no_grad()
    def __call__(self, data, obs, instruction: str) -> tuple[Encoded, Encoded | None]:
        f = self.featurizer
        x = f.preprocess(self.inputs(data, obs)[None])
        enc = f(x, [instruction] if f.accepts_language else None)
        vis = Encoded(enc.tokens.to(torch.float16).float(), enc.mask.bool(), enc.n_cls, enc.grid)
        if self.pathway is None:
            return vis, None
        if instruction not in self._text:
            t = self.pathway([instruction])
            self._text[instruction] = Encoded(t.tokens.to(torch.float16).float(), t.mask)
        return vis, self._text[instruction]


@torch.no_grad()
def episode(sim, obs, policy, live: LiveFeatures, instruction: str, controller: WaypointController,
            max_keyframes: int, shadows: Sequence[Shadow] = ()) -> dict:
    """Run one episode from the reset observation `obs`: its credit, milestones, steps and waypoints
    (each [x, y, z, gripper, steps the controller took to it]), each partner's credit on the same
    states (`shadows`, reset to the same start) and `which_task`."""
    policy.eval()
    live.inputs.begin()                      # the reset's render is this episode's first frame
    env, infos, waypoints = Scored(sim.env, shadows), [], []
    for k in range(max_keyframes):
        vis, text = live(sim.env.data, obs, instruction)
        proprio = torch.as_tensor(obs[:4], dtype=torch.float32)[None]
        xyz, gripper = policy.decode(policy(vis, text, proprio, torch.tensor([k])), proprio)
        wp = Waypoint(xyz[0].double().numpy(), float(gripper[0]), k)
        obs, steps = controller.run(env, obs, wp)
        infos += steps
        waypoints.append([*map(float, wp.xyz), wp.gripper, len(steps)])
        if len(infos) >= sim.env.max_path_length:
            break
    credit = partial_credit(infos, sim.task) if infos else None    # a policy that never moved scores 0
    others = {s.sim.task: credit_or_zero(s.infos, s.sim.task) for s in shadows}
    score = credit.score if credit else 0.0
    return {"credit": score, "success": bool(credit and credit.reached["complete"]),
            "reached": credit.reached if credit else {}, "partner_credit": others,
            "which_task": which_task(score, list(others.values())), "steps": len(infos), "waypoints": waypoints}
