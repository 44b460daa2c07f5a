"""results/claims: claims.json (the verdicts), report.md (the verdicts, the numbers behind them, the
scaling probe) and figures/ (loss curves, evaluation bars with intervals, intent curves)."""
from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np

from eval import report as eval_report
from pipeline.io import atomic_output, write_json
from . import curves, effects
from .catalog import CLAIMS, Results

MODELS = ("v-cond", "v-cond-nolang", "v-cond-shuffled", "v-dual", "v-gen", "r-mvp", "r-r3m-vit", "r-m3ae")
PROBES = ("probe-short", "v-cond", "probe-wide")
PAIR = ("v-cond", "r-mvp")              # the paper's core comparison (paper l.304-306): judged against the random network
SAME_INIT = {"probe-short": "v-cond"}   # same seed and shape: one initialisation, evaluated once
CONTROL = ("v-cond", "v-cond-mean", "v-dual", "v-gen", "r-mvp", "r-mvp-mean", "r-mvp-cls")
IMITATE = ("v-cond", "v-dual", "v-gen")
BASELINES = {**eval_report.BASELINES,   # the root rows this experiment depends on (its dvc.yaml)
             "grasp": ["oracle", "random", "pixels", "prior", "chance"],
             "refer": ["oracle", "random", "pixels", "random-object", "newest-object"]}
HEADLINE = {task: eval_report.TASKS[task][0] for task in eval_report.TASKS}   # refer: `acc`, by selection
TASKS = ("grasp", "refer", "control", "imitate", "intent")


def judge(results: Results, tasks: tuple[str, ...] = TASKS) -> list[dict]:
    """The verdict of every claim whose evaluation is among `tasks` (the loss-curve claims always)."""
    out = []
    for c in CLAIMS:
        if c.task != "pretrain" and c.task not in tasks:
            continue
        effect = c.effect(results)
        gate = results.gate(c.task, c.metric) if c.metric else None
        verdict, reason = effects.verdict(effect, c.paper_effect, gate["sensitive"] if gate else None)
        out.append({"id": c.id, "kind": c.kind, "claim": c.claim, "paper_source": c.paper_source,
                    "measure": c.measure, "task": c.task, "metric": c.metric,
                    "effect": {k: effect[k] for k in ("mean", "ci95", "n")}, "paper_effect": c.paper_effect,
                    "gate": gate, "mdd": effects.detectable(effect), "verdict": verdict, "reason": reason,
                    **({"parts": effect["parts"]} if "parts" in effect else {})})
    return out


GROUPS = (("paper", "claims of the paper"), ("control", "controls of the instrument"))


def verdict_groups(claims: list[dict]) -> list[tuple[str, list[dict], str]]:
    """(title, claims, "n reproduced, n not reproduced, ...") per kind present, paper claims first."""
    out = []
    for kind, title in GROUPS:
        group = [c for c in claims if c.get("kind", "paper") == kind]
        if group:
            out.append((title, group, ", ".join(f"{sum(c['verdict'] == v for c in group)} {v}" for v in effects.VERDICTS)))
    return out


def claims_table(claims: list[dict]) -> list[str]:
    """The verdict table of `claims` (claims.json entries); the README's Claims table is this one."""
    lines = ["| claim | effect (mean [95 % interval], n) | paper | gate | MDD | verdict |", "|---|---|---|---|---|---|"]
    for c in claims:
        e, g, mdd = c["effect"], c.get("gate"), c.get("mdd")
        gate = "–" if not g else ("sensitive" if g["sensitive"] else "**blind**")
        lines.append(f"| `{c['id']}` | {_cell(e)} (n = {e['n']}) | {c['paper_effect']:g} | {gate} | "
                     f"{'–' if mdd is None else f'{mdd:g}'} | **{c['verdict']}** |")
    return lines


WORD = re.compile(r"[a-z]+")


def caption_stats(clips: Path, refer: Path) -> dict:
    """What the pretraining captions say: clips and distinct captions per scene family, and how many of
    the refer proxy's expression words they use (the words a grounded caption can teach)."""
    from pipeline.sample.captions import MOTIONS
    grounded = {t for ts in MOTIONS.values() for t in ts}
    captions = {"grounded": [], "metaworld": []}
    for split in ("train", "validation"):
        for item in json.loads((clips / f"something-something-v2-{split}.json").read_text()):
            captions["grounded" if item["template"] in grounded else "metaworld"].append(item["label"].lower())
    refer_words = {w for split in ("train", "val", "test")
                   for r in json.loads((refer / f"{split}_expressions.json").read_text()).values()
                   for w in WORD.findall(r["sentence"].lower())}
    used = {w for cs in captions.values() for c in cs for w in WORD.findall(c)}
    return {"clips": {f: len(c) for f, c in captions.items()}, "distinct": {f: len(set(c)) for f, c in captions.items()},
            "refer_words": len(refer_words), "refer_words_covered": len(refer_words & used),
            "refer_words_missing": sorted(refer_words - used)}


def weight_change(runs: Path, model: str) -> float:
    """||trained - init|| / ||init|| over every weight: whether pretraining moved the network at all."""
    from safetensors.numpy import load_file
    a, b = (load_file(runs / model / w / "model.safetensors") for w in ("export", "init"))
    num = sum(float(np.sum((a[k].astype(np.float64) - b[k]) ** 2)) for k in a)
    den = sum(float(np.sum(b[k].astype(np.float64) ** 2)) for k in b)
    return round(float(np.sqrt(num / den)), 4)


def positive_control(claims: list[dict], results: Results) -> list[str]:
    """Whether each positive control passed (interval wholly above 0) and, where one failed, which link
    of pretraining -> features -> probe failed, each measured."""
    rows = [c for c in claims if c.get("kind") == "control" and c["task"] in ("grasp", "refer")]
    if not rows:
        return []
    lines = []
    for c in rows:
        ok = c["effect"]["ci95"][0] is not None and c["effect"]["ci95"][0] > 0
        lines.append(f"- `{c['id']}`: {_cell(c['effect'])}: " + ("**passed** (interval above 0)." if ok else
                                                                  "**failed** (interval not above 0)."))
    for m in ("v-cond", "r-mvp"):
        steps, recon = results.curve(m, "train/recon_step")
        first, _, last = curves._windows(steps, recon)
        lines.append(f"- {m}: training reconstruction fell from {first.mean():.4f} (first 10 % of steps) to "
                     f"{last.mean():.4f} (last 10 %); its weights moved by {weight_change(results.runs, m):.3f} of "
                     "their initial norm.")
    return lines


def _cell(m: dict | None) -> str:
    return "–" if m is None else eval_report._cell(m)


def init_of(results: Results, run: str) -> str:
    """The run whose `init` evaluation stands for `run`'s: itself, or the SAME_INIT run after checking
    that both initialisations are the same bytes."""
    other = SAME_INIT.get(run)
    if other is None:
        return run
    files = [sorted((results.runs / r / "init").glob("*.safetensors")) for r in (run, other)]
    if not files[0] or [f.name for f in files[0]] != [f.name for f in files[1]] or any(
            a.read_bytes() != b.read_bytes() for a, b in zip(*files)):
        raise ValueError(f"{results.runs / run / 'init'} is not the same initialisation as "
                         f"{results.runs / other / 'init'}: evaluate it (experiments/claims/params.yaml probe_init)")
    return other


def _rows(results: Results, task: str, init: tuple[str, ...]) -> dict[str, dict]:
    """Every row of one task: models (trained, then `<model> init` for those in `init`), then the baselines."""
    rows: dict[str, dict] = {}
    if task in ("grasp", "refer"):
        for m in MODELS:
            rows[m] = results.row(task, m)
        for m in init:
            rows[m + " init"] = results.row(task, m, "init")
        for b in BASELINES[task]:
            rows[b] = effects.read_row(results.baselines / task / b)
    elif task == "control":
        for name in (*CONTROL, "oracle", "random"):
            rows[name] = results.row(task, name)
    elif task == "imitate":
        for m in IMITATE:
            rows[m] = results.row(task, m)
        for b in ("oracle", "random"):
            rows[b] = effects.read_row(results.baselines / task / b)
    else:
        rows = eval_report.load_rows(results.results / "intent")
    return rows


def _transfer_table(task: str, rows: dict) -> list[str]:
    """Trained vs its own initialisation, and vs the frozen random network, on the headline metric."""
    h = HEADLINE[task]
    lines = ["| model | trained | own init | trained - init | trained - random |", "|---|---|---|---|---|"]
    for m in MODELS:
        t, i, r = rows[m], rows.get(m + " init"), rows["random"]
        d_init = effects.difference(t, i, h) if i else None
        d_rand = effects.difference(t, r, h)
        lines.append(f"| {m} | {_cell(t['metrics'][h])} | {_cell(i and i['metrics'][h])} | {_cell(d_init)} "
                     f"| {_cell(d_rand)} |")
    lines += ["", "| baseline | " + eval_report.LABELS[h] + " |", "|---|---|"]
    lines += [f"| {b} | {_cell(rows[b]['metrics'][h])} |" for b in BASELINES[task] if b in rows]
    return lines


def _metric_table(task: str, rows: dict) -> list[str]:
    columns = eval_report.columns(task, {n: r["metrics"] for n, r in rows.items()})[1]
    metrics = [m for m in columns if any(m in r["metrics"] for r in rows.values())]
    lines = ["| row | " + " | ".join(eval_report.LABELS[m] for m in metrics) + " |", "|---" * (len(metrics) + 1) + "|"]
    for name, r in rows.items():
        lines.append(f"| {name} | " + " | ".join(_cell(r["metrics"].get(m)) for m in metrics) + " |")
    return lines


def _probe_effects(results: Results, probes: tuple[str, ...]) -> dict[str, dict]:
    """Per probe run: its metrics.json and, per task, (trained, own init, trained - init) on the headline."""
    out = {}
    for p in probes:
        out[p] = {"metrics": json.loads((results.runs / p / "metrics.json").read_text())}
        for task in ("grasp", "refer"):
            h = HEADLINE[task]
            t, i = results.row(task, p), results.row(task, init_of(results, p), "init")
            out[p][task] = (t["metrics"][h], i["metrics"][h], effects.difference(t, i, h))
    return out


def _probe_table(probe: dict[str, dict]) -> list[str]:
    lines = ["| run | steps | val recon | grasp trained | grasp own init | grasp trained - init | refer trained "
             "| refer own init | refer trained - init |", "|---" * 9 + "|"]
    for p, e in probe.items():
        m = e["metrics"]
        cells = [p, str(m["steps"]), f"{m.get('val/recon', float('nan')):.4f}"]
        cells += [_cell(x) for task in ("grasp", "refer") for x in e[task]]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def _against_random(rows: dict, models: tuple[str, ...], probe: dict[str, dict]) -> list[str]:
    """Whether the trained `models` beat the frozen random network (their interval wholly above
    its interval) on grasp and refer and, when any does not, what the scaling probe says."""
    lines, above = [], []
    for task in ("grasp", "refer"):
        if task not in rows:
            continue
        h = HEADLINE[task]
        r = rows[task]["random"]["metrics"][h]
        for m in models:
            t = rows[task][m]["metrics"][h]
            above.append(t["ci95"][0] > r["ci95"][1])
            lines.append(f"- {task} `{h}`: {m} {_cell(t)} against the random network's {_cell(r)}: "
                         + ("above it." if above[-1] else "not above it."))
    if not lines:
        return []
    lines = [f"**{sum(above)} of {len(above)} trained intervals lie wholly above the frozen random network's.**",
             "", *lines]
    if all(above) or not probe:
        return lines
    gains = [(p, task) for p, e in probe.items() for task in ("grasp", "refer") if e[task][2]["ci95"][0] > 0]
    recon = [e["metrics"].get("val/recon") for e in probe.values()]
    steps = [e["metrics"]["steps"] for e in probe.values()]
    lines += ["", "What the scaling probe says (V-Cond, trained minus its own initialisation):", ""]
    lines += [f"- {p} ({e['metrics']['steps']} steps, val recon {e['metrics'].get('val/recon', float('nan')):.4f}): "
              f"grasp {_cell(e['grasp'][2])}, refer {_cell(e['refer'][2])}" for p, e in probe.items()]
    if gains:
        lines += ["", "Trained beat its own initialisation at: " + ", ".join(f"{p} on {t}" for p, t in gains) + "."]
    else:
        lines += ["", f"At no probed setting ({min(steps)} to {max(steps)} steps, validation reconstruction "
                  f"{max(recon):.4f} down to {min(recon):.4f}) did the trained features beat their own "
                  "initialisation on grasp or refer (no interval wholly above zero): within this budget a "
                  f"lower pretraining loss did not transfer to either task, so {' and '.join(models)} could "
                  "not rise above the random network here."]
    return lines


def _pretrain_table(results: Results, batch: int) -> list[str]:
    keys = ("val/recon", "val/lm", "val/ppl", "val/mlm", "val/mlm_ppl", "val/lang_accuracy", "val/tcn_accuracy")
    lines = ["| model | steps | examples | " + " | ".join(keys) + " |", "|---" * (len(keys) + 3) + "|"]
    for m in MODELS:
        d = json.loads((results.runs / m / "metrics.json").read_text())
        vals = [f"{d[k]:.4g}" if k in d else "–" for k in keys]
        lines.append(f"| {m} | {d['steps']} | {d['steps'] * batch} | " + " | ".join(vals) + " |")
    return lines


def curve_figure(results: Results, models: tuple[str, ...], columns: dict[str, str], ylabel: str, path: Path,
                 transform=None, log: bool = False, batch: int = 16) -> None:
    plt = eval_report._figure_setup()
    fig, ax = plt.subplots(figsize=(5.6, 3.4))
    for k, m in enumerate(models):
        steps, values = results.curve(m, columns[m])
        values = transform(values) if transform else values
        ax.plot(steps, curves.smooth(values), color=f"C{k}", linewidth=1.3, label=f"{m} ({columns[m].split('/')[1]})")
    ax.set_xlabel(f"optimiser step (batch {batch})")
    if log:
        ax.set_yscale("log")
    eval_report._finish(plt, fig, ax, ylabel, f"{ylabel}, smoothed over 5 logged steps", path)


def intent_figure(rows: dict, path: Path) -> None:
    """Per scorer, the distribution over episodes of contrast and Spearman (mean and 95 % interval)."""
    plt = eval_report._figure_setup()
    names = list(rows)
    fig, ax = plt.subplots(figsize=(5.6, 3.4))
    for j, metric in enumerate(("contrast", "spearman")):
        ms = [rows[n]["metrics"][metric] for n in names]
        means, err = eval_report._whiskers(ms)
        ax.errorbar(np.arange(len(names)) + 0.15 * (2 * j - 1), means, yerr=err, fmt="o", capsize=3,
                    color=f"C{j}", label=eval_report.LABELS[metric])
    ax.axhline(0, color="grey", linewidth=0.8)
    ax.set_xticks(range(len(names)), names, rotation=35, ha="right")
    eval_report._finish(plt, fig, ax, "rank correlation", "intent: per-episode scores (mean, 95 % interval)", path)


INTENT_CURVES = ("v-gen", "r-r3m-vit", "time")


def copy_intent_curves(results: Results, figures: Path) -> list[str]:
    """The intent run's raw score curves (eval/intent/plots.py) for the scorers the claims compare."""
    names = []
    for scorer in INTENT_CURVES:
        src = results.results / "intent" / "plots" / f"scores-{scorer}.png"
        if src.is_file():
            dst = figures / f"intent-curves-{scorer}.png"
            with atomic_output(dst) as tmp:
                shutil.copyfile(src, tmp)
            names.append(dst.name)
    return names


def build(results: Results, out: Path, header: str = "", init: tuple[str, ...] = MODELS,
          tasks: tuple[str, ...] = TASKS, probes: tuple[str, ...] = PROBES, batch: int = 16) -> list[dict]:
    """`init`: the models whose own initialisation was evaluated (experiments/claims/params.yaml claims_eval.init);
    `tasks`: the evaluations that ran (claims on the others are left out and named in the report);
    `probes`: the scaling probe's runs (none: no probe section); `batch`: the runs' batch size."""
    unknown = sorted(set(init) - set(MODELS)) + sorted(set(tasks) - set(TASKS))
    if unknown:
        raise ValueError(f"--init / --tasks {' '.join(unknown)}: not a claims model ({', '.join(MODELS)}) "
                         f"or task ({', '.join(TASKS)})")
    claims = judge(results, tasks)
    write_json(out / "claims.json", claims)
    figures = out / "figures"
    rows = {task: _rows(results, task, tuple(init)) for task in TASKS if task in tasks}
    curve_figure(results, ("v-cond", "v-cond-nolang", "r-mvp"), {m: "train/recon_step" for m in MODELS},
                 "reconstruction loss", figures / "reconstruction.png", batch=batch)
    curve_figure(results, ("v-gen", "r-m3ae"), {"v-gen": "train/lm_step", "r-m3ae": "train/mlm_step"},
                 "language perplexity", figures / "language.png", transform=np.exp, log=True, batch=batch)
    for task, task_rows in rows.items():
        if task == "intent":
            intent_figure(task_rows, figures / "intent.png")
        else:
            eval_report.task_figure(task, {n: r["metrics"] for n, r in task_rows.items()}, figures / f"{task}.png")
    curves_png = copy_intent_curves(results, figures)
    with atomic_output(out / "report.md") as tmp:
        tmp.write_text(markdown(claims, results, rows, header, curves_png, probes, batch))
    return claims


def markdown(claims: list[dict], results: Results, rows: dict, header: str, intent_curves: list[str],
             probes: tuple[str, ...] = PROBES, batch: int = 16) -> str:
    from .effects import __doc__ as rule
    lines = ["# The claims experiment", "", header, ""]
    for title, group, counts in verdict_groups(claims):
        lines += [f"**{len(group)} {title}: {counts}.**", "", *claims_table(group), ""]
    lines += ["Each effect is signed so that a positive value is the paper's direction; `gate`: the task's "
              "sensitivity gate (`eval calibrate`, results/calibration), `MDD`: the comparison's minimum "
              "detectable difference.", "", "## Verdict rule", "", rule.split("\n\n", 2)[-1].strip(), "",
              "## How each claim is measured", ""]
    lines += [f"- `{c['id']}` ({c['paper_source']}): {c['claim']} Measured as {c['measure']}. "
              f"Verdict: {c['verdict']}, {c['reason']}." for c in claims]
    left = [c.id for c in CLAIMS if c.task not in rows and c.task != "pretrain"]
    if left:
        lines += ["", f"Not run here, so not judged: {', '.join(f'`{i}`' for i in left)} (no "
                  f"{', '.join(t for t in TASKS if t not in rows)} evaluation)."]
    if results.clips.is_dir() and results.refer.is_dir():
        cs = caption_stats(results.clips, results.refer)
        lines += ["", "## Pretraining captions", "",
                  f"Train and validation clips: {cs['clips']['metaworld']} Meta-World ({cs['distinct']['metaworld']} "
                  f"distinct captions) and {cs['clips']['grounded']} grounded tabletop clips ({cs['distinct']['grounded']} "
                  f"distinct). The captions use **{cs['refer_words_covered']} of the {cs['refer_words']} words** of the "
                  "refer proxy's expressions" + (f" (not: {', '.join(cs['refer_words_missing'])})."
                                                 if cs["refer_words_missing"] else ".")]
    pc = positive_control(claims, results)
    if pc:
        lines += ["", "## Positive control: did pretraining on grounded captions register at all?", "", *pc]
    lines += ["", "## Pretraining (final validation losses)", "", *_pretrain_table(results, batch), "",
              "![reconstruction](figures/reconstruction.png)", "", "![language](figures/language.png)", ""]
    probe = _probe_effects(results, probes) if probes else {}
    if probe:
        lines += ["## Scaling probe (V-Cond)", "", *_probe_table(probe), ""]
    against = _against_random(rows, PAIR, probe)
    if against:
        lines += ["## Did training beat the frozen random network?", "", *against, ""]
    for task in ("grasp", "refer"):
        if task in rows:
            lines += [f"## {task}: trained vs own initialisation and the frozen random network", "",
                      *_transfer_table(task, rows[task]), "", f"![{task}](figures/{task}.png)", ""]
    for task in ("control", "imitate", "intent"):
        if task in rows:
            lines += [f"## {task}", "", *_metric_table(task, rows[task]), "", f"![{task}](figures/{task}.png)", ""]
    lines += [f"![{name}](figures/{name})" for name in intent_curves]
    return "\n".join(lines) + "\n"
