"""python -m eval verify-experts: can this install make control demos? Prints JSON, exits 1 if not.

Checks that each task's scripted expert succeeds on at least `--min-rate` of seeded random resets
and that one tiny demo renders non-blank images from every default camera (headless GL works).
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass

from ..command import Command
from .demos import DEFAULT_CAMERAS, DEFAULT_TASKS, generate_demos, verify_experts


@dataclass(kw_only=True)
class VerifyOptions:
    tasks: tuple[str, ...] = DEFAULT_TASKS   # Meta-World tasks whose experts to check (default: R3M's five)
    episodes: int = 10                       # seeded random resets per task
    seed: int = 0                            # seed of the resets and the test demo
    min_rate: float = 0.9                    # expert success rate each task needs, a fraction


def main(opts: VerifyOptions) -> int:
    from importlib.metadata import version

    start = time.perf_counter()
    rates = verify_experts(opts.tasks, opts.episodes, opts.seed)
    demo = generate_demos(opts.tasks[0], 1, DEFAULT_CAMERAS, opts.seed, resolution=32)
    rendered = {cam: bool(paths[0]["images"].std() > 0) for cam, paths in demo.items()}
    ok = all(r >= opts.min_rate for r in rates.values()) and all(rendered.values())
    print(json.dumps({"ok": ok, "success_rate": rates, "episodes": opts.episodes, "seed": opts.seed,
                      "rendered": rendered, "metaworld": version("metaworld"), "mujoco": version("mujoco"),
                      "seconds": round(time.perf_counter() - start, 1)}, indent=2))
    return 0 if ok else 1


COMMAND = Command(__doc__, (VerifyOptions,), main)
