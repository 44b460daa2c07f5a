"""python -m eval report [--results results/eval] [--calibration results/calibration] [--out results]

Every result in one place: `<out>/report.json` ({task: {row: {metric: {"mean", "ci95", "n"}}}}, a
row per evaluated model and per baseline), `<out>/report.md` (per task a table of the headline
metrics with 95 % intervals, each row marked where it differs significantly from the frozen random
network by a paired bootstrap on the shared test items, eval/stats.py) and figures under
`<out>/report/` (per task the headline metric with interval whiskers and the baselines as reference
lines; the calibration ladders). Rows come from `<results>/<task>/<row>/{metrics,details,items}.json`;
intent's scorers share one run, `<results>/intent/{metrics,details,items}.json`, keyed by scorer.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.io import atomic_output, write_bytes, write_json

from . import stats
from .command import Command, UsageError

TASKS = {"grasp": ("top1_pct", ["top1_pct", "probe_top1_pct", "shift_top1_pct", "probe_shift_top1_pct",
                               "probe_top1_pct_1of16", "probe_top1_pct_1of4"]),
         "refer": ("acc", ["acc", "acc_free", "acc_touching", "acc_stacked"]),
         "control": ("success", ["success", "final_success"]),
         "imitate": ("credit", ["credit", "success", "which_task", "distractor_credit"]),
         "intent": ("contrast", ["contrast", "spearman", "win_rate"])}
PAPER_PROTOCOL = {"refer": ("acc25", ["acc25", "acc25_free", "acc25_touching", "acc25_stacked"])}  # rows without `acc`
BASELINES = {"grasp": ["oracle", "random", "pixels", "prior", "chance"],
             "refer": ["oracle", "random", "pixels", "mean-box", "random-object", "newest-object"],
             "control": ["oracle", "random"],
             "imitate": ["oracle", "random", "language-blind"],
             "intent": ["oracle", "random", "time"]}
EPISODIC = ("control", "imitate")    # per-episode values: each row's MDD is printed beside its headline
SAMPLES = {"grasp": "head seeds", "refer": "head seeds", "control": "policy seeds", "imitate": "policy seeds",
           "intent": "episodes"}
LABELS = {"top1_pct": "Top-1 %", "top5_pct": "Top-5 %", "top10_pct": "Top-10 %", "top1": "Top-1",
          "probe_top1_pct": "probe Top-1 %", "shift_top1_pct": "shift Top-1 %", "probe_shift_top1_pct": "probe shift",
          "probe_top1_pct_1of16": "probe 1/16 labels", "probe_top1_pct_1of4": "probe 1/4 labels",
          "acc": "acc", "acc_free": "free", "acc_touching": "touching", "acc_stacked": "stacked", "acc25": "acc@0.25", "acc25_free": "free", "acc25_touching": "touching", "acc25_stacked": "stacked",
          "success": "success", "final_success": "final success", "credit": "credit", "which_task": "which task",
          "distractor_credit": "distractor credit", "contrast": "contrast", "spearman": "Spearman",
          "win_rate": "win rate"}


def _read(path: Path):
    return json.loads(path.read_text())


def load_rows(folder: Path) -> dict[str, dict]:
    """{row: {"metrics", "details", "items"}} for every result under `folder` (a folder per row, or
    intent's one run keyed by scorer), models first (sorted), then the baselines in their fixed order."""
    task, rows = folder.name, {}
    if (folder / "items.json").is_file():                   # one run, a row per scorer
        metrics, details, items = (_read(folder / f"{n}.json") for n in ("metrics", "details", "items"))
        rows = {name: {"metrics": metrics[name], "details": {**details, **details["models"][name]},
                       "items": items[name]} for name in sorted(metrics)}
    for d in sorted(p for p in folder.iterdir() if p.is_dir()) if folder.is_dir() else []:
        if all((d / f"{n}.json").is_file() for n in ("metrics", "details", "items")):
            rows[d.name] = {n: _read(d / f"{n}.json") for n in ("metrics", "details", "items")}
    order = [r for r in rows if r not in BASELINES.get(task, [])] + [r for r in BASELINES.get(task, []) if r in rows]
    return {r: rows[r] for r in order}


def nested(items: dict) -> bool:
    """Whether a row's items differ per seed (control's held-out episodes): eval/stats.py's nested estimates."""
    return items.get("design") == "nested"


def paired_difference(a: dict, b: dict, metric: str) -> dict | None:
    """mean(a) - mean(b) of `metric` for two rows' `items` on the same test groups, by the paired
    bootstrap of eval/stats.py ({"mean", "ci95", "significant"}), or paired by seed for nested items;
    None when the groups or seeds differ or a row lacks the metric. Counts (num, den) and plain
    per-item values are both handled."""
    if a["groups"] != b["groups"] or metric not in a["metrics"] or metric not in b["metrics"]:
        return None
    ma, mb = a["metrics"][metric], b["metrics"][metric]
    if nested(a) or nested(b):
        if a.get("seeds") != b.get("seeds"):
            return None
        return stats.difference_nested(ma["values"], mb["values"])
    if "values" in ma:
        return stats.difference_values(np.asarray(ma["values"], dtype=np.float64),
                                       np.asarray(mb["values"], dtype=np.float64))
    return stats.difference((ma["num"], ma["den"]), (mb["num"], mb["den"]))


def versus_random(rows: dict, metric: str) -> dict[str, dict]:
    """Paired bootstrap difference of each row from `random` on the headline metric."""
    if "random" not in rows:
        return {}
    diffs = {name: paired_difference(row["items"], rows["random"]["items"], metric)
             for name, row in rows.items() if name != "random"}
    return {name: d for name, d in diffs.items() if d is not None}


def power(rows: dict, metric: str) -> dict:
    """The minimum detectable difference (5 %, power 0.8; eval/stats.py) of `metric` per row, from the
    row's own standard error (bootstrap over seeds and episodes; over seeds for nested items), and the design's: a metric in [0, 1]
    has at most 1/4 variance an episode (a rate of 0.5), so without seed variation its SE is
    0.5 / sqrt(seeds x episodes). A row whose episodes all agree has SE 0 and an MDD of 0 that a
    second model would not keep; the design's MDD is the one to plan with."""
    per_row, sizes = {}, set()
    for name, row in rows.items():
        values = row["items"]["metrics"].get(metric, {}).get("values")
        if values is not None:
            v = np.asarray(values, dtype=np.float64)
            se = stats.standard_error_nested(v) if nested(row["items"]) else stats.standard_error_values(v)
            per_row[name] = round(stats.detectable_difference(se), 3)
            sizes.add(int(np.isfinite(v).sum()))
    if not per_row:
        return {}
    n = min(sizes)
    return {"metric": metric, "rows": per_row, "episodes": n,
            "at_half": round(stats.detectable_difference(0.5 / np.sqrt(n)), 3)}


def power_heading(p: dict) -> str:
    if not p:
        return ""
    median = float(np.median(list(p["rows"].values())))
    return (f" — MDD in {LABELS[p['metric']]}: {median:.3f} (median of the rows' own, beside each); a row at a rate "
            f"of 0.5 whose seeds agreed: {p['at_half']:.3f} over {p['episodes']} episodes (seeds x episodes)")


def _cell(m: dict) -> str:
    if m["mean"] is None or None in m["ci95"]:
        return "–" if m["mean"] is None else f"{m['mean']:.3f}"
    return f"{m['mean']:.3f} [{m['ci95'][0]:.3f}, {m['ci95'][1]:.3f}]"


def markdown(report: dict, sig: dict, notes: dict, calibrations: dict, figures: dict, powers: dict | None = None) -> str:
    lines = ["# Evaluation report", "",
             "Every number is a mean with a 95 % interval (" + stats.METHOD + "; imitation and intent resample "
             "seeds and episodes the same way; control, whose held-out episodes are drawn per policy seed, takes a "
             "Student-t interval over the seeds' means); n = head seeds (grasp, refer), policy seeds (control, "
             "imitate) or episodes (intent). ▲ / ▼: significantly above / below the frozen random network (paired "
             "bootstrap over the shared test items, 5 %; control: paired by seed); = : not distinguishable from "
             "it. Baselines are listed below the models.", ""]
    for task, rows in report.items():
        headline, metrics = columns(task, rows)
        metrics = [m for m in metrics if any(m in row for row in rows.values())]
        pw = (powers or {}).get(task, {})
        lines += [f"## {task}{gate_heading(calibrations.get(task))}{power_heading(pw)}", "", notes[task], ""]
        lines.append("| row | " + " | ".join(LABELS[m] for m in metrics) + (" | MDD" if pw else "")
                     + " | n | vs random | note |")
        lines.append("|---|" + "---|" * (len(metrics) + 3 + bool(pw)))
        for name, row in rows.items():
            d = sig[task].get(name)
            mark = "" if name == "random" else "–" if d is None else ("▲" if d["significant"] and d["mean"] > 0
                                                                        else "▼" if d["significant"] else "=")
            note = notes.get((task, name), "")
            mdd = (f" | {pw['rows'][name]:.3f}" if name in pw["rows"] else " | –") if pw else ""
            lines.append(f"| {name} | " + " | ".join(_cell(row[m]) if m in row else "–" for m in metrics)
                         + f"{mdd} | {row[headline]['n']} | {mark} | {note} |")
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


def columns(task: str, rows: dict) -> tuple[str, list[str]]:
    """The task's headline and columns; refer rows of the paper protocol (no `acc`) get its own."""
    headline, metrics = TASKS[task]
    if task in PAPER_PROTOCOL and not any(headline in row for row in rows.values()):
        return PAPER_PROTOCOL[task]
    return headline, metrics


def gate_heading(cal: dict | None) -> str:
    """' — sensitive: ... MDD ...' from a calibration's gate, or ' — BLIND' when it fails."""
    if not cal or "gate" not in cal.get("checks", {}):
        return ""
    gates, mdd = cal["checks"]["gate"], cal.get("detectable_by_metric", {})
    parts = [f"{LABELS.get(g, g)} {'yes' if v['sensitive'] else 'no'}"
             + (f", MDD {mdd[g]['difference']:.3f}" if g in mdd else "") for g, v in gates.items()]
    verdict = "sensitive" if cal["checks"]["sensitive"] else "BLIND (the calibration gate failed)"
    return f" — {verdict} ({'; '.join(parts)})"


def _figure_setup():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    plt.rcParams.update({"svg.hashsalt": "voltron", "font.size": 9})
    return plt


def _save(fig, path: Path) -> None:
    with atomic_output(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110, metadata={"Software": None})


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
    headline = columns(task, rows)[0]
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


def _task_note(task: str, rows: dict) -> str:
    first = next(iter(rows.values()))
    d, groups = first["details"], len(first["items"]["groups"])
    where = f" on `{d['data']['root']}`" if isinstance(d.get("data"), dict) and "root" in d["data"] else ""
    unit = {"grasp": "test images", "refer": "test images", "control": "held-out episodes per seed",
            "imitate": "evaluation episodes per seed", "intent": "episodes"}[task]
    extra = ""
    if d.get("protocol") == "select":
        extra = (f" Protocol `select`: choose the named object among the image's ({d['candidates']['mean']} on "
                 f"average); chance (mean 1 / N) {d['chance']['acc']:.3f}.")
    elif task == "grasp" and d.get("n_shift"):
        extra = (f" Probe: closed-form ridge on the patch tokens (one fit, n = 1); shift: {d['n_shift']} images of "
                 f"unseen camera poses and textures.")
    return f"Profile `{d.get('profile', '?')}`, {groups} {unit}{where}; n = {SAMPLES[task]}.{extra}"


def _row_note(task: str, d: dict) -> str:
    flags = (["collapsed head"] if d.get("collapsed") else []) + \
            ([f"language: {d['fusion']}"] if d.get("fusion") else []) + (["sentence-blind"] if d.get("blind") else [])
    if task in ("control", "imitate") and "language" in d:
        flags.append(f"language: {d['language'] or 'none'}")
    if task == "imitate" and d.get("blind_model"):
        flags.append(f"{d['blind_model']} with every instruction removed")
    return ", ".join(flags)


def build(results: Path, calibration: Path, out: Path) -> dict:
    report, sig, notes, cals, figures, powers = {}, {}, {}, {}, {}, {}
    for task in TASKS:
        rows = load_rows(results / task)
        if not rows:
            continue
        headline, metrics = columns(task, {n: r["metrics"] for n, r in rows.items()})
        report[task] = {name: {m: row["metrics"][m] for m in metrics if m in row["metrics"]}
                        for name, row in rows.items()}
        sig[task] = versus_random(rows, headline)
        if task in EPISODIC:
            powers[task] = power(rows, headline)
        notes[task] = _task_note(task, rows)
        for name, row in rows.items():
            notes[(task, name)] = _row_note(task, row["details"])
        figures[task] = f"report/{task}.png"
        task_figure(task, report[task], out / figures[task])
        cal_file = calibration / task / "details.json"
        if cal_file.is_file():
            cals[task] = json.loads(cal_file.read_text())
            figures[f"calibration-{task}"] = f"report/calibration-{task}.png"
            calibration_figure(cals[task], out / figures[f"calibration-{task}"])
    if not report:
        raise FileNotFoundError(f"no results under {results} for any of {', '.join(TASKS)}: "
                                f"`dvc repro` makes them (or `python -m eval TASK --model ...` one at a time)")
    write_json(out / "report.json", report)
    text = markdown(report, sig, notes, cals, figures, powers)
    write_bytes(out / "report.md", text.encode())
    return report


@dataclass(kw_only=True)
class ReportOptions:
    results: Path = Path("results/eval")              # evaluation results, <results>/<task>/<row>/
    calibration: Path = Path("results/calibration")   # calibration runs, <calibration>/<task>/details.json
    out: Path = Path("results")                       # where report.json, report.md and report/ figures go


def main(opts: ReportOptions) -> int:
    try:
        report = build(opts.results, opts.calibration, opts.out)
    except (FileNotFoundError, json.JSONDecodeError, KeyError) as e:
        raise UsageError(str(e)) from None
    print(json.dumps({task: sorted(rows) for task, rows in report.items()}, sort_keys=True))
    return 0


COMMAND = Command(__doc__, (ReportOptions,), main)
