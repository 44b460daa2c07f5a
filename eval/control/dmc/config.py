"""The control options of a ``--env dmc:DOMAIN-TASK`` run: ControlConfig's, but the task and the
camera follow from the env string, so ``--tasks`` and ``--cameras`` are no options (a user passing
them gets the parser's one-line error) and a profile's Meta-World values for them are not read."""
from __future__ import annotations

from dataclasses import dataclass, field

from ...command import UsageError
from ..config import ControlConfig
from . import CAMERA, is_dmc, task_of

FROM_ENV = {"option": False}


@dataclass
class DMCControlConfig(ControlConfig):
    tasks: tuple[str, ...] = field(default=(), metadata=FROM_ENV)
    cameras: tuple[str, ...] = field(default=(), metadata=FROM_ENV)

    def __post_init__(self):
        if not is_dmc(self.env):
            raise UsageError(f"--env {self.env}: a DMC config needs --env dmc:DOMAIN-TASK")
        try:
            self.tasks, self.cameras = (task_of(self.env),), (CAMERA,)
        except ValueError as e:
            raise UsageError(str(e)) from None

