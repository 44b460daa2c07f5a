"""Held-out control episodes per second: episodes stepped in lockstep waves with one batched encode a
step (`eval/control/rollout.py`) next to the same episodes one at a time (`--envs 1`), in one run.

    python benchmarks/control_rollouts.py [--model random] [--episodes 16] [--envs 8] [--horizon 60] [--repeats 3]

A fresh BC policy (untrained: every episode runs the full horizon, so both sides step the same
frames) of a frozen random tiny ViT (or `--model`: a checkpoint, `oracle`) on the sample's
button-press-topdown / corner at 128 px. Interleaved repeats, medians; the outcomes must agree
(the oracle exactly; a featurizer up to the batched encoder's fp16 rounding). Prints one JSON object.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import torch  # noqa: E402

from eval.control.envs import make_env  # noqa: E402
from eval.control.inputs import ORACLE, frame_input  # noqa: E402
from eval.control.policy import BCPolicy  # noqa: E402
from eval.control.rollout import held_out_seeds, rollouts  # noqa: E402
from eval.driver import resolve  # noqa: E402

TASK, CAMERA, RES = "button-press-topdown", "corner", 128


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", default="random")
    ap.add_argument("--episodes", type=int, default=16)
    ap.add_argument("--envs", type=int, default=8)
    ap.add_argument("--horizon", type=int, default=60)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    model = resolve(args.model, 0, oracle=lambda: ORACLE)
    envs = [make_env("metaworld", TASK, CAMERA, RES) for _ in range(args.envs)]
    try:
        frames = frame_input(model, TASK, envs[0], envs[0].reset(0))
        torch.manual_seed(0)
        policy = BCPolicy(frames.embed_dim, frames.n_heads, envs[0].proprio_dim, envs[0].action_dim).eval()
        seeds = held_out_seeds(args.episodes, 0)
        times = {"one_at_a_time": [], "lockstep": []}
        outcomes = {}
        for _ in range(args.repeats):
            for name, pool in (("one_at_a_time", envs[:1]), ("lockstep", envs)):
                t0 = time.perf_counter()
                outcomes[name] = rollouts(pool, frames, policy, seeds, args.horizon)
                times[name].append(time.perf_counter() - t0)
    finally:
        for e in envs:
            e.close()
    steps = sum(e["steps"] for e in outcomes["lockstep"])
    med = {k: statistics.median(v) for k, v in times.items()}
    print(json.dumps({
        "model": frames.identity, "episodes": args.episodes, "envs": args.envs, "horizon": args.horizon,
        "env_steps": steps, "threads": torch.get_num_threads(),
        "ms_per_env_step": {k: round(1000 * v / steps, 2) for k, v in med.items()},
        "episodes_per_s": {k: round(args.episodes / v, 3) for k, v in med.items()},
        "speedup": round(med["one_at_a_time"] / med["lockstep"], 2),
        "same_outcomes": outcomes["lockstep"] == outcomes["one_at_a_time"],
        "same_success": [e["success"] for e in outcomes["lockstep"]] == [e["success"] for e in outcomes["one_at_a_time"]],
    }, indent=1))


if __name__ == "__main__":
    main()
