"""Forward+backward step time of our models next to the authors' reference, on identical inputs.

    python benchmarks/model_step_time.py [--models v-cond,v-gen,r-mvp,r-r3m-vit] [--steps 3] [--rounds 2]

Batch 8, 224x224, ViT-S (encoder 12 x 384, decoder 6 x 192), 2 threads, OMP_WAIT_POLICY=PASSIVE
for both (the script re-executes itself with it). The reference runs in its own venv
(`tests/reference/setup_ref_env.sh .venv-ref`, built here if missing) through
`benchmarks/reference_step_time.py`, which also writes the inputs we are timed on. Our language-using
models run a frozen LM of DistilBERT's shape every step, as the reference does ("ours"), and again
with the LM's features cached, which is how our training reads them ("ours_cached"), and with the
transformer blocks compiled as well (`models.compile_blocks`, the paper recipes' `compile: true`:
"ours_cached_compiled"; "ours_compiled" for R-MVP, which has no language). Rounds
alternate reference and ours, so drift on the shared machine hits both; medians over all steps.
Every variant runs at fp32 and again under CPU bf16 autocast (`--precisions`), the reference too. Prints
one JSON object with the medians and the ratios reference / ours. "gemm_only" and "gemm_attention" are the
self times of the matrix products, and of them plus the attention kernels, in one of our cached fp32 steps
(torch.profiler): "fp32_step_over_gemm_attention" is our fastest fp32 step over the latter (target <= 1.3),
and the reference's step over it bounds the speed-up any fp32 implementation can reach on this machine.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if os.environ.get("OMP_WAIT_POLICY", "").upper() != "PASSIVE":       # must be set before torch loads
    os.execve(sys.executable, [sys.executable, *sys.argv], {**os.environ, "OMP_WAIT_POLICY": "PASSIVE"})
sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402
import torch  # noqa: E402

import models  # noqa: E402

DISTILBERT = {"model_type": "distilbert"}


def reference(models_: str, steps: int, inputs: Path, venv: Path, precision: str = "fp32") -> dict:
    subprocess.run(["bash", str(REPO / "tests/reference/setup_ref_env.sh"), str(venv)], check=True,
                   capture_output=True)
    p = subprocess.run([str(venv / "bin/python"), str(REPO / "benchmarks/reference_step_time.py"),
                        "--models", models_, "--steps", str(steps), "--save-inputs", str(inputs),
                        "--precision", precision], capture_output=True, text=True, check=True)
    return json.loads(p.stdout)


def batch_for(name: str, x: dict) -> dict:
    t = {k: torch.from_numpy(np.asarray(v)) for k, v in x.items() if np.asarray(v).dtype.kind in "fiub"}
    if name == "r-mvp":
        return {"frames": t["img"], "noise": t["mask_noise"]}
    if name == "r-r3m-vit":
        return {"frames": t["quintet"], "input_ids": t["lang_ids"], "attention_mask": t["lang_mask"]}
    b = {"input_ids": t["lang_ids"], "attention_mask": t["lang_mask"], "noise": t["mask_noise"]}
    if name == "v-gen":
        return {**b, "frames": t["imgs2"], "generate": t["lang_gen_weight"] > 0}
    return {**b, "frames": t["img"] if name == "v-cond" else t["imgs2"]}


def time_ours(name: str, x: dict, steps: int, warmup: int, cached: bool, compiled: bool = False,
              precision: str = "fp32") -> list[float]:
    torch.manual_seed(1)
    model = models.build(models.preset(name, language="random", language_config=dict(DISTILBERT))).train()
    batch = batch_for(name, x)
    if cached:
        with torch.no_grad():
            batch["lang_features"] = model.lm(batch["input_ids"], batch["attention_mask"])
    if compiled:
        models.compile_blocks(model)
        warmup += 1                      # the first step compiles
    out = []
    for i in range(warmup + steps):
        t = time.perf_counter()
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=precision == "bf16"):
            loss = model(batch)["loss"]
        loss.float().backward()
        if i >= warmup:
            out.append(time.perf_counter() - t)
        model.zero_grad(set_to_none=True)
    return out


GEMM_OPS = ("aten::mm", "aten::addmm", "aten::bmm", "aten::baddbmm", "aten::matmul", "aten::linear")
ATTENTION_OPS = ("aten::_scaled_dot_product_flash_attention_for_cpu",
                 "aten::_scaled_dot_product_flash_attention_for_cpu_backward", "aten::_scaled_dot_product_attention_math",
                 "aten::_scaled_dot_product_fused_attention_overrideable")


def bound_seconds(name: str, x: dict) -> tuple[float, float]:
    """Self time of the matrix products, and of them plus the attention kernels, in one cached-language
    fp32 step: the floor any implementation of the same architecture pays, whatever it does to the rest
    (norms, activations, copies). Returns (gemm, gemm + attention)."""
    from torch.profiler import ProfilerActivity, profile

    torch.manual_seed(1)
    model = models.build(models.preset(name, language="random", language_config=dict(DISTILBERT))).train()
    batch = batch_for(name, x)
    if name != "r-mvp":
        with torch.no_grad():
            batch["lang_features"] = model.lm(batch["input_ids"], batch["attention_mask"])
    model(batch)["loss"].backward()
    model.zero_grad(set_to_none=True)
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        model(batch)["loss"].backward()
    ops = prof.key_averages()
    gemm = sum(e.self_cpu_time_total for e in ops if e.key in GEMM_OPS) / 1e6
    attention = sum(e.self_cpu_time_total for e in ops if e.key in ATTENTION_OPS) / 1e6
    return gemm, gemm + attention


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", default="v-cond,v-gen,r-mvp,r-r3m-vit")
    ap.add_argument("--steps", type=int, default=3)
    ap.add_argument("--warmup", type=int, default=1)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--precisions", default="fp32,bf16", help="fp32 and/or bf16 (CPU autocast), both sides")
    ap.add_argument("--ref-venv", type=Path, default=Path(os.environ.get("VOLTRON_REF_VENV", REPO / ".venv-ref")))
    a = ap.parse_args()
    torch.set_num_threads(2)
    names, precisions = a.models.split(","), a.precisions.split(",")
    times = {(n, p): {"reference": [], "ours": [], "ours_cached": [], "ours_compiled": [], "ours_cached_compiled": []}
             for n in names for p in precisions}
    bounds = {n: {"gemm_only": [], "gemm_attention": []} for n in names}
    with tempfile.TemporaryDirectory() as tmp:
        inputs = Path(tmp) / "inputs.npz"
        for _ in range(a.rounds):
            for p in precisions:
                ref = reference(a.models, a.steps, inputs, a.ref_venv, p)
                with np.load(inputs) as f:
                    x = {k: f[k] for k in f.files}
                for n in names:
                    t = times[(n, p)]
                    t["reference"] += ref[n]["steps"]
                    t["ours"] += time_ours(n, x, a.steps, a.warmup, cached=False, precision=p)
                    if n != "r-mvp":
                        t["ours_cached"] += time_ours(n, x, a.steps, a.warmup, cached=True, precision=p)
                    key = "ours_compiled" if n == "r-mvp" else "ours_cached_compiled"
                    t[key] += time_ours(n, x, a.steps, a.warmup, cached=n != "r-mvp", compiled=True, precision=p)
                    if p == "fp32":
                        gemm, both = bound_seconds(n, x)
                        bounds[n]["gemm_only"].append(gemm)
                        bounds[n]["gemm_attention"].append(both)
    result = {"benchmark": "model_step_time", "batch": 8, "resolution": 224, "size": "ViT-S", "precisions": precisions,
              "threads": 2, "omp_wait_policy": os.environ.get("OMP_WAIT_POLICY"),
              "targets": {"fp32_step_over_gemm_attention": 1.3, "speedup_over_reference": 1.0}}
    for n in names:
        bound = {k: round(statistics.median(v), 3) for k, v in bounds[n].items() if v}
        row = {"bound_s": bound}
        for p in precisions:
            med = {k: round(statistics.median(v), 3) for k, v in times[(n, p)].items() if v}
            row[p] = {"median_s": med, "steps_s": {k: [round(s, 3) for s in v] for k, v in times[(n, p)].items() if v},
                      "speedup": {k: round(med["reference"] / med[k], 2) for k in med if k != "reference"}}
        if "fp32" in precisions and bound:
            fast = min(v for k, v in row["fp32"]["median_s"].items() if k != "reference" and k != "ours")
            row["fp32_step_over_gemm_attention"] = round(fast / bound["gemm_attention"], 2)
            # the best any fp32 implementation of this architecture could do on this machine
            row["speedup_bound_gemm_attention"] = round(row["fp32"]["median_s"]["reference"] / bound["gemm_attention"], 2)
        result[n] = row
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
