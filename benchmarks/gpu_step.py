"""Training-step throughput of every model on one device: examples/s, tokens/s, TFLOP/s, MFU, peak memory.

    python benchmarks/gpu_step.py                                   # one GPU: paper sizes, bf16-mixed
    python benchmarks/gpu_step.py --device cpu --size tiny          # the CPU smoke run CI makes
    python benchmarks/gpu_step.py --reference .venv-ref             # and the authors' models beside ours

A step is what training does: forward, backward and an AdamW step, under bf16 autocast (`--precision
bf16-mixed`, the paper recipes') with TF32 for what stays fp32, the transformer blocks compiled
(`--compile`, on by default on a GPU) and SDPA choosing its kernels. Batches are synthetic and made on
the device: frames of the model's resolution and count (1, 2 or a quintet), 20-token captions, and the
frozen LM's features as training reads them from the cache (`pipeline embed`), so no LM is loaded and
nothing is read from disk or the network. FLOPs are counted once per model (train/throughput.py), the
peak is Lightning's table for the device; there is none for a CPU, so no MFU there.

`--batch` is the per-device batch (the paper's: 1024 over 8 GPUs = 128); a model that runs out of
memory is retried at half the batch, and the batch that ran is reported. `--profile` adds each model's top CUDA kernels by time.

`--reference VENV` times the authors' code (voltron-robotics==1.1.0 in VENV, as
tests/reference/setup_ref_env.sh makes it) for the five presets it has, at the paper size, the batch
ours ran, the same precision and an AdamW step, through benchmarks/reference_step_time.py: its models
run their frozen DistilBERT every step (they have no feature cache) on real tokenised captions, and
its FLOPs are counted the same way. Each such row gains "reference" and "over_reference" (our
examples/s over its). A reference that fails is an "error" in its rows, not a failed run. Prints one
JSON object.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import torch  # noqa: E402
from lightning.fabric.utilities.throughput import get_available_flops  # noqa: E402

import models  # noqa: E402
from models.config import PRESETS  # noqa: E402
from train.needs import data_needs  # noqa: E402
from train.optim import make_optimizer  # noqa: E402
from train.throughput import step_flops, tokens  # noqa: E402

CAPTION = 20
FRAMES = {"single": 1, "pair": 2, "quintet": 5}
LM_DIM = 768                       # DistilBERT, the paper recipes' LM
REFERENCE_MODELS = ("v-cond", "v-dual", "v-gen", "r-mvp", "r-r3m-vit")        # the presets voltron-robotics has
DISTILBERT = {"model_type": "distilbert"}


def build(name: str, size: str, resolution: int) -> torch.nn.Module:
    kw = {"size": "tiny", "resolution": resolution} if size == "tiny" else {}
    return models.build(models.preset(name, language="random", language_config=dict(DISTILBERT), **kw))


def synthetic_batch(net, batch: int, device: torch.device, seed: int = 0) -> dict:
    """What the data module would give this model (train/data.py), drawn on `device`."""
    cfg = net.cfg
    lm = getattr(net, "lm", None)
    needs = data_needs(cfg, lm.dim if lm is not None else None)
    g = torch.Generator(device).manual_seed(seed)
    res, t = cfg.resolution, FRAMES[needs.kind]
    out = {"frames": torch.rand(batch, t, 3, res, res, device=device, generator=g)}
    if needs.normalize == "none":
        out["frames"] = out["frames"] * 255
    if needs.n_patches:
        out["noise"] = torch.rand(batch, needs.n_patches, device=device, generator=g)
    if needs.captions:
        out["input_ids"] = torch.randint(1000, 30000, (batch, CAPTION), device=device, generator=g)
        out["attention_mask"] = torch.ones(batch, CAPTION, dtype=torch.long, device=device)
    if needs.features:
        out["lang_features"] = torch.randn(batch, CAPTION, needs.language_dim or LM_DIM, device=device, generator=g)
    if needs.alpha > 0:
        out["generate"] = torch.rand(batch, device=device, generator=g) < needs.alpha
    return out


@contextlib.contextmanager
def cpu_attention_counted():
    """PyTorch's FLOP counter has formulas for the CUDA attention kernels but none for the CPU one SDPA
    runs on a CPU, so a CPU count would leave attention out: lend it the CUDA kernels' formulas while
    counting (a FlopCounterMode made inside this block sees them). Like the CUDA count, it includes the
    backward's recomputation of the scores (one QK^T matmul more than explicit attention)."""
    from torch.utils import flop_counter as fc
    aten = torch.ops.aten
    lent = {aten._scaled_dot_product_flash_attention_for_cpu: aten._scaled_dot_product_flash_attention,
            aten._scaled_dot_product_flash_attention_for_cpu_backward: aten._scaled_dot_product_flash_attention_backward}
    added = [op for op in lent if op not in fc.flop_registry]
    fc.flop_registry.update({op: fc.flop_registry[lent[op]] for op in added})
    try:
        yield
    finally:
        for op in added:
            fc.flop_registry.pop(op, None)


def peak_memory_gb(device: torch.device) -> float:
    if device.type == "cuda":
        return torch.cuda.max_memory_allocated(device) / 2**30
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20          # KiB on Linux: the process's


def sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def time_steps(net, batch: dict, device: torch.device, precision: str, warmup: int, steps: int,
               profile: bool = False) -> tuple[list[float], list | None]:
    opt = make_optimizer([p for p in net.parameters() if p.requires_grad], "adamw", 1e-4, (0.9, 0.95))
    autocast = (torch.autocast(device.type, dtype=torch.bfloat16) if precision == "bf16-mixed"
                else contextlib.nullcontext())
    g = torch.Generator().manual_seed(0)

    def step():
        with autocast:
            loss = net(batch, generator=g)["loss"]
        loss.backward()
        opt.step()
        opt.zero_grad(set_to_none=True)

    for _ in range(warmup):
        step()
    sync(device)
    times = []
    for _ in range(steps):
        t0 = time.perf_counter()
        step()
        sync(device)
        times.append(time.perf_counter() - t0)
    kernels = None
    if profile and device.type == "cuda":
        from torch.profiler import ProfilerActivity, profile as torch_profile
        with torch_profile(activities=[ProfilerActivity.CUDA]) as prof:
            step()
            sync(device)
        rows = sorted(prof.key_averages(), key=lambda e: e.self_device_time_total, reverse=True)[:10]
        total = sum(e.self_device_time_total for e in prof.key_averages()) or 1
        kernels = [{"kernel": e.key[:90], "share": round(e.self_device_time_total / total, 3)} for e in rows]
    return times, kernels


def run_model(name: str, a, device: torch.device) -> dict:
    batch_size = a.batch
    while True:
        try:
            torch.manual_seed(0)
            net = build(name, a.size, a.resolution).to(device).train()
            if a.compile:
                models.compile_blocks(net)
            batch = synthetic_batch(net, batch_size, device)
            with cpu_attention_counted():
                flops = step_flops(net, batch)
            if device.type == "cuda":
                torch.cuda.reset_peak_memory_stats(device)
            times, kernels = time_steps(net, batch, device, a.precision, a.warmup, a.steps, a.profile)
            break
        except torch.OutOfMemoryError:
            del net
            torch.cuda.empty_cache()
            if batch_size == 1:
                return {"error": "out of memory at batch 1"}
            batch_size //= 2
    sec = statistics.median(times)
    dtype = torch.bfloat16 if a.precision == "bf16-mixed" else torch.float32
    peak = get_available_flops(device, dtype)
    row = {"batch": batch_size, "resolution": net.cfg.resolution, "size": net.cfg.size, "step_s": round(sec, 5),
           "examples_per_s": round(batch_size / sec, 2), "tokens_per_s": round(tokens(batch, net.cfg.patch) / sec, 1),
           "tflops_per_s": round(flops / sec / 1e12, 4), "gflop_per_example": round(flops / batch_size / 1e9, 3),
           "mfu": None if peak is None else round(flops / sec / peak, 4), "peak_memory_gb": round(peak_memory_gb(device), 3)}
    if kernels is not None:
        row["top_kernels"] = kernels
    return row


def reference_vocab() -> str | None:
    """BERT's uncased vocabulary (the packaged LM's), from which the reference's DistilBERT is built."""
    try:
        from pipeline.language_files import bundled_dir
        return str(bundled_dir() / "vocab.txt")
    except ImportError:
        return None


def reference_rows(venv: Path, rows: dict, a, device: torch.device, peak: float | None) -> dict:
    """The authors' models at the batch each of ours ran (one reference process per batch size)."""
    groups: dict[int, list[str]] = {}
    for name, row in rows.items():
        if name in REFERENCE_MODELS and "batch" in row:
            groups.setdefault(row["batch"], []).append(name)
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        lm = ["--lm-dir", str(a.reference_lm)] if a.reference_lm else ["--lm-dir", f"{tmp}/lm", "--vocab", str(reference_vocab())]
        for batch, names in groups.items():
            cmd = [str(venv / "bin/python"), str(REPO / "benchmarks/reference_step_time.py"), "--device", str(device),
                   "--models", ",".join(names), "--batch", str(batch), "--steps", str(a.steps), "--warmup", str(a.warmup),
                   "--precision", "bf16" if a.precision == "bf16-mixed" else "fp32", "--adamw", "--count-flops",
                   "--threads", str(torch.get_num_threads()), *lm]
            p = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "OMP_WAIT_POLICY": "PASSIVE"})
            if p.returncode != 0:
                last = (p.stderr.strip().splitlines() or [f"exit status {p.returncode}"])[-1]
                out.update({n: {"error": f"reference: {last[:300]}"} for n in names})
                continue
            for name, r in json.loads(p.stdout).items():
                sec = r["median_s"]
                out[name] = {"step_s": sec, "examples_per_s": round(batch / sec, 2),
                             "tflops_per_s": round(r["flops"] / sec / 1e12, 4),
                             "gflop_per_example": round(r["flops"] / batch / 1e9, 3),
                             "mfu": None if peak is None else round(r["flops"] / sec / peak, 4),
                             "peak_memory_gb": r.get("peak_memory_gb")}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--device", default="cuda", help="cuda, cuda:N or cpu (default: cuda)")
    ap.add_argument("--size", choices=["paper", "tiny"], default="paper",
                    help="paper: each preset's own size (ViT-S, ViT-B for v-cond-base, ResNet-50); tiny: the CI size")
    ap.add_argument("--models", default=",".join(PRESETS), help="comma-separated presets (default: all nine)")
    ap.add_argument("--batch", type=int, default=None, help="per-device batch (default: 128 on a GPU, 4 on a CPU)")
    ap.add_argument("--resolution", type=int, default=64, help="image side for --size tiny (default 64)")
    ap.add_argument("--precision", choices=["bf16-mixed", "32"], default="bf16-mixed", help="autocast or fp32")
    ap.add_argument("--compile", action=argparse.BooleanOptionalAction, default=None,
                    help="compile the transformer blocks (default: on a GPU)")
    ap.add_argument("--warmup", type=int, default=None, help="untimed steps first (default: 5 on a GPU, 1 on a CPU)")
    ap.add_argument("--steps", type=int, default=None, help="timed steps (default: 20 on a GPU, 2 on a CPU)")
    ap.add_argument("--profile", action="store_true", help="add each model's top CUDA kernels")
    ap.add_argument("--reference", type=Path, help="a venv with voltron-robotics==1.1.0: time its models too")
    ap.add_argument("--reference-lm", type=Path,
                    help="a saved DistilBERT folder for the reference (default: built from the packaged vocabulary)")
    a = ap.parse_args(argv)
    names = [n for n in a.models.split(",") if n]
    unknown = [n for n in names if n not in PRESETS]
    if unknown:
        print(f"error: --models {','.join(unknown)}: not a preset ({', '.join(PRESETS)})", file=sys.stderr)
        return 2
    try:
        device = torch.device(a.device)
    except RuntimeError as e:
        print(f"error: --device {a.device}: {e}", file=sys.stderr)
        return 2
    if device.type == "cuda" and not torch.cuda.is_available():
        print(f"error: --device {a.device}: no CUDA device here (use --device cpu --size tiny)", file=sys.stderr)
        return 2
    if a.reference is not None:
        if not (a.reference / "bin/python").is_file():
            print(f"error: --reference {a.reference}: no bin/python there (make it with "
                  f"bash tests/reference/setup_ref_env.sh {a.reference})", file=sys.stderr)
            return 2
        if a.size != "paper":
            print(f"error: --reference {a.reference}: the reference has only the paper size (use --size paper)",
                  file=sys.stderr)
            return 2
        if a.reference_lm is None and reference_vocab() is None:
            print(f"error: --reference {a.reference}: no packaged vocabulary here to build its DistilBERT "
                  f"(pass --reference-lm DIR)", file=sys.stderr)
            return 2
    gpu = device.type == "cuda"
    a.batch = a.batch or (128 if gpu else 4)
    a.compile = gpu if a.compile is None else a.compile
    a.warmup = a.warmup if a.warmup is not None else (5 if gpu else 1)
    a.steps = a.steps or (20 if gpu else 2)
    if gpu:
        torch.set_float32_matmul_precision("high")
    out = {"device": torch.cuda.get_device_name(device) if gpu else "cpu", "precision": a.precision,
           "compile": a.compile, "torch": torch.__version__, "models": {}}
    for name in names:
        row = run_model(name, a, device)
        out["models"][name] = row
        print(f"{name}: {json.dumps(row)}", file=sys.stderr, flush=True)
    if a.reference is not None:
        peak = get_available_flops(device, torch.bfloat16 if a.precision == "bf16-mixed" else torch.float32)
        for name, ref in reference_rows(a.reference, out["models"], a, device, peak).items():
            row = out["models"][name]
            row["reference"] = ref
            if "examples_per_s" in ref:
                row["over_reference"] = round(row["examples_per_s"] / ref["examples_per_s"], 3)
            print(f"{name} reference: {json.dumps(ref)}", file=sys.stderr, flush=True)
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
