"""Two-frame backbones in episodic tasks see (the episode's first frame, the current frame): through
the featurizer contract, the control demo tables and rollouts, and the imitation inputs."""
from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")   # before anything imports mujoco

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import torch  # noqa: E402

from eval.control import load_demos, write_demos  # noqa: E402
from eval.control.inputs import ImageInput, center_crop  # noqa: E402
from eval.featurizer import random_featurizer  # noqa: E402
from eval.imitate.inputs import Inputs  # noqa: E402

TASK, CAMERA, RES = "button-press-topdown", "corner", 64


def chw(img: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.ascontiguousarray(img)).permute(2, 0, 1)


def test_one_frame_featurizers_read_the_current_frame_of_a_pair():
    f = random_featurizer(0)                                   # tiny V-Cond: one frame
    a, b = torch.randint(0, 256, (2, 2, 3, 64, 64), dtype=torch.uint8)
    pair = f.preprocess(torch.stack([a, b], 1))
    assert pair.shape[:2] == (2, 2) and torch.equal(pair[:, 1], f.preprocess(b))
    assert torch.equal(f(pair, ["x", "y"]).tokens, f(f.preprocess(b), ["x", "y"]).tokens)


def test_two_frame_featurizers_use_the_context_frame():
    f = random_featurizer(0, arch="v-dual")
    assert f.n_frames == 2
    a, b = torch.randint(0, 256, (2, 1, 3, 64, 64), dtype=torch.uint8)
    single = f(f.preprocess(b)).tokens                        # (b, b)
    assert torch.equal(f(f.preprocess(torch.stack([b, b], 1))).tokens, single)
    assert not torch.allclose(f(f.preprocess(torch.stack([a, b], 1))).tokens, single, atol=1e-4)


@pytest.fixture(scope="module")
def paths(tmp_path_factory):
    root = tmp_path_factory.mktemp("context_demos")
    write_demos(root, TASK, 1, [CAMERA], 0, resolution=RES, horizon=120)
    return load_demos(root / CAMERA / f"{TASK}.pickle")


def test_control_tables_and_live_frames_pair_with_the_first_frame(paths, tmp_path):
    f = random_featurizer(0, arch="v-dual")
    frames = ImageInput(f, TASK)
    assert frames.pairs and frames.language is None        # control: no language (paper l.389)
    table, _, _ = frames.table(paths, cache=tmp_path)
    images, t = paths[0]["images"], 9
    pair = torch.stack([center_crop(chw(images[0])), center_crop(chw(images[t]))])[None]
    expect = f(f.preprocess(pair), None).tokens[0]
    assert torch.allclose(table.tokens[t].float(), expect, atol=1e-2, rtol=1e-2)
    live = frames.encode(images[t], paths[0]["observations"][t], images[0])     # the rollout path
    assert torch.equal(live.tokens[0], table.tokens[t].float())
    alone = frames.encode(images[t], paths[0]["observations"][t])               # no context: (frame, frame)
    assert not torch.allclose(alone.tokens[0], live.tokens[0], atol=1e-3)
    assert not ImageInput(random_featurizer(0), TASK).pairs


class FakeRenderer:
    def __init__(self):
        self.calls = 0

    def render(self, data, camera, resolution):
        self.calls += 1
        return np.full((resolution, resolution, 3), self.calls, np.uint8)


def test_imitation_inputs_pair_each_render_with_the_episodes_first():
    r = FakeRenderer()
    inputs = Inputs(random_featurizer(0, arch="v-dual"), r, CAMERA, 8)
    inputs.begin()
    first, second = inputs(None, None), inputs(None, None)
    assert first.shape == (2, 3, 8, 8) and first[0].max() == first[1].max() == 1
    assert second[0].max() == 1 and second[1].max() == 2
    inputs.begin()
    assert inputs(None, None)[0].max() == 3                   # a new episode, a new first frame
    single = Inputs(random_featurizer(0), r, CAMERA, 8)(None, None)
    assert single.shape == (3, 8, 8)
