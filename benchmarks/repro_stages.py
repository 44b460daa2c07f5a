"""Where `dvc repro` spends its time: a per-stage table of wall seconds and how busy the cores were.

    python benchmarks/repro_stages.py [--out stages.json] [-- DVC REPRO ARGS, e.g. --force]

Runs `dvc repro` here (stdout passed through), stamps each "Running stage" line DVC prints, and reads
/proc/stat at every stage boundary, so each stage gets its wall time and its mean core use (1.0 = every
core busy the whole time). Prints one JSON object (stages in the order run, the total, the share of the
wall time the cores were busy) and a markdown table on stderr. Timings go nowhere DVC hashes.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

STAGE = re.compile(r"^Running stage '([^']+)'")


def busy_jiffies() -> tuple[int, int]:
    """(busy, total) CPU jiffies over all cores since boot: busy excludes idle and iowait."""
    fields = [int(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    idle = fields[3] + (fields[4] if len(fields) > 4 else 0)
    return sum(fields) - idle, sum(fields)


def machine() -> str:
    """The CPU's model name: a fresh run's time depends on it (docs/reproducibility.md)."""
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return "unknown CPU"


def family(stage: str) -> str:
    """`evaluate@v-cond-grasp` -> `evaluate grasp`: the row a table groups a stage under."""
    name, _, item = stage.partition("@")
    task = next((t for t in ("grasp", "refer") if item.endswith(t)), "")
    return f"{name} {task}".strip()


def table(stages: list[dict]) -> str:
    groups: dict[str, dict] = {}
    for s in stages:
        g = groups.setdefault(family(s["stage"]), {"n": 0, "seconds": 0.0, "busy": 0.0})
        g["n"] += 1
        g["seconds"] += s["seconds"]
        g["busy"] += s["seconds"] * s["cores_busy"]
    total = sum(g["seconds"] for g in groups.values()) or 1.0
    rows = ["| stages | n | minutes | share | cores busy |", "|---|---|---|---|---|"]
    for name, g in sorted(groups.items(), key=lambda kv: -kv[1]["seconds"]):
        rows.append(f"| {name} | {g['n']} | {g['seconds'] / 60:.1f} | {100 * g['seconds'] / total:.0f} % "
                    f"| {100 * g['busy'] / max(g['seconds'], 1e-9):.0f} % |")
    return "\n".join(rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, help="also write the JSON here")
    ap.add_argument("dvc_args", nargs=argparse.REMAINDER, help="after `--`: arguments for `dvc repro`")
    args = ap.parse_args()
    extra = [a for a in args.dvc_args if a != "--"]
    stages: list[dict] = []
    current, t0, j0 = "(dvc: checking)", time.perf_counter(), busy_jiffies()
    start = t0

    def close(now: float, jiffies: tuple[int, int]) -> None:
        busy, total = jiffies[0] - j0[0], jiffies[1] - j0[1]
        stages.append({"stage": current, "seconds": round(now - t0, 1),
                       "cores_busy": round(busy / total, 3) if total else 0.0})

    proc = subprocess.Popen(["dvc", "repro", *extra], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, bufsize=1)
    for line in proc.stdout:
        sys.stdout.write(line)
        m = STAGE.match(line)
        if m:
            now, j = time.perf_counter(), busy_jiffies()
            close(now, j)
            current, t0, j0 = m.group(1), now, j
    rc = proc.wait()
    close(time.perf_counter(), busy_jiffies())
    wall = sum(s["seconds"] for s in stages)
    busy = sum(s["seconds"] * s["cores_busy"] for s in stages)
    out = {"rc": rc, "machine": machine(), "cpus": os.cpu_count(), "date": time.strftime("%Y-%m-%d"),
           "dvc_args": extra, "seconds": round(time.perf_counter() - start, 1),
           "cores_busy": round(busy / wall, 3) if wall else 0.0, "stages": stages}
    text = json.dumps(out, indent=1)
    if args.out:
        args.out.write_text(text + "\n")
    print(text)
    print(table(stages), file=sys.stderr)
    sys.exit(rc)


if __name__ == "__main__":
    main()
