"""A few optimiser steps of the authors' models, from the checkpoints and inputs `make_reference.py` wrote.

Runs INSIDE the reference venv, after make_reference.py::

    .venv-ref/bin/python tests/reference/train_reference.py OUT_DIR [--steps 3]

For v-cond, v-dual, v-gen and r-mvp: rebuild the class from `OUT_DIR/cache/<id>/<id>-config.json`, load
`<id>.pt` (strict), switch to `train()`, take the optimiser the class builds itself (`configure_optimizer`:
AdamW over two groups, decay on every >= 2-D tensor not named `*.bias`, lr = base_lr x effective_bsz / 256;
voltron/models/core/vcond.py, vdual.py, vgen.py and reproductions/vmvp.py), and run `--steps` steps of
`loss.backward(); opt.step()` at that constant lr (the schedule, `get_lr_update`, is never called). Each
step's masking draw is replaced by a recorded noise (`replay_rand`), so another implementation can use the
same masks. The batch is the one in `io-<id>.npz` (V-Gen: its gated case).

Writes `OUT_DIR/train-<id>.npz`: `noise` f32 [steps, B, 196]; `loss` f32 [steps] (and `loss_zero`,
`loss_k` for V-Dual / V-Gen, `loss_recon`, `loss_lm` for V-Gen), each computed before that step's update;
AdamW's `lr`, `betas` [2], `eps`, `weight_decay` [2] (per group: decayed, not decayed), and the parameter
names each group holds (`decay_names`, `no_decay_names`); `param:<key>` f32 = every non-`lm.*` state_dict
entry after the last step, under the reference's key names.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import refshim  # noqa: E402,F401  (before voltron / torchvision)

import numpy as np  # noqa: E402
import torch  # noqa: E402

from make_reference import B, N_PATCHES, f32, replay_rand  # noqa: E402
from voltron.models import VMVP, VCond, VDual, VGen  # noqa: E402

CLASSES = {"v-cond": VCond, "v-dual": VDual, "v-gen": VGen, "r-mvp": VMVP}
NOISE_SEED = 100       # step s draws torch.manual_seed(NOISE_SEED + s); torch.rand(B, N)


def step_inputs(name: str, d: dict) -> tuple:
    t = {k: torch.from_numpy(v) for k, v in d.items() if v.dtype.kind != "U"}
    if name == "r-mvp":
        return (t["images"],)
    if name == "v-gen":
        return (t["images"], t["lang_con_ids"], t["lang_con_mask"], t["lang_gen_ids"], t["lang_gen_mask"],
                t["lang_gen_weight"])
    return t["images"], t["lang_ids"], t["lang_mask"]


def terms(name: str, out) -> dict[str, torch.Tensor]:
    if name == "v-dual":
        return {"loss": out[0], "loss_zero": out[1][0], "loss_k": out[1][1]}
    if name == "v-gen":
        return {"loss": out[0], "loss_recon": out[1], "loss_lm": out[2], "loss_zero": out[3][0], "loss_k": out[3][1]}
    return {"loss": out[0]}


def train(out_dir: Path, name: str, steps: int) -> dict:
    folder = out_dir / "cache" / name
    kwargs = json.loads((folder / f"{name}-config.json").read_text())
    model = CLASSES[name](**kwargs)
    state, _ = torch.load(folder / f"{name}.pt", map_location="cpu", weights_only=True)
    model.load_state_dict(state, strict=True)
    model.train()
    opt, _ = model.configure_optimizer()
    names = {id(p): n for n, p in model.named_parameters()}
    groups = [np.array([names[id(p)] for p in g["params"]]) for g in opt.param_groups]

    with np.load(out_dir / f"io-{name}.npz") as f:
        inputs = step_inputs(name, {k: f[k] for k in f.files})
    record: dict[str, list] = {}
    noises = []
    for s in range(steps):
        torch.manual_seed(NOISE_SEED + s)
        noise = torch.rand(B, N_PATCHES)
        noises.append(noise)
        with replay_rand(noise) as calls:
            out = model(*inputs)
        assert len(calls) == 1, f"{name}: the forward drew torch.rand {len(calls)} times"
        for k, v in terms(name, out).items():
            record.setdefault(k, []).append(v.detach())
        opt.zero_grad(set_to_none=True)
        out[0].backward()
        opt.step()

    arrays = {k: f32(torch.stack(v)) for k, v in record.items()}
    g = opt.param_groups[0]
    arrays.update(noise=f32(torch.stack(noises)), lr=np.float64(g["lr"]), betas=np.array(g["betas"], np.float64),
                  eps=np.float64(g["eps"]), weight_decay=np.array([x["weight_decay"] for x in opt.param_groups]),
                  decay_names=groups[0], no_decay_names=groups[1])
    arrays.update({f"param:{k}": f32(v) for k, v in model.state_dict().items() if not k.startswith("lm.")})
    np.savez(out_dir / f"train-{name}.npz", **arrays)
    return {k: v.tolist() for k, v in arrays.items() if k.startswith("loss")}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out_dir", type=Path, help="make_reference.py's OUT_DIR")
    ap.add_argument("--steps", type=int, default=3)
    ap.add_argument("--models", default=",".join(CLASSES))
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    summary = {}
    for name in args.models.split(","):
        t0 = time.time()
        summary[name] = train(args.out_dir.resolve(), name, args.steps)
        summary[name]["seconds"] = round(time.time() - t0, 2)
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
