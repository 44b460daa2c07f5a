"""``python -m eval.control.verify``: can this install make control demos? Prints JSON, exits 1 if not.

Checks that each task's scripted expert succeeds on at least `--min-rate` of seeded random resets
and that one tiny demo renders non-blank images from every default camera (headless GL works).
"""
from __future__ import annotations

import argparse
import json
import sys
import time

from .demos import DEFAULT_CAMERAS, DEFAULT_TASKS, generate_demos, verify_experts


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m eval.control.verify", description=__doc__)
    parser.add_argument("--tasks", nargs="+", default=list(DEFAULT_TASKS),
                        help="Meta-World tasks whose experts to check (default: R3M's five)")
    parser.add_argument("--episodes", type=int, default=10,
                        help="seeded random resets per task (default %(default)s)")
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of the resets and the test demo (default %(default)s)")
    parser.add_argument("--min-rate", type=float, default=0.9,
                        help="expert success rate each task needs, a fraction (default %(default)s)")
    args = parser.parse_args(argv)

    from importlib.metadata import version

    start = time.perf_counter()
    rates = verify_experts(args.tasks, args.episodes, args.seed)
    demo = generate_demos(args.tasks[0], 1, DEFAULT_CAMERAS, args.seed, resolution=32)
    rendered = {cam: bool(paths[0]["images"].std() > 0) for cam, paths in demo.items()}
    ok = all(r >= args.min_rate for r in rates.values()) and all(rendered.values())
    print(json.dumps({"ok": ok, "success_rate": rates, "episodes": args.episodes, "seed": args.seed,
                      "rendered": rendered, "metaworld": version("metaworld"), "mujoco": version("mujoco"),
                      "seconds": round(time.perf_counter() - start, 1)}, indent=2))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
