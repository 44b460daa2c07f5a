"""Language-conditioned keyframe imitation, as a Meta-World v3 stand-in for the paper's real-robot study.

``waypoints.py`` turns a demo into 3-6 keyframes and drives the hand to one; ``credit.py`` scores an
episode with partial credit; ``scenes.py`` resets the tasks of a shared scene to one initial state;
``which_task.py`` scores an episode under its scene partners too; ``tasks.py`` lists the tasks and
loads their instructions.
The harness (``python -m eval imitate``): ``data.py`` records keyframe demos and cuts
training examples, ``policy.py`` is the waypoint policy, ``inputs.py`` feeds a featurizer from the
live simulation (and holds the state oracle), ``distractors.py`` makes the distractor split's visual
changes, ``rollout.py`` runs one scored episode and ``task.py`` trains and evaluates.
"""
import os

os.environ.setdefault("MUJOCO_GL", "egl")   # before anything imports mujoco

from .credit import MILESTONES, Credit, partial_credit, with_hand_to_obj  # noqa: E402
from .tasks import DEFAULT_TASKS, TASKS, Instructions, load_instructions  # noqa: E402
from .waypoints import Waypoint, WaypointController, extract_waypoints  # noqa: E402

__all__ = ["DEFAULT_TASKS", "MILESTONES", "TASKS", "Credit", "Instructions", "Waypoint", "WaypointController",
           "extract_waypoints", "load_instructions", "partial_credit", "with_hand_to_obj"]
