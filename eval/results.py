"""Where every `python -m eval <task>` run ends: `details.json` (everything reproducible) and
`metrics.json` (the headline numbers `dvc metrics show` lists), both written atomically as sorted,
indented JSON, and `timings.json` beside them for what differs run to run.

Seconds, per-step milliseconds and feature-cache hits are split out of both payloads by key name
(`is_run_info`) into `timings.json`, which no DVC stage declares or hashes (`.dvcignore` keeps it
out of directory hashes too): a rerun with the same inputs rewrites `metrics.json` and
`details.json` byte for byte, so `dvc.lock` does not change.
"""
from __future__ import annotations

from pathlib import Path

from pipeline.io import write_json

TIMINGS = "timings.json"


def is_run_info(key: str) -> bool:
    """Keys whose values depend on the machine or on what ran before (wall time, cache state)."""
    return "seconds" in key or key.startswith("ms_per") or key.startswith("feature_cache")


def split_run_info(value):
    """(value without run-info keys, the run-info keys with the same nesting, or None if none)."""
    if isinstance(value, dict):
        kept, info = {}, {}
        for k, v in value.items():
            if is_run_info(k):
                info[k] = v
                continue
            kept[k], sub = split_run_info(v)
            if sub is not None:
                info[k] = sub
        return kept, (info or None)
    if isinstance(value, list):
        parts = [split_run_info(v) for v in value]
        infos = [i for _, i in parts]
        return [k for k, _ in parts], (infos if any(i is not None for i in infos) else None)
    return value, None


def write_results(out: Path, details: dict, metrics: dict, allow_nan: bool = True,
                  extra: dict[str, dict] | None = None) -> dict:
    """Write details.json, metrics.json (and `extra` files, compact) under `out`; return the metrics.
    Run info goes to timings.json."""
    out = Path(out)
    details, info = split_run_info(details)
    metrics, minfo = split_run_info(metrics)
    for name, payload in (("details.json", details), ("metrics.json", metrics)):
        write_json(out / name, payload, allow_nan=allow_nan)
    for name, payload in (extra or {}).items():
        write_json(out / name, payload, allow_nan=allow_nan, compact=True)
    write_json(out / TIMINGS, {"details": info or {}, "metrics": minfo or {}})
    return metrics
