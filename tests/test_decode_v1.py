"""`decode --preprocess v1`: the authors' v1 frame rule (voltron-robotics' `voltron/preprocessing/v1`:
246 x 246 resize, one random 224 crop per clip), which the released checkpoints were trained on, next
to the default v2 rule, which must not change."""
import hashlib
import json
import tarfile

import av
import cv2
import numpy as np
import pyarrow.parquet as pq
import pytest

from pipeline.__main__ import main
from pipeline.decode import FORMAT_VERSION, DecodeConfig, decode, fingerprint, plan, preprocess_of
from pipeline.frames import v1_offset, v1_scaled
from pipeline.ingest import ingest
from pipeline.io import read_parquet
from pipeline.parts import Part
from conftest import tree_bytes

V1 = DecodeConfig(resolution=224, clips_per_shard=3, preprocess="v1")


def members(shards) -> dict[str, bytes]:
    out = {}
    for p in sorted(shards.glob("frames-*.tar")):
        with tarfile.open(p) as t:
            out.update({i.name: t.extractfile(i).read() for i in t})
    return out


def copy_manifests(src, dst):
    dst.mkdir(parents=True)
    for f in ("clips.parquet", "rejects.parquet"):
        (dst / f).write_bytes((src / f).read_bytes())


@pytest.fixture(scope="module")
def v1_built(dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("v1")
    ingest(dataset, out / "m")
    decode(dataset, out / "m", out / "s", V1)
    return dataset, out / "m", out / "s"


def test_v1_frames_are_the_reference_resize_then_one_crop_per_clip(v1_built):
    """Every stored frame is, byte for byte, what the reference's v1 pre-transform gives with the clip's
    recorded crop: `to_rgb()` -> cv2.resize to 246 x 246 -> [top:top+224, left:left+224] -> JPEG
    (voltron/preprocessing/v1/utils.py process_video, transforms.py Scale / RandomCropVideo)."""
    root, m, s = v1_built
    files = members(s)
    for c in read_parquet(m / "clips.parquet").to_pylist():
        meta = json.loads(files[f"{c['id']}.json"])
        top, left = meta["crop"]["top"], meta["crop"]["left"]
        assert (meta["preprocess"], meta["scaled"], meta["crop"]["size"]) == ("v1", 246, 224)
        assert (top, left) == v1_offset(c["id"], 0, 224) and 0 <= min(top, left) and max(top, left) < 22
        with av.open(str(root / c["path"])) as container:
            rgb = [f.to_rgb().to_ndarray() for f in container.decode(video=0)]
        assert len(rgb) == c["n_frames"]
        for i, img in enumerate(rgb):
            crop = cv2.resize(img, (246, 246))[top:top + 224, left:left + 224]
            ok, want = cv2.imencode(".jpg", cv2.cvtColor(crop, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 85])
            got = files[f"{c['id']}.{i:06d}.jpg"]
            assert got == want.tobytes(), (c["id"], i)
            assert cv2.imdecode(np.frombuffer(got, np.uint8), cv2.IMREAD_COLOR).shape == (224, 224, 3)


def test_v1_is_recorded_with_the_frames(v1_built):
    _, m, s = v1_built
    record = {"preprocess": "v1", "resolution": 224, "scaled": 246, "crop_seed": 0}
    assert preprocess_of(m) == record
    side = pq.read_schema(s / "frames-000000.parquet").metadata
    assert json.loads(side[b"decode"]) == record


def test_v1_offsets_are_seeded_per_clip_not_global():
    ids = [str(i) for i in range(300)]
    offsets = [v1_offset(i, 0, 224) for i in ids]
    assert offsets == [v1_offset(i, 0, 224) for i in ids]                 # a pure function of (seed, id)
    assert all(0 <= t < 22 and 0 <= l < 22 for t, l in offsets)         # the reference's randint(0, 22)
    assert {t for t, _ in offsets} == set(range(22)) == {l for _, l in offsets}
    assert offsets != [v1_offset(i, 1, 224) for i in ids]
    np.random.seed(123)
    assert v1_offset("7", 0, 224) == offsets[7] and np.random.randint(1 << 30) == \
        np.random.RandomState(123).randint(1 << 30)                       # the global RNG is left alone
    assert (v1_scaled(224), v1_scaled(112), v1_scaled(64)) == (246, 123, 70)


def test_v1_bytes_same_across_workers_parts_and_reruns(dataset, tmp_path, v1_built):
    _, m0, _ = v1_built
    outs = {}
    for name, workers, parts in (("w1", 1, 1), ("w2", 2, 1), ("p3", 1, 3)):
        mm = tmp_path / name / "manifests"
        copy_manifests(m0, mm)
        for i in range(parts):
            decode(dataset, mm, tmp_path / name / "shards", V1, workers=workers, part=Part(i, parts))
        outs[name] = tree_bytes(tmp_path / name)
    assert outs["w1"] == outs["w2"] == outs["p3"]
    r = decode(dataset, tmp_path / "w1" / "manifests", tmp_path / "w1" / "shards", V1)
    assert r.decoded_shards == 0 and tree_bytes(tmp_path / "w1") == outs["w1"]
    crops = {json.loads(v)["crop"]["left"] for k, v in members(tmp_path / "w1" / "shards").items()
             if k.endswith(".json")}
    assert len(crops) > 1                                                 # offsets differ across clips


def test_fingerprint_separates_v1_from_v2_and_v2_is_unchanged(dataset, tmp_path, v1_built):
    _, m0, _ = v1_built
    clips = plan(read_parquet(m0 / "clips.parquet"), 3)[0]
    v2 = DecodeConfig(resolution=224, clips_per_shard=3)
    assert fingerprint(V1, clips) != fingerprint(v2, clips)
    assert fingerprint(V1, clips) != fingerprint(DecodeConfig(224, 85, 3, preprocess="v1", crop_seed=1), clips)
    assert fingerprint(v2, clips) == fingerprint(DecodeConfig(224, 85, 3, crop_seed=1), clips)
    keys = [(c["id"], c["sha256"], c["n_frames"], c["split"], c["label"]) for c in clips]
    legacy = {"resolution": 224, "quality": 85, "clips_per_shard": 3, "threads": 1}   # before the option
    assert fingerprint(v2, clips) == hashlib.sha256(json.dumps([FORMAT_VERSION, legacy, keys],
                                                               sort_keys=True).encode()).hexdigest()
    # switching preprocess rewrites every shard; v2 output carries no v1 record
    m, s = tmp_path / "m", tmp_path / "s"
    copy_manifests(m0, m)
    decode(dataset, m, s, V1)
    r = decode(dataset, m, s, v2)
    assert r.decoded_shards == r.shards
    meta = json.loads(members(s)[f"{clips[0]['id']}.json"])
    assert not {"preprocess", "crop", "scaled", "crop_seed"} & set(meta)
    assert pq.read_schema(m / "frames.parquet").metadata is None and preprocess_of(m) == {"preprocess": "v2"}


def test_bad_preprocess_is_a_one_line_error(tmp_path, capsys):
    rc = main(["decode", "--root", str(tmp_path), "--manifests", str(tmp_path), "--shards", str(tmp_path / "s"),
               "--preprocess", "v3"])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "preprocess" in err and "'v3'" in err
    with pytest.raises(ValueError, match="preprocess"):
        DecodeConfig(preprocess="V1")
