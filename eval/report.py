"""python -m eval report [--results results/eval] [--calibration results/calibration] [--out results]

Every grasp / refer result in one place: `<out>/report.json` ({task: {row: {metric: {"mean", "ci95",
"n"}}}}, a row per evaluated model and per baseline), `<out>/report.md` (per task a table of the
headline metrics with 95 % intervals, each row marked where it differs significantly from the frozen
random network by a paired bootstrap on the shared test images, eval/stats.py) and figures under
`<out>/report/` (per task the headline metric with interval whiskers and the baselines as reference
lines; the calibration ladders). Rows come from `<results>/<task>/<row>/{details,items}.json`.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from . import stats
from .results import write_json

TASKS = {"grasp": ("top1_pct", ["top1_pct", "top5_pct", "top10_pct", "top1"]),
         "refer": ("acc25", ["acc25", "acc25_free", "acc25_touching", "acc25_stacked"])}
BASELINES = {"grasp": ["oracle", "random", "prior", "chance"],
             "refer": ["oracle", "random", "mean-box", "random-object", "newest-object"]}
LABELS = {"top1_pct": "Top-1 %", "top5_pct": "Top-5 %", "top10_pct": "Top-10 %", "top1": "Top-1",
          "acc25": "acc@0.25", "acc25_free": "free", "acc25_touching": "touching", "acc25_stacked": "stacked"}


def load_rows(folder: Path) -> dict[str, dict]:
    """{row: {"details", "items"}} for every result folder under `folder`, models first (sorted),
    then the baselines in their fixed order."""
    rows = {}
    for d in sorted(p for p in folder.iterdir() if p.is_dir()) if folder.is_dir() else []:
        if (d / "details.json").is_file() and (d / "items.json").is_file():
            rows[d.name] = {"details": json.loads((d / "details.json").read_text()),
                            "items": json.loads((d / "items.json").read_text())}
    task = folder.name
    order = [r for r in rows if r not in BASELINES.get(task, [])] + [r for r in BASELINES.get(task, []) if r in rows]
    return {r: rows[r] for r in order}


def versus_random(rows: dict, metric: str) -> dict[str, dict]:
    """Paired bootstrap difference of each row from `random` on the headline metric."""
    if "random" not in rows:
        return {}
    ref = rows["random"]["items"]
    out = {}
    for name, row in rows.items():
        items = row["items"]
        if name == "random" or items["groups"] != ref["groups"]:
            continue
        a, b = items["metrics"][metric], ref["metrics"][metric]
        out[name] = stats.difference((a["num"], a["den"]), (b["num"], b["den"]))
    return out


def _cell(m: dict) -> str:
    if m["mean"] is None:
        return "–"
    return f"{m['mean']:.3f} [{m['ci95'][0]:.3f}, {m['ci95'][1]:.3f}]"


def markdown(report: dict, sig: dict, notes: dict, calibrations: dict, figures: dict) -> str:
    lines = ["# Evaluation report", "",
             "Every number is the mean over head seeds with a 95 % interval (" + stats.METHOD + "); n = head seeds. "
             "▲ / ▼: significantly above / below the frozen random network (paired bootstrap over the shared "
             "test images, 5 %); = : not distinguishable from it. Baselines are listed below the models.", ""]
    for task, rows in report.items():
        headline, metrics = TASKS[task]
        lines += [f"## {task}", "", notes[task], ""]
        lines.append("| row | " + " | ".join(LABELS[m] for m in metrics) + " | n | vs random | note |")
        lines.append("|---|" + "---|" * (len(metrics) + 3))
        for name, row in rows.items():
            d = sig[task].get(name)
            mark = "" if name == "random" else "–" if d is None else ("▲" if d["significant"] and d["mean"] > 0
                                                                        else "▼" if d["significant"] else "=")
            note = notes.get((task, name), "")
            lines.append(f"| {name} | " + " | ".join(_cell(row[m]) for m in metrics)
                         + f" | {row[headline]['n']} | {mark} | {note} |")
        lines.append("")
        if task in figures:
            lines += [f"![{task}]({figures[task]})", ""]
        cal = calibrations.get(task)
        if cal:
            c, det = cal["checks"], cal["detectable"]
            lines += [f"Calibration ({len(cal['rungs'])} rungs, {cal['seeds']} seeds): noise ladder monotone within "
                      f"its intervals: **{'yes' if c['monotone'] else 'no'}**; constant features at the image-blind "
                      f"level: **{'yes' if c['constant_at_blind_level'] else 'no'}**; pixel statistics above constant: "
                      f"**{'yes' if c['pixel_stats_above_constant'] else 'no'}**. Smallest difference in "
                      f"{LABELS[det['metric']]} detectable (5 %, power 0.8) at this size "
                      f"({det['test_groups']} test images): **{det['difference']:.3f}**.", ""]
            if c["violations"]:
                lines += ["Out of order: " + "; ".join(c["violations"]), ""]
            if f"calibration-{task}" in figures:
                lines += [f"![calibration {task}]({figures[f'calibration-{task}']})", ""]
    return "\n".join(lines) + "\n"


def _figure_setup():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    plt.rcParams.update({"svg.hashsalt": "voltron", "font.size": 9})
    return plt


def _save(fig, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    fig.savefig(tmp, format="png", dpi=110, metadata={"Software": None})
    os.replace(tmp, path)


def _whiskers(ms: list[dict]) -> tuple[list[float], list[list[float]]]:
    """Means and (below, above) whisker lengths of {"mean", "ci95"} metrics (absent ones as 0)."""
    means = [m["mean"] or 0 for m in ms]
    return means, [[y - (m["ci95"][0] or 0) for y, m in zip(means, ms)],
                   [(m["ci95"][1] or 0) - y for y, m in zip(means, ms)]]


def _reference_lines(ax, rows: list[tuple[str, dict]]) -> None:
    styles = ["--", ":", "-.", (0, (5, 1)), (0, (1, 3)), (0, (3, 1, 1, 1))]
    for k, (name, m) in enumerate(rows):
        ax.axhline(m["mean"] or 0, linestyle=styles[k % len(styles)], color=f"C{k + 1}", linewidth=1.2,
                   label=f"{name} {_cell(m)}")


def _finish(plt, fig, ax, ylabel: str, title: str, path: Path) -> None:
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)


def task_figure(task: str, rows: dict, path: Path) -> None:
    """Bar chart of the headline metric with CI whiskers; baselines as horizontal reference lines."""
    plt = _figure_setup()
    headline = TASKS[task][0]
    models = [r for r in rows if r not in BASELINES[task]]
    fig, ax = plt.subplots(figsize=(max(4.0, 0.6 * len(models) + 2.5), 3.4))
    means, err = _whiskers([rows[r][headline] for r in models])
    ax.bar(range(len(models)), means, yerr=err, capsize=3, color="#4c72b0")
    _reference_lines(ax, [(b, rows[b][headline]) for b in BASELINES[task] if b in rows])
    ax.set_xticks(range(len(models)), models, rotation=35, ha="right")
    _finish(plt, fig, ax, LABELS[headline], f"{task}: {LABELS[headline]} (mean, 95 % interval)", path)


def calibration_figure(cal: dict, path: Path) -> None:
    """Headline metric against the oracle's noise level (with intervals); the other rungs as lines."""
    plt = _figure_setup()
    metric = cal["detectable"]["metric"]
    fig, ax = plt.subplots(figsize=(5.2, 3.4))
    noisy = [r for r in cal["rungs"] if r["noise"] is not None]
    ys, err = _whiskers([r["metrics"][metric] for r in noisy])
    ax.errorbar([r["noise"] for r in noisy], ys, yerr=err, marker="o", capsize=3, color="C0", label="oracle + noise")
    _reference_lines(ax, [(r["name"], r["metrics"][metric]) for r in cal["rungs"] if r["noise"] is None])
    ax.set_xlabel("noise (std of each oracle dimension)")
    _finish(plt, fig, ax, LABELS[metric], f"{cal['task']} calibration ({cal['seeds']} seeds)", path)


def build(results: Path, calibration: Path, out: Path) -> dict:
    report, sig, notes, cals, figures = {}, {}, {}, {}, {}
    for task, (headline, metrics) in TASKS.items():
        rows = load_rows(results / task)
        if not rows:
            continue
        report[task] = {name: {m: row["details"]["metrics"][m] for m in metrics} for name, row in rows.items()}
        sig[task] = versus_random(rows, headline)
        first = next(iter(rows.values()))["details"]
        n_test = first.get("n_test") or first.get("n", {}).get("test")
        notes[task] = (f"Profile `{first.get('profile', '?')}`, {n_test} test "
                       f"{'images' if task == 'grasp' else 'expressions'} on `{first['data']['root']}`.")
        for name, row in rows.items():
            d = row["details"]
            flags = (["collapsed head"] if d.get("collapsed") else []) + \
                    ([f"language: {d['fusion']}"] if d.get("fusion") else [])
            notes[(task, name)] = ", ".join(flags)
        figures[task] = f"report/{task}.png"
        task_figure(task, report[task], out / figures[task])
        cal_file = calibration / task / "details.json"
        if cal_file.is_file():
            cals[task] = json.loads(cal_file.read_text())
            figures[f"calibration-{task}"] = f"report/calibration-{task}.png"
            calibration_figure(cals[task], out / figures[f"calibration-{task}"])
    if not report:
        raise FileNotFoundError(f"no grasp or refer results under {results}")
    write_json(out / "report.json", report)
    text = markdown(report, sig, notes, cals, figures)
    (out / "report.md").parent.mkdir(parents=True, exist_ok=True)
    tmp = out / f".report.md.tmp-{os.getpid()}"
    tmp.write_text(text)
    os.replace(tmp, out / "report.md")
    return report


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m eval report", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--results", type=Path, default=Path("results/eval"))
    ap.add_argument("--calibration", type=Path, default=Path("results/calibration"))
    ap.add_argument("--out", type=Path, default=Path("results"))
    a = ap.parse_args(argv)
    try:
        report = build(a.results, a.calibration, a.out)
    except (FileNotFoundError, json.JSONDecodeError, KeyError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(json.dumps({task: sorted(rows) for task, rows in report.items()}, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
