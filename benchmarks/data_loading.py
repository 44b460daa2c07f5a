"""Data-loading throughput: frames/s delivered as normalised tensors, per worker process, from the shards
by random access, next to loaders that read one JPEG file per frame from a folder (the reference's
layout, `<vid>/<vid>_idx=<i>.jpg`), then end-to-end training throughput of the `sample` recipes.

    python benchmarks/data_loading.py [--examples 600] [--repeats 5] [--manifests manifests --shards shards]

Needs the outputs of `./dev repro` (manifests/, shards/). One process, one thread, examples in the
epoch's order, interleaved repeats, medians. The per-file loaders: `reference` decodes with PIL and
resizes/normalises tensors as the reference's dataset does; `per_file_cv2` uses our decoder and
transform, so the difference to it is the storage alone. Prints one JSON object.
"""
from __future__ import annotations

import argparse
import json
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402
import torch  # noqa: E402
import torch.nn.functional as F  # noqa: E402
from PIL import Image  # noqa: E402

from pipeline.reader import EpochIndex, FrameStore  # noqa: E402
from train.data import EpochDataset, Transform, decode_jpeg  # noqa: E402

MEAN = torch.tensor([0.485, 0.456, 0.406]).view(3, 1, 1)
STD = torch.tensor([0.229, 0.224, 0.225]).view(3, 1, 1)


def export_folder(manifests: Path, shards: Path, index: EpochIndex, n: int, out: Path) -> list[Path]:
    """Write the frames of the first n single examples as one JPEG file each (same bytes)."""
    paths = []
    with FrameStore(manifests, shards) as store:
        for k in range(n):
            ex = index.example("single", k)
            p = out / ex.id / f"{ex.id}_idx={ex.frames[0]}.jpg"
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_bytes(store.frame(ex.id, ex.frames[0]))
            paths.append(p)
    return paths


def reference_loader(paths: list[Path], resolution: int):
    for p in paths:
        x = torch.from_numpy(np.asarray(Image.open(p).convert("RGB"))).permute(2, 0, 1).float()[None]
        x = F.interpolate(x, size=(resolution, resolution), mode="bilinear", antialias=True)[0]
        yield (x / 255.0 - MEAN) / STD


def per_file_cv2(paths: list[Path], resolution: int):
    t = Transform(resolution)
    for p in paths:
        yield t(decode_jpeg(p.read_bytes(), str(p)))


def shards_loader(ds: EpochDataset, n: int):
    for k in range(n):
        yield ds[k]["frames"]


def rate(make, n: int) -> float:
    t = time.perf_counter()
    count = sum(1 for _ in make())
    assert count == n
    return n / (time.perf_counter() - t)


def training_throughput(config: str, batches: int) -> float:
    """Median examples/s over `batches` steps of the sample recipe (after the first)."""
    import lightning as L

    from train.cli import DEFAULTS, PretrainCLI, with_bases
    from train.datamodule import PretrainData
    from train.module import PretrainModule

    class Rate(L.Callback):
        def __init__(self):
            self.t, self.rates = None, []

        def on_train_batch_end(self, trainer, module, outputs, batch, idx):
            now = time.perf_counter()
            if self.t is not None:
                self.rates.append(batch["frames"].shape[0] / (now - self.t))
            self.t = now

    rec = Rate()
    with tempfile.TemporaryDirectory() as tmp:
        PretrainCLI(PretrainModule, PretrainData, run=True, args=with_bases([
            "fit", "--config", config, "--trainer.max_epochs", "1", "--trainer.limit_train_batches", str(batches),
            "--trainer.limit_val_batches", "0", "--trainer.logger", "false", "--trainer.callbacks", "[]",
            "--trainer.enable_checkpointing", "false", "--trainer.enable_progress_bar", "false",
            "--trainer.default_root_dir", tmp]),
            trainer_defaults={**DEFAULTS, "deterministic": False, "callbacks": [rec]})
    return statistics.median(rec.rates)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--manifests", type=Path, default=REPO / "manifests")
    ap.add_argument("--shards", type=Path, default=REPO / "shards")
    ap.add_argument("--examples", type=int, default=600)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--train-batches", type=int, default=12)
    a = ap.parse_args()
    torch.set_num_threads(1)
    index = EpochIndex(a.manifests, 0)
    n = min(a.examples, index.count("single"))
    ds = EpochDataset(a.manifests, a.shards, 0, "single", Transform(224), language=False)
    work = Path(tempfile.mkdtemp())
    try:
        paths = export_folder(a.manifests, a.shards, index, n, work)
        runs = {"shards": [], "reference": [], "per_file_cv2": []}
        for _ in range(a.repeats):
            runs["shards"].append(rate(lambda: shards_loader(ds, n), n))
            runs["reference"].append(rate(lambda: reference_loader(paths, 224), n))
            runs["per_file_cv2"].append(rate(lambda: per_file_cv2(paths, 224), n))
    finally:
        shutil.rmtree(work)
    med = {k: round(statistics.median(v), 1) for k, v in runs.items()}
    torch.set_num_threads(2)
    train = {name: round(training_throughput(str(REPO / "train" / "configs" / f"{name}.yaml"), a.train_batches), 1)
             for name in ("v-cond", "v-gen")}
    print(json.dumps({
        "benchmark": "data_loading", "frames": n, "repeats": a.repeats, "resolution": 224,
        "frames_per_s_per_worker": med,
        "ratio_shards_over_reference_loader": round(med["shards"] / med["reference"], 2),
        "ratio_shards_over_per_file_cv2": round(med["shards"] / med["per_file_cv2"], 2),
        "target_ratio": 2.0,
        "vitS_vcond_step_needs_frames_per_s": "8 frames per ~1 s step at batch 8 (benchmarks/model_step_time.py)",
        "sample_recipe_training_examples_per_s": train,
        "runs": {k: [round(x, 1) for x in v] for k, v in runs.items()},
    }, indent=1))


if __name__ == "__main__":
    main()
