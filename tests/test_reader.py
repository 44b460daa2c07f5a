import tarfile

import pyarrow.parquet as pq
import pytest

from pipeline.reader import EpochIndex, FrameError, FrameStore


def test_example_k_of_epoch_e_gives_the_tar_bytes(built):
    _, m, s = built
    members = {}
    for tar in sorted(s.glob("*.tar")):
        with tarfile.open(tar) as t:
            members.update({i.name: t.extractfile(i).read() for i in t})
    rows = pq.read_table(m / "index" / "epoch-001.parquet").to_pylist()
    idx = EpochIndex(m, 1)
    assert len(idx) == len(rows) and idx.count("pair") == 40
    with FrameStore(m, s) as store:
        for r in rows:
            ex = idx.example(r["kind"], r["position"])
            assert (ex.id, list(ex.frames), ex.u) == (r["id"], r["frames"], r["u"])
            for f in ex.frames:
                assert store.frame(ex.id, f) == members[f"{ex.id}.{f:06d}.jpg"]
        with pytest.raises(IndexError, match="has 12 frames"):
            store.frame("1000", 12)
        with pytest.raises(KeyError, match="not in the shards"):
            store.frame("nope", 0)
    with pytest.raises(IndexError, match="50 single examples"):
        idx.example("single", 50)
    assert EpochIndex(m, -1).count("quintet") == 3


def test_corrupt_or_missing_bytes_name_shard_clip_and_frame(built, tmp_path):
    _, m, s = built
    copy = tmp_path / "shards"
    copy.mkdir()
    for p in s.glob("*.tar"):
        (copy / p.name).write_bytes(p.read_bytes())
    row = pq.read_table(m / "frames.parquet").to_pylist()[3]
    data = bytearray((copy / row["shard"]).read_bytes())
    data[row["offset"] + 100] ^= 0xFF
    (copy / row["shard"]).write_bytes(bytes(data))
    with FrameStore(m, copy) as store:
        with pytest.raises(FrameError, match=rf"{row['shard']}, clip {row['id']}, frame {row['frame']}: .*CRC"):
            store.frame(row["id"], row["frame"])
    (copy / row["shard"]).unlink()
    with FrameStore(m, copy) as store:
        with pytest.raises(FrameError, match=rf"clip {row['id']}, frame {row['frame']}: cannot read"):
            store.frame(row["id"], row["frame"])


def test_the_frame_table_streams_to_the_same_columns_whatever_the_batch(built):
    import numpy as np
    from pipeline.reader import FrameTable
    _, m, _ = built
    whole = FrameTable.read(m / "frames.parquet")
    for rows in (1, 7, 12, 13):                       # clips of 12 frames: runs cut at every place
        part = FrameTable.read(m / "frames.parquet", batch_rows=rows)
        assert part.shard_names == whole.shard_names and part.clip_ids.equals(whole.clip_ids)
        for name in ("shard", "offset", "size", "crc", "first", "count"):
            assert np.array_equal(getattr(part, name), getattr(whole, name)), (rows, name)
    assert whole.count.sum() == len(whole.offset) == pq.read_metadata(m / "frames.parquet").num_rows


def test_a_clip_in_two_runs_of_frames_is_an_error_naming_the_file(built, tmp_path):
    _, m, s = built
    t = pq.read_table(m / "frames.parquet")
    bad = tmp_path / "manifests"
    bad.mkdir()
    pq.write_table(t.take(list(range(3)) + list(range(20, 30)) + list(range(3, 6))), bad / "frames.parquet")
    with pytest.raises(ValueError, match=r"frames.parquet: clip \S+ appears more than once"):
        FrameStore(bad, s)
