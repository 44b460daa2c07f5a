"""The frozen language model of the GPU run, small enough to travel: all-MiniLM-L6-v2 with its weights
in fp16 and only the vocabulary rows that the run's texts use.

The packaged model is 83.5 MB and its 30522-row word embedding alone 47 MB in fp32, past the device's
64 MiB carry limit beside the clips. Every text the run feeds the language model is known beforehand
(the claims captions, the refer proxy's sentences, the grasp prompt), so `pack` keeps the rows of their
token ids and `expand` rebuilds, on the GPU machine, a saved Hugging Face model whose other rows are
zero; `pipeline.language` loads it as a folder source (`ModelConfig.language`), so no code changes.
`check` refuses texts that would hit a dropped row (exit 2), so none is silently embedded as zeros.

    python experiments/claims-gpu/lm.py pack --manifests M --refer DIR --out FILE
    python experiments/claims-gpu/lm.py expand FILE --out FOLDER
    python experiments/claims-gpu/lm.py check FOLDER --manifests M --refer DIR
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch

ROWS = "embeddings.word_embeddings.weight"
TOKENIZER_FILES = ("tokenizer.json", "tokenizer_config.json", "vocab.txt", "special_tokens_map.json")


def _texts(manifests: Path, refer: Path) -> tuple[list[list[int]], list[str]]:
    """Token ids of every caption (captions.parquet) and every refer sentence and prompt (raw text)."""
    import pyarrow.parquet as pq

    from eval.featurizer import GRASP_PROMPT
    ids = pq.read_table(manifests / "captions.parquet").column("input_ids").to_pylist()
    sentences = [GRASP_PROMPT]
    for split in ("train", "val", "test"):
        f = refer / f"{split}_expressions.json"
        sentences += [r["sentence"] for r in json.loads(f.read_text()).values()]
    return ids, sentences


def used_ids(tokenizer, manifests: Path, refer: Path) -> list[int]:
    ids, sentences = _texts(manifests, refer)
    used = {i for row in ids for i in row}
    used |= {i for row in tokenizer(sentences)["input_ids"] for i in row}
    used |= set(tokenizer.all_special_ids)
    return sorted(used)


def pack(manifests: Path, refer: Path, out: Path) -> dict:
    from safetensors.torch import save_file

    from pipeline.language import build_language_model
    from pipeline.io import atomic_output
    from pipeline.language_files import bundled_dir, load_tokenizer
    lm, tok = build_language_model("minilm"), load_tokenizer("minilm")
    keep = torch.tensor(used_ids(tok, manifests, refer))
    state = {k: v.detach().to(torch.float16).contiguous() for k, v in lm.state_dict().items()
             if v.is_floating_point()}
    state[ROWS] = state[ROWS][keep].contiguous()
    state["row_ids"] = keep
    meta = {"config": json.dumps(lm.config.to_dict()), "vocab_size": str(lm.config.vocab_size)}
    for name in TOKENIZER_FILES:
        if (bundled_dir() / name).is_file():
            meta[name] = (bundled_dir() / name).read_text()
    with atomic_output(out) as tmp:
        save_file(state, str(tmp), metadata=meta)
    return {"rows": len(keep), "bytes": out.stat().st_size}


def expand(packed: Path, folder: Path) -> None:
    from safetensors import safe_open
    from transformers import BertConfig, BertModel
    with safe_open(str(packed), "pt") as f:
        meta = f.metadata()
        state = {k: f.get_tensor(k) for k in f.keys()}
    config = BertConfig.from_dict(json.loads(meta["config"]))
    rows, keep = state.pop(ROWS).float(), state.pop("row_ids")
    full = torch.zeros(int(meta["vocab_size"]), rows.shape[1])
    full[keep] = rows
    model = BertModel(config, add_pooling_layer=any(k.startswith("pooler.") for k in state))
    missing, unexpected = model.load_state_dict({ROWS: full, **{k: v.float() for k, v in state.items()}},
                                                strict=False)
    missing = [k for k in missing if not k.endswith("position_ids")]
    if missing or unexpected:
        raise ValueError(f"{packed}: tensors missing {missing[:3]} or unexpected {unexpected[:3]}")
    folder.mkdir(parents=True, exist_ok=True)
    model.save_pretrained(str(folder), safe_serialization=True)
    for name in TOKENIZER_FILES:
        if name in meta:
            (folder / name).write_text(meta[name])
    (folder / "row_ids.json").write_text(json.dumps(keep.tolist()))


def check(folder: Path, manifests: Path, refer: Path) -> list[int]:
    """Token ids the texts use that the packed model dropped (empty when every text is covered)."""
    from transformers import AutoTokenizer
    kept = set(json.loads((folder / "row_ids.json").read_text()))
    return [i for i in used_ids(AutoTokenizer.from_pretrained(str(folder)), manifests, refer) if i not in kept]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="experiments/claims-gpu/lm.py", description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="verb", required=True)
    p = sub.add_parser("pack")
    p.add_argument("--manifests", type=Path, required=True)
    p.add_argument("--refer", type=Path, required=True)
    p.add_argument("--out", type=Path, required=True)
    e = sub.add_parser("expand")
    e.add_argument("packed", type=Path)
    e.add_argument("--out", type=Path, required=True)
    c = sub.add_parser("check")
    c.add_argument("folder", type=Path)
    c.add_argument("--manifests", type=Path, required=True)
    c.add_argument("--refer", type=Path, required=True)
    a = ap.parse_args(argv)
    try:
        if a.verb == "pack":
            print(json.dumps(pack(a.manifests, a.refer, a.out)))
        elif a.verb == "expand":
            expand(a.packed, a.out)
        else:
            dropped = check(a.folder, a.manifests, a.refer)
            if dropped:
                print(f"error: {a.folder}: the texts use {len(dropped)} token ids the packed model dropped "
                      f"(e.g. {dropped[:5]}): pack it again from these manifests and sentences", file=sys.stderr)
                return 2
    except (OSError, KeyError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))   # the repository root
    sys.exit(main())
