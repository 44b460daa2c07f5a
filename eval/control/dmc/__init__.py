"""DeepMind Control Suite tasks as a control family: ``python -m eval control --env dmc:DOMAIN-TASK``.

The task comes from the ``--env`` string (``dmc:reacher-easy``, ``dmc:point_mass-easy``, ...), so
Meta-World's ``--tasks`` and ``--cameras`` (and the profile's values for them) do not apply: each task
is seen from camera 0, the one CortexBench (eai-vc ``DMC_BC_config.yaml``: ``camera: 0``) and DrQ-v2
render (DrQ-v2 uses 2 for quadruped only, which has no expert here). Its demo folder is
``<demos>/cam0/<task>.pickle`` (R3M's layout).

- ``env.py``: the suite task behind the harness's env interface (pixels from dm-control's renderer,
  action repeat, the velocity as proprioception, the suite's state as the oracle's input).
- ``experts.py`` (``lqr.py``): analytic experts on the true physics; ``demos.py``: their cached,
  deterministic R3M-format demos and their own scores; ``config.py``: the CLI's options for a dmc run.

DMC has no success flag: episodes run the whole horizon and score ``return``, the summed reward over
(horizon x action repeat) control steps; each step's reward is in [0, 1], so the score is in [0, 1]
and at the paper profile's 500-step horizon (x 2 = the suite's 1000-step episode) it is CortexBench's
DMC score / 1000 (eai-vc#14).
"""
from __future__ import annotations

PREFIX = "dmc:"
CAMERA_ID = 0
CAMERA = f"cam{CAMERA_ID}"
ACTION_REPEAT = 2          # DrQ-v2's for every task: the suite's 1000-step episode is 500 policy steps
EPISODE_STEPS = 1000       # every suite task's episode, in control steps (Tassa et al. 2018)
INSTALL = "pip install 'voltron-repro[dmc]'"


def is_dmc(env: str) -> bool:
    return env.startswith(PREFIX)


def task_of(env: str) -> str:
    """`dmc:reacher-easy` -> `reacher-easy`."""
    task = env[len(PREFIX):]
    if "-" not in task:
        raise ValueError(f"--env {env}: expected dmc:DOMAIN-TASK, e.g. dmc:reacher-easy")
    return task


def domain_and_task(task: str) -> tuple[str, str]:
    """`point_mass-easy` -> ("point_mass", "easy"): suite domains hold no "-", task names may hold "_"."""
    domain, _, name = task.partition("-")
    return domain, name


def env_named(argv: list[str]) -> str | None:
    """The value of `--env` in `argv` (`--env x` or `--env=x`), read before the parser is built."""
    for i, arg in enumerate(argv):
        if arg == "--env" and i + 1 < len(argv):
            return argv[i + 1]
        if arg.startswith("--env="):
            return arg[len("--env="):]
    return None
