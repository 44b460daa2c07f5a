"""The Something-Something-size data path (benchmarks/scale.py, pipeline/reader.py, train/data.py) at a
size CI affords: manifests synthesised from the test sample, rows of cached features read one at a
time without loading the file, and the benchmark's JSON."""
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file, save_file

from pipeline.embed import embed
from train.data import Captions, EpochDataset, TensorRows

spec = importlib.util.spec_from_file_location("scale", Path(__file__).resolve().parents[1] / "benchmarks" / "scale.py")
scale = importlib.util.module_from_spec(spec)
spec.loader.exec_module(scale)


def test_tensor_rows_read_what_safetensors_loads(tmp_path):
    x = torch.randn(7, 3, 5).half()
    save_file({"a": torch.arange(4, dtype=torch.int32), "features": x}, str(tmp_path / "f.safetensors"))
    rows = TensorRows(tmp_path / "f.safetensors", "features")
    assert len(rows) == 7 and all(torch.equal(rows[i], x[i]) for i in range(7))
    assert torch.equal(load_file(str(tmp_path / "f.safetensors"))["features"][4], rows[4])
    with pytest.raises(IndexError):
        rows[7]
    with pytest.raises(KeyError, match="no tensor 'nope'"):
        TensorRows(tmp_path / "f.safetensors", "nope")
    data = (tmp_path / "f.safetensors").read_bytes()
    (tmp_path / "cut.safetensors").write_bytes(data[:-20])
    with pytest.raises(EOFError, match="cut short"):
        TensorRows(tmp_path / "cut.safetensors", "features")[6]


def test_cached_features_match_the_embed_output_row_for_row(built):
    _, m, _ = built
    embed(m)
    caps = Captions(m, True)
    whole = load_file(str(m / "language" / "features.safetensors"))["features"]
    rows = caps.feature_row
    for r, clip in enumerate(["1000", "1001", "1002"]):
        item = caps.item(clip)
        assert item["lang_features"].dtype == torch.float32 and item["input_ids"].dtype == torch.long
        assert torch.equal(item["lang_features"], whole[rows[caps.keys.find(clip)]].float())
    with pytest.raises(KeyError, match="no caption"):
        caps.item("nope")


def test_synthesised_manifests_index_and_load_through_two_workers(built, tmp_path, capsys):
    _, m, s = built
    assert scale.main(["--source", str(m), "--shards", str(s), "--clips", "600", "--val-clips", "50", "--frames", "9",
                       "--dim", "16", "--batches", "3", "--batch", "8"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["synthesised"]["train_clips"] == 600 and out["loader"]["examples"] == 600 * 5
    assert len(out["loader"]["worker_rss_gb"]) == 2 and out["loader"]["feature_shape"] == [8, 20, 16]
    assert all(out["met"].values())                   # far under the targets at this size


def test_synthesised_frames_point_at_the_source_bytes(built, tmp_path):
    from pipeline.reader import FrameStore
    _, m, s = built
    out = tmp_path / "m"
    scale.synthesize(m, out, 20, 3, 9, 16)
    with FrameStore(out, s) as big, FrameStore(m, s) as small:
        assert big.n_frames("900000") == 9
        n = small.n_frames("1000")                     # the first source clip, in manifest order
        assert big.frame("900000", 8) == small.frame("1000", 8 % n)
    from pipeline.index import build_index
    build_index(out, epochs=1, seed=0)
    ds = EpochDataset(out, s, 0, "single", features=False)
    assert len(ds) == 100 and np.isfinite(ds[0]["frames"].numpy()).all()
