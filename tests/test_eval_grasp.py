"""ARC loader (real layout, every malformed-input case) and the pooled suction precision metric."""
from __future__ import annotations

import hashlib
import shutil

import numpy as np
import pytest
import torch
from PIL import Image

from eval.grasp import data as arc
from eval.grasp.metrics import PooledPrecision, gaussian_kernel, positive_map
from eval.images import DataError
from eval_synth import write_arc
from pipeline.io import sha256_file


@pytest.fixture
def arc_root(tmp_path):
    return write_arc(tmp_path / "suction-based" / "data", n_train=6, n_test=2)


def test_loads_the_real_layout_with_reference_preprocessing(arc_root):
    ds = arc.load(arc_root.parents[1])                   # the reference's data/grasping folder works too
    assert ds.root == arc_root
    assert ds.train.ids == [f"{i:06d}" for i in range(6)] and ds.test.ids == ["000006", "000007"]
    assert ds.train.images.shape == (6, 3, 224, 224) and ds.train.images.dtype == torch.uint8
    assert ds.train.labels.shape == (6, 80, 80)
    assert set(ds.train.labels.unique().tolist()) <= {0, 1, 2}
    # padding: the top and bottom 10 label rows (80 px of 640 at 1/8) are unlabelled, the image black
    assert (ds.train.labels[:, :10] == 2).all() and (ds.train.labels[:, -10:] == 2).all()
    assert ds.train.images[:, :, :26].max() == 0         # 80 / 640 * 224 = 28 rows
    # nearest resize takes src = 8 * dst: label row 10 + r is source row 8 r of the 480-row label
    lab = np.array(Image.open(arc_root / "label" / "000000.png"))
    expect = np.round(lab[::8, ::8].astype(float) * 2 / 255)
    assert np.array_equal(ds.train.labels[0, 10:70].numpy(), expect)


def add_shift_split(root, ids=("000008", "000009")):
    """A shift split of copies of train images under new ids (what the MuJoCo proxy writes)."""
    for n, i in enumerate(ids):
        for sub in ("color-input", "label"):
            if not (root / sub / f"{i}.png").exists():
                shutil.copy(root / sub / f"{n:06d}.png", root / sub / f"{i}.png")
    (root / "shift-split.txt").write_text("".join(f"{i}\n" for i in ids))


def test_no_shift_split_no_shift_and_the_digest_as_before(arc_root):
    ds = arc.load(arc_root)
    assert ds.shift is None
    digest = hashlib.sha256()                  # the digest before shift splits existed: train, then test
    for name, ids in (("train", ds.train.ids), ("test", ds.test.ids)):
        digest.update(f"{name}:{sha256_file(arc_root / f'{name}-split.txt')}\n".encode())
        for i in ids:
            for p in (arc_root / "color-input" / f"{i}.png", arc_root / "label" / f"{i}.png"):
                digest.update(f"{p.relative_to(arc_root)}:{sha256_file(p)}\n".encode())
    assert ds.digest == digest.hexdigest()


def test_shift_split_is_loaded_digested_and_cached(arc_root, tmp_path):
    without = arc.load(arc_root).digest
    add_shift_split(arc_root)
    ds = arc.load(arc_root)
    assert ds.shift.ids == ["000008", "000009"] and ds.shift.images.shape == (2, 3, 224, 224)
    assert torch.equal(ds.shift.labels, ds.train.labels[:2]) and ds.test.ids == ["000006", "000007"]
    assert ds.digest != without and ds.digest == arc.content_digest(
        arc_root, {name: arc.read_split(arc_root / f"{name}-split.txt") for name in ("train", "test", "shift")})
    first = arc.load(arc_root, cache=tmp_path / "cache")
    again = arc.load(arc_root, cache=tmp_path / "cache")          # from the stored tensors
    assert len(list((tmp_path / "cache" / "grasp-data").iterdir())) == 1
    for loaded in (first, again):
        assert loaded.digest == ds.digest and loaded.shift.ids == ds.shift.ids
        for k in ("images", "labels", "inside"):
            assert torch.equal(getattr(loaded.shift, k), getattr(ds.shift, k))
    (arc_root / "shift-split.txt").unlink()
    plain = arc.load(arc_root, cache=tmp_path / "cache")          # another digest: stored beside, without shift
    assert plain.shift is None and plain.digest == without
    assert arc.load(arc_root, cache=tmp_path / "cache").shift is None


@pytest.mark.parametrize("other, name", [("000001", "train-split.txt"), ("000006", "test-split.txt")])
def test_shift_ids_in_another_split_name_both_files(arc_root, other, name):
    add_shift_split(arc_root, ("000008", other))
    with pytest.raises(DataError) as e:
        arc.load(arc_root)
    assert f"ids in both {name} and shift-split.txt" in str(e.value) and str(arc_root) in str(e.value)


def test_digest_changes_with_content(arc_root):
    d1 = arc.load(arc_root).digest
    img = np.array(Image.open(arc_root / "color-input" / "000001.png"))
    img[0, 0] = 7
    Image.fromarray(img).save(arc_root / "color-input" / "000001.png")
    assert arc.load(arc_root).digest != d1


def test_all_unlabelled_examples_are_skipped_and_listed(arc_root):
    Image.fromarray(np.full((480, 640), 255, np.uint8), mode="L").save(arc_root / "label" / "000002.png")
    ds = arc.load(arc_root)
    assert ds.train.skipped == ["000002"] and "000002" not in ds.train.ids


@pytest.mark.parametrize("case, message", [
    ("rgba", "mode 'RGBA'"), ("rgb_label", "single-channel"), ("values", "[7]"),
    ("blank", "blank line"), ("missing_image", "missing image"), ("missing_label", "missing label"),
    ("missing_split", "no ARC dataset"), ("duplicate", "duplicate ids"), ("size", "label is 320x240"),
    ("overlap", "in both"),
])
def test_malformed_inputs_name_the_file(arc_root, case, message):
    c, lab = arc_root / "color-input" / "000001.png", arc_root / "label" / "000001.png"
    if case == "rgba":
        Image.open(c).convert("RGBA").save(c)
    elif case == "rgb_label":
        Image.open(lab).convert("RGB").save(lab)
    elif case == "values":
        a = np.array(Image.open(lab))
        a[5, 5] = 7
        Image.fromarray(a, mode="L").save(lab)
    elif case == "blank":
        (arc_root / "train-split.txt").write_text("000000\n\n000001\n")
    elif case == "missing_image":
        c.unlink()
    elif case == "missing_label":
        lab.unlink()
    elif case == "missing_split":
        (arc_root / "train-split.txt").unlink()
    elif case == "duplicate":
        (arc_root / "train-split.txt").write_text("000000\n000001\n000001\n")
    elif case == "size":
        Image.fromarray(np.zeros((240, 320), np.uint8), mode="L").save(lab)
    elif case == "overlap":
        (arc_root / "test-split.txt").write_text("000001\n")
    with pytest.raises(DataError) as e:
        arc.load(arc_root)
    assert message in str(e.value)
    if case not in ("missing_split",):
        assert str(arc_root) in str(e.value)


@pytest.mark.parametrize("rows, n, ties", [(1, 6400, False), (37, 4321, True), (150, 6400, False), (3, 101, True)])
def test_upper_quantiles_are_torch_quantile_to_the_bit(rows, n, ties):
    from eval.grasp.metrics import upper_quantiles
    g = torch.Generator().manual_seed(rows * n)
    flat = torch.rand(rows, n, generator=g)
    flat = (flat * 10).round() / 10 if ties else flat
    levels = [0.99, 0.95, 0.9]
    assert torch.equal(upper_quantiles(flat, levels), torch.quantile(flat, torch.tensor(levels), dim=1))


def test_pooled_precision_by_hand():
    """Image A: top-1 pixel positive; of its 64 pixels above the 0.99 quantile 48 are positive, 16
    negative. Image B: top-1 negative; above its 0.99 quantile 10 negative, 54 unlabelled."""
    order = torch.randperm(6400, generator=torch.Generator().manual_seed(0))
    q = torch.empty(2, 6400)
    q[:, order] = torch.arange(6400, dtype=torch.float32) / 6400    # distinct values, known ranks
    top = order[6336:]                                             # the 64 largest (0.99 quantile: 6335.01)
    lab = torch.full((2, 6400), 2, dtype=torch.uint8)
    lab[0, top[:48]], lab[0, top[48:]] = 1, 0
    lab[0, top[-1]] = 1                                            # the maximum is positive in A ...
    lab[1, top[:10]] = 0
    lab[1, top[-1]] = 0                                            # ... and negative in B
    m = PooledPrecision()
    m.update(q.view(2, 80, 80), lab.view(2, 80, 80))
    r = m.compute()
    tp_a = 48 if top[-1] in top[:48] else 49
    fp_a = 64 - tp_a
    assert r["top1"] == pytest.approx(1 / 2)
    assert r["p99"] == pytest.approx(tp_a / (tp_a + fp_a + 11), abs=1e-6)
    # pooled, not the mean of per-image precisions (which would be (tp_a / 64 + 0) / 2)
    assert r["p99"] != pytest.approx((tp_a / 64) / 2, abs=1e-3)


def test_pooling_is_independent_of_batching():
    g = torch.Generator().manual_seed(1)
    q, lab = torch.rand(6, 80, 80, generator=g), torch.randint(0, 3, (6, 80, 80), generator=g)
    whole, parts = PooledPrecision(), PooledPrecision()
    whole.update(q, lab)
    for i in range(0, 6, 4):
        parts.update(q[i:i + 4], lab[i:i + 4])
    assert whole.compute() == parts.compute()


def test_softmax_axis_and_blur_modes():
    logits = torch.randn(2, 3, 80, 80, generator=torch.Generator().manual_seed(0))
    default, compat = positive_map(logits), positive_map(logits, reference_compat=True)
    assert default.shape == compat.shape == (2, 80, 80)
    assert 0 <= default.min() and default.max() <= 1
    # the reference normalises over rows: each column of each class sums to one before blurring
    assert compat.sum(dim=1).mean() == pytest.approx(1.0, abs=1e-3)
    assert not torch.allclose(default, compat)
    k = gaussian_kernel(29, 7.0)
    assert k.sum() == pytest.approx(1.0) and k.argmax() == 14


def test_padding_competes_only_in_reference_mode():
    """The padding is unlabelled and never trained; by default it cannot take the top pixels."""
    q = torch.rand(1, 80, 80, generator=torch.Generator().manual_seed(0)) * 0.5
    q[:, :10] = 1.0                                       # the (unlabelled) top padding scores highest
    lab = torch.zeros(1, 80, 80, dtype=torch.uint8)
    lab[:, :10], lab[:, -10:] = 2, 2
    lab[0, 40, 40], q[0, 40, 40] = 1, 0.9                 # the best in-image pixel is a positive
    inside = torch.zeros(1, 80, 80, dtype=torch.bool)
    inside[:, 10:70] = True
    ours, ref = PooledPrecision(), PooledPrecision()
    ours.update(q, lab, inside)
    ref.update(q, lab)
    assert ours.compute()["top1"] == pytest.approx(1.0)
    assert ref.compute()["top1"] == 0.0                   # only padding selected: nothing counted


def test_inside_mask_marks_the_image_not_the_padding(arc_root):
    ds = arc.load(arc_root)
    assert ds.train.inside.shape == (6, 80, 80)
    assert not ds.train.inside[:, :10].any() and ds.train.inside[:, 10:70].all()
