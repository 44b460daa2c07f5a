"""Embed: run the frozen language model once over every caption, so pretraining never runs it.

Writes `manifests/language/features.safetensors` -- `features` fp16 [U, L, D] (last hidden states of
the frozen LM for each distinct caption, padded to L), `input_ids` int32 [U, L], `attention_mask`
int8 [U, L] -- and `manifests/language/index.parquet` (clip id -> row). The token ids are those of
`captions.parquet`. The file's metadata records the language model, its width and its vocabulary's
digest; training refuses features that do not match its model (train/features.py). One thread and a
fixed batch size keep the floating-point results bit-identical from run to run.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa

from .io import atomic_output, read_parquet, write_parquet
from .manifest import captions_path
from .progress import progress

INDEX = pa.schema([("id", pa.string()), ("row", pa.int32())])


def language_dir(manifests: Path) -> Path:
    return Path(manifests) / "language"


def embed(manifests: Path, language: str = "minilm", batch_size: int = 64, threads: int = 1) -> Path:
    import torch
    from safetensors.torch import save_file

    from .language import FrozenLanguageModel, vocabulary_digest

    if batch_size < 1 or threads < 1:
        raise ValueError("batch_size and threads must be >= 1")
    caps = read_parquet(captions_path(Path(manifests)))
    labels = caps.column("label").to_pylist()
    ids = np.array(caps.column("input_ids").to_pylist(), dtype=np.int64)
    mask = np.array(caps.column("attention_mask").to_pylist(), dtype=np.int64)
    keys = sorted({(lab, tuple(i)) for lab, i in zip(labels, ids.tolist())})      # distinct captions, fixed order
    row_of = {k: r for r, k in enumerate(keys)}
    rows = np.array([row_of[(lab, tuple(i))] for lab, i in zip(labels, ids.tolist())], dtype=np.int32)
    first: dict[int, int] = {}                       # caption row -> first clip that has it
    for clip, r in enumerate(rows.tolist()):
        first.setdefault(r, clip)
    pick = [first[r] for r in range(len(keys))]
    uid, umask = torch.from_numpy(ids[pick]), torch.from_numpy(mask[pick])
    torch.set_num_threads(threads)
    lm = FrozenLanguageModel(language)
    starts = range(0, len(uid), batch_size)
    feats = torch.cat([lm(uid[i:i + batch_size], umask[i:i + batch_size])
                       for i in progress(starts, len(starts), "embed", "batch")]
                      ) if len(uid) else torch.zeros(0, ids.shape[1] if ids.size else 0, lm.dim)
    out = language_dir(Path(manifests))
    out.mkdir(parents=True, exist_ok=True)
    meta = {"language": language, "dim": str(lm.dim), "vocabulary": vocabulary_digest(language),
            "captions": str(len(uid)), "batch_size": str(batch_size)}
    with atomic_output(out / "features.safetensors") as tmp:
        # one metadata key: safetensors writes its metadata map in hash order, which varies by process
        save_file({"features": feats.half().contiguous(), "input_ids": uid.int().contiguous(),
                   "attention_mask": umask.to(torch.int8).contiguous()}, str(tmp),
                  metadata={"embed": json.dumps(meta, sort_keys=True)})
    write_parquet(out / "index.parquet", pa.table({"id": caps.column("id"), "row": pa.array(rows)}, schema=INDEX))
    print(f"embed: {len(uid)} distinct captions of {len(labels)} clips -> {lm.dim}-d fp16 features ({language}) "
          f"in {out} ({json.dumps(meta)})")
    return out
