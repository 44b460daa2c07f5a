"""Forward+backward step time of the authors' reference models (voltron-robotics==1.1.0) on this CPU.

Runs INSIDE the reference venv (tests/reference/setup_ref_env.sh), with libgomp told not to spin::

    OMP_WAIT_POLICY=PASSIVE .venv-ref/bin/python benchmarks/reference_step_time.py \\
        [--models v-cond,v-gen,r-mvp,r-r3m-vit] [--steps 3] [--warmup 1] [--save-inputs inputs.npz] [--out times.json]
        [--device cuda --precision bf16 --adamw --count-flops]      # what benchmarks/gpu_step.py --reference runs

What is timed: ``torch.manual_seed(mask_seed)`` (outside the clock), then ``loss = model(...)[0]; loss.backward()``
(inside the clock), then ``zero_grad(set_to_none=True)`` (outside). Models in ``train()`` mode (the frozen
DistilBERT is forced to eval by the reference itself), fp32 (``--precision bf16``: the forward under bf16 autocast
on ``--device``), ``torch.set_num_threads(--threads)`` (2), no optimizer step (``--adamw``: an AdamW step, lr 1e-4,
betas (0.9, 0.95), inside the clock, as benchmarks/gpu_step.py times ours). On CUDA the clock waits for the device.
``--count-flops`` adds the FLOPs of one forward + backward (``torch.utils.flop_counter``, the count
train/throughput.py makes of ours) and, on CUDA, the peak memory allocated. ViT-S at full depth by default: encoder 12 x 384 / 6 heads, decoder 6 x 192 / 6 heads (R3M: 12 x 384,
5 frames per example); random init after ``torch.manual_seed(1)``; language model = a local DistilBERT folder
(real shapes and uncased vocab, random weights; built at --lm-dir if missing, from --vocab).

Inputs (``--seed`` S, default 0; ``torch.manual_seed(S)`` then, in this order):
  img        f32 [B,3,224,224]     randn            V-Cond, R-MVP
  imgs2      f32 [B,2,3,224,224]   randn            V-Dual, V-Gen (frame 0, frame K)
  quintet    f32 [B,5,3,224,224]   rand * 255       R-R3M (0-255 pixels, as the reference expects)
  captions   <U [B] (fixed list), lang_ids / lang_mask int64 [B,20] (tokenizer, max_length 20, padded)
  lang_con_ids/_mask, lang_gen_ids/_mask int64 [B,20], lang_gen_weight f32 [B]: V-Gen alpha-gating, even
             examples generate (weight 1, conditioning = [CLS] only), odd examples condition (weight 0,
             generation target = [CLS] only)
  mask_seed  int64 = S + 1, set before EVERY step, so every step of every masked model draws the same
  mask_noise f32 [B,196] = ``torch.manual_seed(S+1); torch.rand(B,196)`` -- the only random draw of the
             V-Cond/V-Dual/V-Gen/R-MVP forward (the masking noise; checked in tests/reference/make_reference.py).
             R-R3M draws ``torch.randperm(B)`` negatives instead (also from that seed).
``--save-inputs PATH`` writes all of these to one npz so another implementation can be timed on identical data.

Prints JSON ``{model_id: {"median_s": float, "steps": [s, ...], "warmup_s": [...], "gemm_gflops": [before, after],
"params": int, ...}}``. ``gemm_gflops`` is an fp32 1024x1024 GEMM calibration (same thread count) run before and after each model:
this VM's second vCPU is often contended, and a low number there explains a slow step.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "reference"))

if os.environ.get("OMP_WAIT_POLICY", "").upper() != "PASSIVE":
    print(
        "WARNING: OMP_WAIT_POLICY=PASSIVE is not set; libgomp's spin-waiting makes 2-thread steps on this VM "
        "3-7x slower and bimodal. Re-run as: OMP_WAIT_POLICY=PASSIVE python benchmarks/reference_step_time.py ...",
        file=sys.stderr,
    )

import refshim  # noqa: E402,F401  (before voltron / torchvision)
import refmodels as rm  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402

CAPTIONS = [
    "Opening a drawer",
    "Putting a white remote into a cardboard box",
    "Pushing something from left to right",
    "Closing a jar",
    "Picking a pen up",
    "Moving a cup closer to a plate",
    "Turning the camera left while filming a bottle",
    "Tearing a sheet of paper into two pieces",
]
ALL_MODELS = ("v-cond", "v-dual", "v-gen", "r-mvp", "r-r3m-vit")
DEFAULT_MODELS = "v-cond,v-gen,r-mvp,r-r3m-vit"


def gemm_gflops(n: int = 1024, reps: int = 8) -> float:
    a, b = torch.randn(n, n), torch.randn(n, n)
    a @ b
    t = time.perf_counter()
    for _ in range(reps):
        a @ b
    return round(2 * n**3 * reps / (time.perf_counter() - t) / 1e9, 1)


def ensure_lm(lm_dir: Path, vocab: str | None) -> Path:
    need = ("config.json", "model.safetensors", "tokenizer.json")
    if all((lm_dir / f).is_file() for f in need):
        return lm_dir
    if not vocab or not Path(vocab).is_file():
        sys.exit(f"no DistilBERT folder at {lm_dir} and no --vocab to build one from")
    return rm.build_local_distilbert(lm_dir, vocab, seed=0)


def make_inputs(batch: int, seed: int, lm_dir: Path) -> dict:
    import transformers

    tok = transformers.AutoTokenizer.from_pretrained(str(lm_dir))
    captions = [CAPTIONS[i % len(CAPTIONS)] for i in range(batch)]
    t = tok(captions, return_tensors="pt", max_length=rm.MAX_LANG_LEN, padding="max_length", truncation=True)
    ids, mask = t["input_ids"].to(torch.int64), t["attention_mask"].to(torch.int64)
    null_ids = torch.zeros_like(ids)
    null_mask = torch.zeros_like(mask)
    null_ids[:, 0], null_mask[:, 0] = tok.cls_token_id, 1
    gen = (torch.arange(batch) % 2 == 0)
    g = gen[:, None]

    torch.manual_seed(seed)
    inputs = dict(
        img=torch.randn(batch, 3, 224, 224),
        imgs2=torch.randn(batch, 2, 3, 224, 224),
        quintet=torch.rand(batch, 5, 3, 224, 224) * 255.0,
        lang_ids=ids,
        lang_mask=mask,
        lang_con_ids=torch.where(g, null_ids, ids),
        lang_con_mask=torch.where(g, null_mask, mask),
        lang_gen_ids=torch.where(g, ids, null_ids),
        lang_gen_mask=torch.where(g, mask, null_mask),
        lang_gen_weight=gen.to(torch.float32),
    )
    mask_seed = seed + 1
    torch.manual_seed(mask_seed)
    inputs["mask_noise"] = torch.rand(batch, 196)
    inputs["mask_seed"] = torch.tensor(mask_seed, dtype=torch.int64)
    inputs["seed"] = torch.tensor(seed, dtype=torch.int64)
    inputs["captions"] = captions
    return inputs


def build(model_id: str, lm_dir: Path, hf_cache: Path, depth: int, dec_depth: int):
    from voltron.models import VMVP, VR3M, VCond, VDual, VGen

    if model_id == "v-cond":
        return rm.construct(VCond, rm.vcond_kwargs(lm_dir, hf_cache, depth, dec_depth))
    if model_id == "v-dual":
        return rm.construct(VDual, rm.vdual_kwargs(lm_dir, hf_cache, depth, dec_depth))
    if model_id == "v-gen":
        return rm.construct(VGen, rm.vgen_kwargs(lm_dir, hf_cache, depth, dec_depth))
    if model_id == "r-mvp":
        return rm.construct(VMVP, rm.vmvp_kwargs(depth, dec_depth))
    if model_id == "r-r3m-vit":
        return rm.construct(VR3M, rm.vr3m_kwargs(lm_dir, hf_cache, depth))
    raise ValueError(model_id)


def forward_fn(model_id: str, model, x: dict):
    if model_id == "v-cond":
        return lambda: model(x["img"], x["lang_ids"], x["lang_mask"])[0]
    if model_id == "v-dual":
        return lambda: model(x["imgs2"], x["lang_ids"], x["lang_mask"])[0]
    if model_id == "v-gen":
        return lambda: model(
            x["imgs2"], x["lang_con_ids"], x["lang_con_mask"], x["lang_gen_ids"], x["lang_gen_mask"],
            x["lang_gen_weight"],
        )[0]
    if model_id == "r-mvp":
        return lambda: model(x["img"])[0]
    if model_id == "r-r3m-vit":
        return lambda: model(x["quintet"], x["lang_ids"], x["lang_mask"])[0]
    raise ValueError(model_id)


def count_flops(model_id: str, model, x: dict) -> int:
    """FLOPs of one forward + backward (gradients cleared after)."""
    from torch.utils.flop_counter import FlopCounterMode

    torch.manual_seed(int(x["mask_seed"]))
    with FlopCounterMode(display=False) as counter:          # its attention is explicit matmuls: all counted
        forward_fn(model_id, model, x)().float().backward()
    model.zero_grad(set_to_none=True)
    return int(counter.get_total_flops())


def time_model(model_id: str, model, x: dict, steps: int, warmup: int, precision: str = "fp32",
               adamw: bool = False) -> dict:
    model.train()
    inner = forward_fn(model_id, model, x)
    device = x["img"].device
    opt = (torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=1e-4, betas=(0.9, 0.95),
                             eps=1e-8) if adamw else None)

    def fwd():
        with torch.autocast(device.type, dtype=torch.bfloat16, enabled=precision == "bf16"):
            return inner().float()

    def sync():
        if device.type == "cuda":
            torch.cuda.synchronize(device)
    mask_seed = int(x["mask_seed"])
    times, losses = [], []
    for _ in range(warmup + steps):
        torch.manual_seed(mask_seed)
        sync()
        t = time.perf_counter()
        loss = fwd()
        loss.backward()
        if opt is not None:
            opt.step()
        sync()
        times.append(time.perf_counter() - t)
        losses.append(float(loss.detach()))
        model.zero_grad(set_to_none=True)
    run = times[warmup:]
    return {
        "median_s": round(statistics.median(run), 4) if run else None,
        "steps": [round(s, 4) for s in run],
        "warmup_s": [round(s, 4) for s in times[:warmup]],
        "loss": losses[-1],
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--models", default=DEFAULT_MODELS, help=f"comma list from {','.join(ALL_MODELS)}")
    ap.add_argument("--steps", type=int, default=3, help="timed steps per model (after --warmup)")
    ap.add_argument("--warmup", type=int, default=1)
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--depth", type=int, default=12, help="encoder blocks")
    ap.add_argument("--decoder-depth", type=int, default=6)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--precision", choices=["fp32", "bf16"], default="fp32",
                    help="bf16: the forward under bf16 autocast on --device (backward follows it)")
    ap.add_argument("--device", default="cpu", help="cpu, cuda or cuda:N")
    ap.add_argument("--adamw", action="store_true", help="time an AdamW step with forward and backward")
    ap.add_argument("--count-flops", action="store_true", help="add one step's FLOPs (and CUDA peak memory)")
    ap.add_argument("--lm-dir", type=Path, default=Path("/tmp/voltron-ref-distilbert"),
                    help="local DistilBERT folder (built here from --vocab if missing)")
    ap.add_argument("--vocab", default=rm.default_vocab(), help="uncased BERT vocab.txt, to build --lm-dir")
    ap.add_argument("--save-inputs", type=Path, help="write the generated inputs to this npz")
    ap.add_argument("--out", type=Path, help="also write the JSON here")
    args = ap.parse_args(argv)
    models = [m.strip() for m in args.models.split(",") if m.strip()]
    bad = [m for m in models if m not in ALL_MODELS]
    if bad:
        ap.error(f"unknown models {bad}")

    torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    if device.type == "cuda":
        torch.set_float32_matmul_precision("high")                    # TF32, as benchmarks/gpu_step.py
    lm_dir = ensure_lm(args.lm_dir.resolve(), args.vocab)
    x = make_inputs(args.batch, args.seed, lm_dir)
    if args.save_inputs:
        args.save_inputs.parent.mkdir(parents=True, exist_ok=True)
        np.savez(
            args.save_inputs,
            **{k: (np.array(v) if k == "captions" else v.numpy()) for k, v in x.items()},
        )
        print(f"inputs saved to {args.save_inputs}", file=sys.stderr)

    x = {k: v.to(device) if torch.is_tensor(v) else v for k, v in x.items()}
    print(
        json.dumps({"torch": torch.__version__, "device": str(device), "threads": torch.get_num_threads(), "batch": args.batch,
                    "depth": args.depth, "decoder_depth": args.decoder_depth,
                    "OMP_WAIT_POLICY": os.environ.get("OMP_WAIT_POLICY")}),
        file=sys.stderr,
    )
    results = {}
    for model_id in models:
        model = build(model_id, lm_dir, args.lm_dir.parent / "hf-cache", args.depth, args.decoder_depth).to(device)
        n_params = sum(p.numel() for n, p in model.named_parameters() if not n.startswith("lm."))
        flops = count_flops(model_id, model, x) if args.count_flops else None
        if device.type == "cuda":
            torch.cuda.reset_peak_memory_stats(device)
        before = gemm_gflops() if device.type == "cpu" else None
        r = time_model(model_id, model, x, args.steps, args.warmup, args.precision, args.adamw)
        if device.type == "cpu":
            r["gemm_gflops"] = [before, gemm_gflops()]
        r["params"] = n_params
        if flops is not None:
            r["flops"] = flops
            if device.type == "cuda":
                r["peak_memory_gb"] = round(torch.cuda.max_memory_allocated(device) / 2**30, 3)
        results[model_id] = r
        print(f"{model_id}: {r}", file=sys.stderr, flush=True)
        del model
    text = json.dumps(results, indent=2)
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
