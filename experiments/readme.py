"""The README's two tables, made from committed result files (never typed): the default run's headline
numbers (`results/eval/<task>/<row>/metrics.json`) and the claims experiment's verdicts
(`results/claims/claims.json`). `python -m experiments.readme [--readme FILE]` rewrites each block
between its markers in place; tests/test_readme.py checks that the committed README and results agree."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

RESULTS, CLAIMS = Path("results/eval"), Path("results/claims/claims.json")
# (task, metric): the columns of the results table; rows: the default run's models, then its baselines
COLUMNS = (("grasp", "top1_pct"), ("grasp", "probe_top1_pct"), ("grasp", "probe_top1_pct_1of16"),
           ("refer", "acc"), ("control", "success"), ("imitate", "credit"))
MODELS = ("v-cond", "v-gen", "r-mvp", "r-r3m-vit")
BASELINES = ("random", "pixels", "oracle")


def marker(name: str) -> tuple[str, str]:
    return (f"<!-- {name}: made by `python -m experiments.readme` from the committed results -->",
            f"<!-- /{name} -->")


def results_block(results: Path = RESULTS) -> list[str]:
    from eval.report import LABELS
    from .claims.report import _cell
    head = "| row | " + " | ".join(f"{t} {LABELS[m]}" for t, m in COLUMNS) + " |"
    lines = [head, "|---" * (len(COLUMNS) + 1) + "|"]
    for row in (*MODELS, *BASELINES):
        cells = []
        for task, metric in COLUMNS:
            f = results / task / row / "metrics.json"
            cells.append(_cell(json.loads(f.read_text()).get(metric)) if f.is_file() else "–")
        lines.append(f"| {row} | " + " | ".join(cells) + " |")
    return lines


def claims_block(claims_json: Path = CLAIMS) -> list[str]:
    from .claims.report import claims_table, verdict_groups
    out = []
    for title, group, counts in verdict_groups(json.loads(claims_json.read_text())):
        out += [f"{len(group)} {title}: {counts}.", "", *claims_table(group), ""]
    return out[:-1]


BLOCKS = {"results-table": results_block, "claims-table": claims_block}


def current(readme: str, name: str) -> str:
    """The README's block `name`, markers included."""
    begin, end = marker(name)
    start, stop = readme.find(begin), readme.find(end)
    if start < 0 or stop < start:
        raise ValueError(f"the README has no {name} between {begin!r} and {end!r}")
    return readme[start:stop + len(end)]


def block(name: str) -> str:
    begin, end = marker(name)
    return "\n".join([begin, *BLOCKS[name](), end])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m experiments.readme", description=__doc__.split("\n\n")[0])
    ap.add_argument("--readme", type=Path, default=Path("README.md"))
    a = ap.parse_args(argv)
    try:
        text = new = a.readme.read_text()
        for name in BLOCKS:
            new = new.replace(current(new, name), block(name))
    except (OSError, ValueError, KeyError, json.JSONDecodeError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if new != text:
        from pipeline.io import atomic_output
        with atomic_output(a.readme) as tmp:
            tmp.write_text(new)
    return 0


if __name__ == "__main__":
    sys.exit(main())
