"""The language-conditioned imitation tasks and their instructions (``instructions/<task>.json``).

`DEFAULT_TASKS`, the two shared scenes of `scenes.py`: drawer-open / drawer-close start from one
half-open drawer, faucet-open / faucet-close from one faucet, so the first frame does not say which
task is asked and only the instruction does (the paper's tasks share one desk, paper l.412). Their
experts succeed from the shared starts on 20 of 20 seeds, and every goal is fixed by a visible
fixture (the renderer hides goal sites, so tasks with an invisible random goal could not be solved
from pixels). Four tasks, not more, for CPU cost: every episode renders and encodes a frame per
keyframe.

`TASKS` adds three earlier, single-task scenes (each task has its own start, so its first frame
names it): button-press-topdown, coffee-button, coffee-push (the one grasping task; the expert
closes the gripper on the mug). They still run with ``--tasks``.

Each task has 25 hand-written instructions of varied wording whose verbs tell the pair apart (open /
close, on / off): 20 for training, 5 held out for testing generalisation to new phrasings.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

DEFAULT_TASKS = ("drawer-open", "drawer-close", "faucet-open", "faucet-close")
TASKS = (*DEFAULT_TASKS, "button-press-topdown", "coffee-button", "coffee-push")
INSTRUCTIONS_DIR = Path(__file__).with_name("instructions")


@dataclass(frozen=True)
class Instructions:
    task: str
    train: tuple[str, ...]
    heldout: tuple[str, ...]


def load_instructions(tasks: tuple[str, ...] = TASKS,
                      root: str | os.PathLike = INSTRUCTIONS_DIR) -> dict[str, Instructions]:
    """Each task's instructions; an instruction given twice or to two tasks is an error."""
    out, owner = {}, {}
    for task in tasks:
        path = Path(root) / f"{task}.json"
        data = json.loads(path.read_text(encoding="utf-8"))
        if data.get("task") != task:
            raise ValueError(f"{path}: 'task' is {data.get('task')!r}, expected {task!r}")
        splits = {}
        for split in ("train", "heldout"):
            texts = data.get(split)
            if not texts or not all(isinstance(t, str) and t.strip() for t in texts):
                raise ValueError(f"{path}: {split!r} must be a non-empty list of non-empty strings")
            splits[split] = tuple(t.strip() for t in texts)
            for text in splits[split]:
                key = text.lower()
                if key in owner:
                    raise ValueError(f"{path}: {text!r} already given for {owner[key]}")
                owner[key] = f"{task} {split}"
        out[task] = Instructions(task, splits["train"], splits["heldout"])
    return out
