"""python -m eval verify-experts: can this install make control demos? Prints JSON, exits 1 if not.

Checks that each task's scripted expert succeeds on at least `--min-rate` of seeded random resets
and that one tiny demo renders non-blank images from every default camera (headless GL works).
`--env dmc:DOMAIN-TASK` checks a DeepMind Control expert instead: its return (eval.control.dmc)
over `--episodes` resets of `--horizon` steps beside a random policy's from the same resets, ok when
the expert's 95 % interval lies above the random policy's, and one rendered frame is not blank.
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass

from ..command import Command, UsageError
from .envs import EnvUnavailable
from .demos import DEFAULT_CAMERAS, DEFAULT_TASKS, generate_demos, verify_experts


@dataclass(kw_only=True)
class VerifyOptions:
    env: str = "metaworld"                   # metaworld, or dmc:DOMAIN-TASK (a DeepMind Control expert's return)
    tasks: tuple[str, ...] = DEFAULT_TASKS   # Meta-World tasks whose experts to check (default: R3M's five)
    episodes: int = 10                       # seeded random resets per task
    seed: int = 0                            # seed of the resets and the test demo
    min_rate: float = 0.9                    # expert success rate each task needs, a fraction
    horizon: int = 500                       # dmc: policy steps per episode (500: the suite's whole episode)


def verify_dmc(opts: VerifyOptions) -> dict:
    """The dmc expert's and a random policy's returns over the same seeded resets."""
    from .dmc import is_dmc, task_of
    from .dmc.demos import expert_paths, has_expert, returns, score
    if not is_dmc(opts.env):
        raise ValueError(f"--env {opts.env}: choose metaworld or dmc:DOMAIN-TASK")
    task = task_of(opts.env)
    if not has_expert(task):
        raise ValueError(f"--env {opts.env}: no expert here")
    expert, floor = (score(returns(expert_paths(task, opts.episodes, opts.seed, 32, opts.horizon, images=False,
                                                random=random))) for random in (False, True))
    frame = expert_paths(task, 1, opts.seed, 32, 1)[0]["images"]
    ok = None not in (expert["ci95"][0], floor["ci95"][1]) and expert["ci95"][0] > floor["ci95"][1]
    return {"ok": bool(ok and frame.std() > 0), "return": {"expert": expert, "random": floor}, "task": task,
            "episodes": opts.episodes, "horizon": opts.horizon, "seed": opts.seed, "rendered": bool(frame.std() > 0)}


def main(opts: VerifyOptions) -> int:
    from importlib.metadata import version

    start = time.perf_counter()
    if opts.env != "metaworld":
        try:
            report = verify_dmc(opts)
        except (EnvUnavailable, ValueError) as e:
            raise UsageError(str(e)) from None
        report["seconds"] = round(time.perf_counter() - start, 1)
        print(json.dumps(report, indent=2))
        return 0 if report["ok"] else 1
    rates = verify_experts(opts.tasks, opts.episodes, opts.seed)
    demo = generate_demos(opts.tasks[0], 1, DEFAULT_CAMERAS, opts.seed, resolution=32)
    rendered = {cam: bool(paths[0]["images"].std() > 0) for cam, paths in demo.items()}
    ok = all(r >= opts.min_rate for r in rates.values()) and all(rendered.values())
    print(json.dumps({"ok": ok, "success_rate": rates, "episodes": opts.episodes, "seed": opts.seed,
                      "rendered": rendered, "metaworld": version("metaworld"), "mujoco": version("mujoco"),
                      "seconds": round(time.perf_counter() - start, 1)}, indent=2))
    return 0 if ok else 1


COMMAND = Command(__doc__, (VerifyOptions,), main)
