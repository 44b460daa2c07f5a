"""Sth-Sth-style captions for the sample clips: a declarative table plus the few functions that use it.

Every Meta-World task has a list of caption variants. A variant is a Something-Something-v2
``template`` whose ``[something]`` slots are filled, in order, by one of its ``placeholders`` lists.
Several templates and wordings per task keep the captions from being one string per task, as in the
crowd-sourced real release. Templates are taken from the real 174-class list where one fits.

A variant with ``"when"`` only applies when the object moved that way across the rendered image
(``"left_to_right"`` / ``"right_to_left"``), so directional captions match what the video shows.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from ..layout import normalise_template as label_key   # the labels.json key of a template

SLOT = "[something]"

CAPTIONS: dict[str, list[dict[str, Any]]] = {
    "drawer-open": [
        {"template": "Opening [something]",
         "placeholders": [["a drawer"], ["the drawer"], ["a green drawer"], ["the drawer of a small cabinet"]]},
        {"template": "Pulling [something] out of [something]",
         "placeholders": [["a drawer", "a cabinet"], ["the green drawer", "its box"]]},
    ],
    "drawer-close": [
        {"template": "Closing [something]",
         "placeholders": [["a drawer"], ["the drawer"], ["a green drawer"], ["the drawer of a small cabinet"]]},
    ],
    "door-open": [
        {"template": "Opening [something]",
         "placeholders": [["a door"], ["the cabinet door"], ["a black safe door"], ["the door of a safe"]]},
    ],
    "window-open": [
        {"template": "Opening [something]",
         "placeholders": [["a window"], ["the sliding window"], ["a small window"]]},
        {"template": "Pushing [something] from left to right", "when": "left_to_right",
         "placeholders": [["the window"], ["a sliding window pane"]]},
        {"template": "Pushing [something] from right to left", "when": "right_to_left",
         "placeholders": [["the window"], ["a sliding window pane"]]},
    ],
    "button-press-topdown": [
        {"template": "Pushing [something] so that it slightly moves",
         "placeholders": [["a button"], ["the red button"], ["a big red button"]]},
        {"template": "Poking [something] so it slightly moves",
         "placeholders": [["a button"], ["the red button on a yellow box"]]},
    ],
    "faucet-open": [
        {"template": "Opening [something]",
         "placeholders": [["a faucet"], ["the tap"], ["the water tap"]]},
        {"template": "Twisting [something]",
         "placeholders": [["a faucet handle"], ["the tap"]]},
    ],
    "dial-turn": [
        {"template": "Twisting [something]",
         "placeholders": [["a dial"], ["the knob"], ["a black dial"]]},
        {"template": "Spinning [something] that quickly stops spinning",
         "placeholders": [["a dial"], ["the knob"]]},
    ],
    "push": [
        {"template": "Pushing [something] from left to right", "when": "left_to_right",
         "placeholders": [["a puck"], ["the red puck"], ["a small red cylinder"]]},
        {"template": "Pushing [something] from right to left", "when": "right_to_left",
         "placeholders": [["a puck"], ["the red puck"], ["a small red cylinder"]]},
        {"template": "Moving [something] across a surface without it falling down",
         "placeholders": [["a puck"], ["the red puck"]]},
    ],
    "pick-place": [
        {"template": "Picking [something] up",
         "placeholders": [["a puck"], ["the red puck"], ["a small red cylinder"]]},
        {"template": "Lifting [something] up completely without letting it drop down",
         "placeholders": [["a puck"], ["the red puck"]]},
    ],
    "coffee-push": [
        {"template": "Moving [something] closer to [something]",
         "placeholders": [["a mug", "a coffee machine"], ["the cup", "the coffee maker"]]},
        {"template": "Putting [something] underneath [something]",
         "placeholders": [["a mug", "the coffee machine"], ["the cup", "a coffee maker"]]},
    ],
    "basketball": [
        {"template": "Putting [something] into [something]",
         "placeholders": [["a ball", "a basketball hoop"], ["the ball", "the hoop"]]},
        {"template": "Dropping [something] into [something]",
         "placeholders": [["a ball", "a hoop"], ["the small ball", "the basket"]]},
    ],
    "handle-press": [
        {"template": "Moving [something] down",
         "placeholders": [["a handle"], ["the lever"], ["a red handle"]]},
    ],
    # The tasks below are only in the `claims` set (plan.CLAIMS_TASKS).
    "box-close": [
        {"template": "Putting [something] onto [something]",
         "placeholders": [["a lid", "a box"], ["the wooden lid", "the box"]]},
        {"template": "Closing [something]",
         "placeholders": [["a box"], ["the wooden box"]]},
        {"template": "Covering [something] with [something]",
         "placeholders": [["a box", "its lid"], ["the small box", "a wooden lid"]]},
    ],
    "door-close": [
        {"template": "Closing [something]",
         "placeholders": [["a door"], ["the door of a safe"], ["a black safe door"]]},
        {"template": "Pushing [something] from left to right", "when": "left_to_right",
         "placeholders": [["a door"], ["the safe door"]]},
        {"template": "Pushing [something] from right to left", "when": "right_to_left",
         "placeholders": [["a door"], ["the safe door"]]},
    ],
    "door-lock": [
        {"template": "Moving [something] down",
         "placeholders": [["a lock"], ["the lock lever"], ["a small lever on a safe"]]},
        {"template": "Twisting [something]",
         "placeholders": [["a lock"], ["the lock of a safe"]]},
        {"template": "Moving part of [something]",
         "placeholders": [["a safe"], ["the black safe"]]},
    ],
    "door-unlock": [
        {"template": "Moving [something] up",
         "placeholders": [["a lock"], ["the lock lever"], ["a small lever on a safe"]]},
        {"template": "Twisting [something]",
         "placeholders": [["a lock"], ["the lock of a safe"]]},
        {"template": "Moving part of [something]",
         "placeholders": [["a safe"], ["the black safe"]]},
    ],
    "hand-insert": [
        {"template": "Putting [something] into [something]",
         "placeholders": [["a block", "a hole"], ["the small block", "a hole in the table"]]},
        {"template": "Moving [something] closer to [something]",
         "placeholders": [["a block", "a hole"], ["the small cube", "the hole"]]},
    ],
    "handle-press-side": [
        {"template": "Moving [something] down",
         "placeholders": [["a handle"], ["the lever"], ["a red handle"], ["the handle on the side of a box"]]},
    ],
    "handle-pull": [
        {"template": "Moving [something] up",
         "placeholders": [["a handle"], ["the lever"], ["a red handle"]]},
        {"template": "Lifting up one end of [something] without letting it drop down",
         "placeholders": [["a handle"], ["the red handle"]]},
    ],
    "handle-pull-side": [
        {"template": "Moving [something] up",
         "placeholders": [["a handle"], ["the lever"], ["a red handle"], ["the handle on the side of a box"]]},
        {"template": "Lifting up one end of [something] without letting it drop down",
         "placeholders": [["a handle"], ["the red handle"]]},
    ],
    "lever-pull": [
        {"template": "Moving [something] up",
         "placeholders": [["a lever"], ["the grey lever"], ["a long lever"]]},
        {"template": "Lifting up one end of [something] without letting it drop down",
         "placeholders": [["a lever"], ["the lever"]]},
    ],
    "peg-insert-side": [
        {"template": "Plugging [something] into [something]",
         "placeholders": [["a peg", "a hole"], ["the green peg", "a red box"], ["a green stick", "the hole in a box"]]},
        {"template": "Putting [something] into [something]",
         "placeholders": [["a peg", "a hole"], ["the green peg", "the hole of a red box"]]},
        {"template": "Picking [something] up",
         "placeholders": [["a peg"], ["the green peg"]]},
    ],
    "peg-unplug-side": [
        {"template": "Pulling [something] out of [something]",
         "placeholders": [["a peg", "a box"], ["the peg", "its socket"], ["a plug", "a white box"]]},
        {"template": "Taking [something] out of [something]",
         "placeholders": [["a peg", "a hole"], ["the plug", "the socket"]]},
    ],
    "pick-out-of-hole": [
        {"template": "Taking [something] out of [something]",
         "placeholders": [["a peg", "a hole"], ["the red peg", "the hole"]]},
        {"template": "Pulling [something] out of [something]",
         "placeholders": [["a peg", "a hole"], ["the small red peg", "a hole in the table"]]},
        {"template": "Picking [something] up",
         "placeholders": [["a peg"], ["the red peg"]]},
    ],
    "pick-place-wall": [
        {"template": "Picking [something] up",
         "placeholders": [["a puck"], ["the red puck"], ["a small red cylinder"]]},
        {"template": "Putting [something] next to [something]",
         "placeholders": [["a puck", "a wall"], ["the red puck", "the low wall"]]},
    ],
    "plate-slide": [
        {"template": "Moving [something] closer to [something]",
         "placeholders": [["a puck", "a goal"], ["the black puck", "the net"], ["a plate", "a small goal"]]},
        {"template": "Moving [something] across a surface without it falling down",
         "placeholders": [["a puck"], ["the black puck"]]},
    ],
    "plate-slide-side": [
        {"template": "Moving [something] closer to [something]",
         "placeholders": [["a puck", "a goal"], ["the black puck", "the net"], ["a plate", "a small goal"]]},
        {"template": "Pushing [something] from left to right", "when": "left_to_right",
         "placeholders": [["a puck"], ["the black puck"]]},
        {"template": "Pushing [something] from right to left", "when": "right_to_left",
         "placeholders": [["a puck"], ["the black puck"]]},
    ],
    "plate-slide-back": [
        {"template": "Pulling [something] out of [something]",
         "placeholders": [["a puck", "a goal"], ["the black puck", "the net"], ["a plate", "a small goal"]]},
        {"template": "Moving [something] away from [something]",
         "placeholders": [["a puck", "a goal"], ["the black puck", "the net"]]},
    ],
    "plate-slide-back-side": [
        {"template": "Pulling [something] out of [something]",
         "placeholders": [["a puck", "a goal"], ["the black puck", "the net"], ["a plate", "a small goal"]]},
        {"template": "Pulling [something] from left to right", "when": "left_to_right",
         "placeholders": [["a puck"], ["the black puck"]]},
        {"template": "Pulling [something] from right to left", "when": "right_to_left",
         "placeholders": [["a puck"], ["the black puck"]]},
    ],
    "push-wall": [
        {"template": "Pushing [something] from left to right", "when": "left_to_right",
         "placeholders": [["a puck"], ["the red puck"], ["a small red cylinder"]]},
        {"template": "Pushing [something] from right to left", "when": "right_to_left",
         "placeholders": [["a puck"], ["the red puck"], ["a small red cylinder"]]},
        {"template": "Moving [something] across a surface without it falling down",
         "placeholders": [["a puck"], ["the red puck"], ["a puck past a wall"]]},
    ],
    "shelf-place": [
        {"template": "Putting [something] onto [something]",
         "placeholders": [["a block", "a shelf"], ["the blue cube", "the wooden shelf"]]},
        {"template": "Picking [something] up",
         "placeholders": [["a block"], ["the blue cube"]]},
        {"template": "Lifting [something] up completely without letting it drop down",
         "placeholders": [["a block"], ["the small blue cube"]]},
    ],
    "soccer": [
        {"template": "Rolling [something] on a flat surface",
         "placeholders": [["a ball"], ["the small ball"], ["a soccer ball"]]},
        {"template": "Moving [something] closer to [something]",
         "placeholders": [["a ball", "a goal"], ["the ball", "the net"]]},
    ],
    "stick-push": [
        {"template": "Pushing [something] with [something]",
         "placeholders": [["a bottle", "a stick"], ["the thermos", "a blue stick"], ["a flask", "the stick"]]},
        {"template": "Picking [something] up",
         "placeholders": [["a stick"], ["the blue stick"]]},
    ],
    "stick-pull": [
        {"template": "Moving [something] across a surface without it falling down",
         "placeholders": [["a bottle"], ["the thermos"], ["a flask"]]},
        {"template": "Pulling [something] from left to right", "when": "left_to_right",
         "placeholders": [["a bottle"], ["the thermos"]]},
        {"template": "Pulling [something] from right to left", "when": "right_to_left",
         "placeholders": [["a bottle"], ["the thermos"]]},
        {"template": "Picking [something] up",
         "placeholders": [["a stick"], ["the blue stick"]]},
    ],
    "sweep": [
        {"template": "Pushing [something] so that it almost falls off but doesn't",
         "placeholders": [["a block"], ["the small cube"], ["a wooden block"]]},
        {"template": "Pushing [something] from left to right", "when": "left_to_right",
         "placeholders": [["a block"], ["the small cube"]]},
        {"template": "Pushing [something] from right to left", "when": "right_to_left",
         "placeholders": [["a block"], ["the small cube"]]},
    ],
    "sweep-into": [
        {"template": "Putting [something] into [something]",
         "placeholders": [["a block", "a hole"], ["the small cube", "a hole in the table"]]},
        {"template": "Moving [something] closer to [something]",
         "placeholders": [["a block", "a hole"], ["the small cube", "the hole"]]},
    ],
    "window-close": [
        {"template": "Closing [something]",
         "placeholders": [["a window"], ["the sliding window"], ["a small window"]]},
        {"template": "Pushing [something] from left to right", "when": "left_to_right",
         "placeholders": [["the window"], ["a sliding window pane"]]},
        {"template": "Pushing [something] from right to left", "when": "right_to_left",
         "placeholders": [["the window"], ["a sliding window pane"]]},
    ],
}


def fill(template: str, placeholders: list[str]) -> str:
    """The caption: each ``[something]`` slot replaced by the next placeholder."""
    if template.count(SLOT) != len(placeholders):
        raise ValueError(f"template {template!r} has {template.count(SLOT)} slots, got {placeholders!r}")
    parts = template.split(SLOT)
    return parts[0] + "".join(p + rest for p, rest in zip(placeholders, parts[1:]))


def templates(task: str) -> list[str]:
    """Every template a clip of `task` may be captioned with (Meta-World or grounded tabletop)."""
    return list(MOTIONS[task]) if task in MOTIONS else [v["template"] for v in CAPTIONS[task]]


def class_ids(tasks: list[str] | tuple[str, ...]) -> dict[str, str]:
    """labels.json: every template of `tasks`, brackets removed, -> "0", "1", ... in sorted order."""
    keys = sorted({label_key(t) for task in tasks for t in templates(task)})
    return {k: str(i) for i, k in enumerate(keys)}


def choose(task: str, direction: str | None, rng: np.random.Generator) -> tuple[str, list[str]]:
    """Pick (template, placeholders) for a clip of `task` whose object moved `direction` (or None)."""
    variants = [v for v in CAPTIONS[task] if v.get("when") in (None, direction)]
    variant = variants[int(rng.integers(len(variants)))]
    wordings = variant["placeholders"]
    return variant["template"], list(wordings[int(rng.integers(len(wordings)))])


#: The grounded tabletop motions (pipeline/sample/grounded.py) -> their Sth-Sth-style templates; the
#: first slot is the moved object, the second its landmark.
MOTIONS: dict[str, tuple[str, ...]] = {
    "table-push-left": ("Pushing [something] to the left of [something]",
                        "Moving [something] so it is on the left of [something]"),
    "table-push-right": ("Pushing [something] to the right of [something]",
                         "Moving [something] so it is on the right of [something]"),
    "table-push-together": ("Pushing [something] until it is touching [something]",
                            "Moving [something] so it is in contact with [something]",
                            "Sliding [something] until it is pressed against [something]"),
    "table-pull-apart": ("Moving [something] away from [something]",
                         "Pulling [something] away from [something] it was touching"),
    "table-stack": ("Putting [something] on top of [something]",
                    "Lifting [something] so it is stacked on [something]",
                    "Placing [something] so it is resting on [something]"),
    "table-unstack": ("Taking [something] off [something] that was supporting it",
                      "Lifting [something] off [something] below it",
                      "Removing [something] from on top of [something] under it"),
    "table-push-front": ("Pulling [something] toward the camera until it is the closest object",
                         "Moving [something] so it is the nearest one to you"),
    "table-push-back": ("Pushing [something] to the back, farthest from the camera",
                        "Pushing [something] away from you so it is at the back"),
    "table-push-far-left": ("Pushing [something] to the far left", "Moving [something] so it is the leftmost object",
                            "Pushing [something] furthest to the left"),
    "table-push-far-right": ("Pushing [something] to the far right", "Moving [something] so it is the rightmost object",
                             "Pushing [something] furthest to the right"),
}
WITH_LANDMARK = {m for m, ts in MOTIONS.items() if all(t.count("[something]") == 2 for t in ts)}
