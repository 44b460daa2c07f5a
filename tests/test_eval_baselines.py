"""The trivial baselines (eval/baselines.py) by hand, and through the CLI with intervals."""
from __future__ import annotations

import json

import numpy as np
import torch
from PIL import Image

from eval.__main__ import main as eval_main
from eval.baselines import grasp_logits, refer_boxes
from eval.refer import data as ocid
from eval_synth import write_arc, write_ocid


def test_prior_is_the_training_labels_positive_rate_per_pixel():
    labels = torch.tensor([[[1, 0], [2, 2]], [[1, 1], [0, 2]]], dtype=torch.uint8)      # 2 images, 2 x 2
    p = grasp_logits("prior", labels, n_test=3, seed=0).softmax(1)[:, 1]
    expect = torch.tensor([[1.0, 0.5], [0.0, 0.0]])                                     # unlabelled: 0
    assert p.shape == (3, 2, 2) and torch.allclose(p[0], expect, atol=1e-4) and torch.equal(p[0], p[2])


def test_chance_is_random_per_seed_and_reproducible():
    labels = torch.zeros(2, 4, 4, dtype=torch.uint8)
    a, b = grasp_logits("chance", labels, 2, seed=1), grasp_logits("chance", labels, 2, seed=1)
    assert torch.equal(a, b) and not torch.equal(a, grasp_logits("chance", labels, 2, seed=2))


def test_object_pickers():
    objects = [[(1, (0, 0, 10, 10)), (3, (50, 50, 5, 5)), (2, (20, 20, 8, 8))], []]
    newest = refer_boxes("newest-object", torch.zeros(1, 4), objects, seed=0, n=2)
    assert newest[0].tolist() == [50, 50, 5, 5] and newest[1].tolist() == [0, 0, 0, 0]   # no object: a miss
    picks = {tuple(refer_boxes("random-object", torch.zeros(1, 4), objects, seed=s, n=2)[0].tolist()) for s in range(20)}
    assert picks == {(0, 0, 10, 10), (50, 50, 5, 5), (20, 20, 8, 8)}
    mean = refer_boxes("mean-box", torch.tensor([[0.0, 0, 10, 10], [10, 10, 20, 20]]), None, seed=0, n=3)
    assert mean.tolist() == [[5, 5, 15, 15]] * 3


def test_object_boxes_read_the_label_image(tmp_path):
    image = tmp_path / "seq" / "rgb" / "a.png"
    image.parent.mkdir(parents=True)
    label = np.zeros((480, 640), np.uint16)
    label[96:192, 48:96] = 2                                # 224-px frame: (x + 16) // 3, (y + 96) // 3
    label[0:3, 0:3] = 5
    (tmp_path / "seq" / "label").mkdir()
    Image.fromarray(label).save(tmp_path / "seq" / "label" / "a.png")
    assert ocid.object_boxes(image) == [(2, (21, 64, 16, 32)), (5, (5, 32, 1, 1))]


def test_cli_runs_every_baseline_with_intervals(tmp_path):
    arc, ref = write_arc(tmp_path / "arc", n_train=6, n_test=3), write_ocid(tmp_path / "ocid")
    results = {}
    for task, root, names in (("grasp", arc, ("prior", "chance")),
                              ("refer", ref, ("mean-box", "random-object", "newest-object"))):
        for name in names:
            out = tmp_path / task / name
            assert eval_main([task, "--model", name, "--data", str(root), "--out", str(out), "--cache",
                              str(tmp_path / "cache")]) == 0
            results[name] = json.loads((out / "metrics.json").read_text())
            assert all(m["n"] == 5 for m in results[name].values())
    assert results["newest-object"]["acc25"]["mean"] == 0.3333   # 3 boxes an image: the newest is 1 target in 3
    assert 0 < results["random-object"]["acc25"]["mean"] < 1
