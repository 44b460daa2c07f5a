"""The authors' API as a drop-in (models/api.py): their README usage example runs with only its import
line and device changed, and each model answers `model(img, lang, mode=...)` with their shapes."""
import textwrap

import numpy as np
import pytest
import torch
from PIL import Image

import models
from models.config import preset

# voltron-robotics' README "Usage" (https://github.com/siddk/voltron-robotics), with
# `from torchvision.io import read_image` + `from voltron import instantiate_extractor, load` replaced by
# one import line, and device "cuda" by "cpu".
README_USAGE = '''
from models import instantiate_extractor, load, read_image

# Load a frozen Voltron (V-Cond) model & configure a vector extractor
vcond, preprocess = load("v-cond", device="cpu", freeze=True)
vector_extractor = instantiate_extractor(vcond)()

# Obtain & Preprocess an image =>> can be from a dataset, or camera on a robot, etc.
#   => Feel free to add any language if you have it (Voltron models work either way!)
img = preprocess(read_image("examples/img/peel-carrot-initial.png"))[None, ...].to("cpu")
lang = ["peeling a carrot"]

# Extract both multimodal AND vision-only embeddings!
multimodal_embeddings = vcond(img, lang, mode="multimodal")
visual_embeddings = vcond(img, mode="visual")

# Use the `vector_extractor` to output dense vector representations for downstream applications!
#   => Pass this representation to model of your choice (object detector, control policy, etc.)
representation = vector_extractor(multimodal_embeddings)
'''


def test_the_authors_readme_usage_runs_on_a_checkpoint_in_the_cache(tmp_path, monkeypatch):
    torch.manual_seed(0)
    cfg = preset("v-cond", size="tiny", resolution=64)
    models.save(models.build(cfg), tmp_path / "cache" / "v-cond")
    monkeypatch.setenv("VOLTRON_CACHE", str(tmp_path / "cache"))
    monkeypatch.chdir(tmp_path)
    (tmp_path / "examples/img").mkdir(parents=True)
    Image.fromarray(np.random.default_rng(0).integers(0, 255, (120, 160, 3), dtype=np.uint8)).save(
        tmp_path / "examples/img/peel-carrot-initial.png")
    scope = {}
    exec(compile(textwrap.dedent(README_USAGE), "README usage", "exec"), scope)
    n = (64 // 16) ** 2
    assert scope["multimodal_embeddings"].shape == (1, n + cfg.max_lang_len, cfg.width)
    assert scope["visual_embeddings"].shape == (1, n, cfg.width)
    assert scope["representation"].shape == (1, cfg.width)
    assert torch.equal(scope["visual_embeddings"], scope["vcond"].encode(scope["img"], None, "visual").tokens)


@pytest.mark.parametrize("name, mode, rows", [("v-dual", "multimodal", 16 + 20), ("v-gen", "visual", 16),
                                              ("r-mvp", "patch", 16), ("r-mvp", "cls", 1), ("r-r3m-vit", None, 1),
                                              ("r-m3ae", "multimodal", 16 + 20)])
def test_each_model_answers_the_authors_call_with_their_shapes(name, mode, rows):
    cfg = preset(name, size="tiny", resolution=64)
    net = models.build(cfg).eval()
    frames = torch.randn(2, 2, 3, 64, 64) if cfg.frames == 2 else torch.randn(2, 3, 64, 64)
    args = (frames, ["open the drawer"]) if name not in ("r-mvp", "r-r3m-vit") else (frames,)
    out = net(*args, mode=mode) if mode else net(*args)
    assert out.shape == (2, rows, cfg.width)
    vec = models.instantiate_extractor(net)()(out)
    assert vec.shape == (2, cfg.width)
    with pytest.raises(ValueError):
        net(frames, mode="bogus")


def test_the_training_forward_still_takes_a_batch_dict():
    net = models.build(preset("r-mvp", size="tiny", resolution=64))
    out = net({"frames": torch.randn(2, 1, 3, 64, 64)}, generator=torch.Generator().manual_seed(0))
    assert "loss" in out and out["loss"].ndim == 0
