"""Training curves for `dvc plots`: one file per loss term, every model in it, so each chart overlays them.

    python -m eval curves --logs results/train-logs --out results/curves

`<logs>/<model>.csv` is a run's Lightning CSV log (one wide row per logged step, `train/<term>_step`
and `val/<term>` columns; each pretrain stage copies its own there, so one stage can depend on every
model's log as one directory). Writes `<out>/<split>-<term>.csv` in long format, `model,step,value`,
with the values copied as logged (no float reformatting: same logs, same bytes). `dvc.yaml` plots
that folder with `.dvc/plots/by-model.json` (colour = model, dash = revision). Learning rate and
epoch-mean columns (`_epoch`) are not terms and are left out.
"""
from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path

from pipeline.io import write_bytes

from .command import Command, UsageError


class CurveError(ValueError):
    """A log that cannot be read; the message names the file."""


def terms(header: list[str]) -> dict[str, str]:
    """{"<split>-<term>": column} for the loss-term columns of a Lightning CSV header."""
    out = {}
    for col in header:
        split, _, name = col.partition("/")
        if split == "train" and name.endswith("_step"):
            out[f"train-{name.removesuffix('_step')}"] = col
        elif split == "val" and not name.endswith("_epoch"):
            out[f"val-{name}"] = col
    return out


def read_log(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    try:
        with open(path, newline="") as f:
            reader = csv.DictReader(f)
            rows = list(reader)
            header = list(reader.fieldnames or [])
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise CurveError(f"{path}: cannot read the training log ({e})") from None
    if "step" not in header:
        raise CurveError(f"{path}: not a Lightning CSV log (no 'step' column)")
    return header, rows


def long_tables(logs: dict[str, Path]) -> dict[str, str]:
    """{"<split>-<term>": CSV text model,step,value} over the `logs` of every model, in model then step order."""
    tables: dict[str, list[tuple[str, int, str]]] = {}
    for model in sorted(logs):
        header, rows = read_log(logs[model])
        for name, col in terms(header).items():
            points = tables.setdefault(name, [])
            for r in rows:
                if r.get(col) not in (None, ""):
                    try:
                        points.append((model, int(r["step"]), r[col]))
                    except ValueError:
                        raise CurveError(f"{logs[model]}: step {r['step']!r} is not an integer") from None
    out = {}
    for name, points in sorted(tables.items()):
        if not points:                          # a column every model left empty: nothing to draw
            continue
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["model", "step", "value"])
        w.writerows(sorted(points, key=lambda p: (p[0], p[1])))
        out[name] = buf.getvalue()
    return out


def write_curves(logs_dir: Path, out: Path) -> list[str]:
    """Write one long CSV per term under `out` (stale ones removed); return their names."""
    logs = {p.stem: p for p in sorted(Path(logs_dir).glob("*.csv"))}
    if not logs:
        raise CurveError(f"{logs_dir}: no training logs (<model>.csv) to plot")
    tables = long_tables(logs)
    out.mkdir(parents=True, exist_ok=True)
    for old in out.glob("*.csv"):
        if old.stem not in tables:
            old.unlink(missing_ok=True)
    for name, text in tables.items():
        write_bytes(out / f"{name}.csv", text.encode())
    return sorted(tables)


@dataclass(kw_only=True)
class CurvesOptions:
    logs: Path = Path("results/train-logs")   # folder of <model>.csv training logs (Lightning CSV logs)
    out: Path = Path("results/curves")        # folder for the <split>-<term>.csv files dvc plots overlays


def main(opts: CurvesOptions) -> int:
    try:
        names = write_curves(opts.logs, opts.out)
    except CurveError as e:
        raise UsageError(str(e)) from None
    print(f"{len(names)} curves in {opts.out}: {', '.join(names)}")
    return 0


COMMAND = Command(__doc__, (CurvesOptions,), main)
