"""The tables of the README and docs/, made from committed result files (never typed): the default
run's headline numbers (`results/eval/<task>/<row>/metrics.json`), every row of grasp and refer with
the calibration's MDDs (`results/calibration/<task>/metrics.json`), the claims experiment's verdicts
(`results/claims/claims.json`) and where a fresh `dvc repro` spends its time
(`benchmarks/results/repro-stages.json`, written by `benchmarks/repro_stages.py`).
`python -m experiments.readme [--readme FILE ...]` rewrites each block between its markers in place
(default: README.md and every docs/ page; a page holds the blocks it wants); tests/test_readme.py
checks that the committed pages and results agree."""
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


# every grasp / refer row of the default run, in the order of docs/evaluation.md's table
ROWS = (("oracle", "oracle"), ("frozen random network", "random"), ("raw pixels", "pixels"),
        ("image-blind prior / random object", ("prior", "random-object")), ("newest object (sentence-blind)", ("", "newest-object")),
        ("V-Cond", "v-cond"), ("V-Cond, sentence-blind", ("", "v-cond-blind")), ("V-Gen", "v-gen"), ("R-MVP", "r-mvp"),
        ("R-R3M (ViT)", "r-r3m-vit"), ("R-R3M, the authors' one-vector interface", "r-r3m-vit-released"))
ROW_COLUMNS = (("grasp", "top1_pct"), ("grasp", "probe_top1_pct"), ("grasp", "probe_shift_top1_pct"), ("refer", "acc"))
CALIBRATION, STAGES = Path("results/calibration"), Path("benchmarks/results/repro-stages.json")


def rows_block(results: Path = RESULTS, calibration: Path = CALIBRATION) -> list[str]:
    from eval.report import LABELS
    from .claims.report import _cell
    gates, mdds = [], []
    for task in ("grasp", "refer"):
        cal = json.loads((calibration / task / "metrics.json").read_text())
        gates.append(f"{task} {'sensitive' if all(g['sensitive'] for g in cal['checks']['gate'].values()) else 'BLIND'}")
        mdds += [f"{task} {LABELS.get(m, m)} {d['difference']:.3f}" for m, d in sorted(cal["detectable_by_metric"].items())]
    lines = [f"Calibration gates: {', '.join(gates)}. Smallest differences a 5 % test detects with 80 % power: "
             f"{', '.join(mdds)}.", "",
             "| row | " + " | ".join(f"{t} {LABELS.get(m, m)}" for t, m in ROW_COLUMNS) + " |",
             "|---" * (len(ROW_COLUMNS) + 1) + "|"]
    for label, names in ROWS:
        names = names if isinstance(names, tuple) else (names, names)
        cells = []
        for (task, metric) in ROW_COLUMNS:
            name = names[0] if task == "grasp" else names[1]
            f = results / task / name / "metrics.json"
            cells.append(_cell(json.loads(f.read_text()).get(metric)) if name and f.is_file() else "–")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return lines


def stages_block(stages: Path = STAGES) -> list[str]:
    """Wall minutes per kind of stage of a fresh `dvc repro`, how busy the cores were, and the total."""
    import importlib.util
    script = Path(__file__).resolve().parents[1] / "benchmarks" / "repro_stages.py"     # a script, not a package
    spec = importlib.util.spec_from_file_location("repro_stages", script)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    run = json.loads(stages.read_text())
    return [f"{run['seconds'] / 60:.1f} min of `dvc repro` ({run['cpus']} cores busy {100 * run['cores_busy']:.0f} % of "
            f"the time; {run['machine']}, installing not included):", "", bench.table(run["stages"])]


BLOCKS = {"results-table": results_block, "claims-table": claims_block, "rows-table": rows_block,
          "stages-table": stages_block}


def current(readme: str, name: str) -> str:
    """The page's block `name`, markers included."""
    begin, end = marker(name)
    start, stop = readme.find(begin), readme.find(end)
    if start < 0 or stop < start:
        raise ValueError(f"the page has no {name} between {begin!r} and {end!r}")
    return readme[start:stop + len(end)]


def held(text: str) -> list[str]:
    """The blocks a page holds."""
    return [name for name in BLOCKS if marker(name)[0] in text]


def pages() -> list[Path]:
    return [Path("README.md"), *sorted(Path("docs").glob("*.md"))]


def block(name: str) -> str:
    begin, end = marker(name)
    return "\n".join([begin, *BLOCKS[name](), end])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m experiments.readme", description=__doc__.split("\n\n")[0])
    ap.add_argument("--readme", type=Path, nargs="+", help="the pages (default: README.md and docs/*.md)")
    a = ap.parse_args(argv)
    for page in a.readme or pages():
        try:
            text = new = page.read_text()
            names = held(text)
            if not names and a.readme:
                raise ValueError("the page holds no generated block")
            for name in names:
                new = new.replace(current(new, name), block(name))
        except (OSError, ValueError, KeyError, json.JSONDecodeError) as e:
            print(f"error: {page}: {e}", file=sys.stderr)
            return 2
        if new != text:
            from pipeline.io import atomic_output
            with atomic_output(page) as tmp:
                tmp.write_text(new)
    return 0


if __name__ == "__main__":
    sys.exit(main())
