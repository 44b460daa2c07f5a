"""Pretraining data: epoch order, frames, captions, cached features, V-Gen gating, rank slices."""
import tarfile

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch
from torch.utils.data import DataLoader

from pipeline.embed import embed
from pipeline.reader import FrameError
from train.data import EpochDataset, EpochSampler, Transform, decode_jpeg


@pytest.fixture(scope="module")
def embedded(built):
    root, m, s = built
    embed(m)
    return m, s


def members(shards):
    out = {}
    for tar in sorted(shards.glob("*.tar")):
        with tarfile.open(tar) as t:
            out.update({i.name: t.extractfile(i).read() for i in t})
    return out


@pytest.mark.parametrize("kind,k", [("single", 1), ("pair", 2), ("quintet", 5)])
def test_items_follow_the_epoch_index(embedded, kind, k):
    m, s = embedded
    ds = EpochDataset(m, s, epoch=2, kind=kind, transform=Transform(64))
    rows = [r for r in pq.read_table(m / "index" / "epoch-002.parquet").to_pylist() if r["kind"] == kind]
    assert len(ds) == len(rows)
    tar = members(s)
    for pos in (0, len(ds) // 2, len(ds) - 1):
        item, row = ds[pos], rows[pos]
        assert item["frames"].shape == (k, 3, 64, 64) and int(item["position"]) == pos
        for j, f in enumerate(row["frames"]):
            want = Transform(64)(decode_jpeg(tar[f"{row['id']}.{f:06d}.jpg"], "test"))
            assert torch.equal(item["frames"][j], want)
        assert item["input_ids"][0] == 101 and item["attention_mask"].sum() > 2


def test_transform_matches_imagenet_normalisation_and_raw_pixels():
    rgb = np.full((240, 240, 3), 255, np.uint8)
    x = Transform(224)(rgb)
    assert x.shape == (3, 224, 224)
    assert torch.allclose(x[:, 0, 0], (1 - torch.tensor([0.485, 0.456, 0.406])) / torch.tensor([0.229, 0.224, 0.225]))
    assert Transform(224, "none")(rgb).max() == 255.0


def test_vgen_gating_comes_from_u_and_cached_features_match_the_lm(embedded):
    m, s = embedded
    ds = EpochDataset(m, s, epoch=0, kind="pair", transform=Transform(32), features=True, alpha=0.5)
    rows = [r for r in pq.read_table(m / "index" / "epoch-000.parquet").to_pylist() if r["kind"] == "pair"]
    gen = [bool(ds[i]["generate"]) for i in range(len(ds))]
    assert gen == [r["u"] < 0.5 for r in rows] and 0 < sum(gen) < len(gen)
    from pipeline.language import FrozenLanguageModel
    lm = FrozenLanguageModel("minilm")
    item = ds[0]
    want = lm(item["input_ids"][None], item["attention_mask"][None])[0]
    assert torch.allclose(item["lang_features"], want, atol=2e-2)         # stored as fp16
    again = ds[0]
    assert torch.equal(again["input_ids"], item["input_ids"]), "nothing is edited in place"


def test_rank_slices_are_equal_disjoint_and_cover_the_epoch():
    n, world = 48, 4
    parts = [list(EpochSampler(n, r, world)) for r in range(world)]
    assert all(len(p) == 12 for p in parts)
    assert sorted(sum(parts, [])) == list(range(n))
    assert list(EpochSampler(50, 1, 4)) == list(range(1, 48, 4))          # 2 left out, nobody waits
    assert list(EpochSampler(48, 1, 4, start=10)) == parts[1][10:]
    with pytest.raises(ValueError):
        EpochSampler(48, 4, 4)


def test_loader_with_workers_and_corrupt_frames_name_shard_clip_frame(embedded, tmp_path):
    m, s = embedded
    ds = EpochDataset(m, s, epoch=1, kind="single", transform=Transform(32))
    batches = list(DataLoader(ds, batch_size=8, sampler=EpochSampler(len(ds)), num_workers=2))
    assert torch.cat([b["position"] for b in batches]).tolist() == list(range(len(ds)))
    copy = tmp_path / "shards"
    copy.mkdir()
    for p in s.glob("*.tar"):
        (copy / p.name).write_bytes(p.read_bytes())
    row = [r for r in pq.read_table(m / "index" / "epoch-001.parquet").to_pylist() if r["kind"] == "single"][0]
    frame = [f for f in pq.read_table(m / "frames.parquet").to_pylist()
             if f["id"] == row["id"] and f["frame"] == row["frames"][0]][0]
    data = bytearray((copy / frame["shard"]).read_bytes())
    data[frame["offset"] + 50] ^= 0xFF
    (copy / frame["shard"]).write_bytes(bytes(data))
    bad = EpochDataset(m, copy, epoch=1, kind="single", transform=Transform(32))
    with pytest.raises(FrameError, match=rf"{frame['shard']}, clip {row['id']}, frame {row['frames'][0]}"):
        bad[0]


def test_embed_is_deterministic_and_keyed_by_caption(embedded, tmp_path):
    m, _ = embedded
    first = (m / "language" / "features.safetensors").read_bytes()
    mm = tmp_path / "m"
    mm.mkdir()
    (mm / "captions.parquet").write_bytes((m / "captions.parquet").read_bytes())
    embed(mm)
    assert (mm / "language" / "features.safetensors").read_bytes() == first
    from safetensors.torch import load_file
    t = load_file(str(mm / "language" / "features.safetensors"))
    index = pq.read_table(mm / "language" / "index.parquet").to_pylist()
    caps = {c["id"]: c for c in pq.read_table(m / "captions.parquet").to_pylist()}
    assert t["features"].dtype == torch.float16 and t["features"].shape[1:] == (20, 384)
    for r in index:
        assert t["input_ids"][r["row"]].tolist() == caps[r["id"]]["input_ids"]
    assert len({r["row"] for r in index}) == t["features"].shape[0] < len(index)   # shared captions stored once


def test_shuffled_captions_are_another_clip_s_and_the_same_every_time(embedded):
    """The caption-shuffle control: clip r reads clip source[r]'s caption (never its own), each caption
    once, the cached features moving with their tokens; a seed fixes the draw."""
    from train.data import Captions, derangement

    m, _ = embedded
    ids = pq.read_table(m / "captions.parquet").column("id").to_pylist()
    true, shuffled = Captions(m, features=True), Captions(m, features=True, shuffle=1)
    source = derangement(len(ids), 1)
    assert (source != np.arange(len(ids))).all() and sorted(source) == list(range(len(ids)))
    for i, r in zip(ids, source):
        got, want = shuffled.item(i), true.item(ids[r])
        assert all(torch.equal(got[k], want[k]) for k in ("input_ids", "attention_mask", "lang_features"))
    assert np.array_equal(derangement(50, 3), derangement(50, 3))
    assert not np.array_equal(derangement(50, 3), derangement(50, 4))
    with pytest.raises(ValueError, match="at least 2 clips"):
        derangement(1, 0)
