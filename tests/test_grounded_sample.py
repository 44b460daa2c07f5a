"""The grounded tabletop clips (`pipeline.sample.grounded`): each caption is true of its frames (the
image, read from the segmentation, agrees with left / right; the named object is the only one that
fits), the words cover the refer proxy's, and nothing is an evaluation proxy's scene."""
from __future__ import annotations

import math
import os
import re

os.environ.setdefault("MUJOCO_GL", "egl")   # before anything imports mujoco

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from pipeline.proxies import tabletop  # noqa: E402
from pipeline.proxies.expressions import PHRASINGS, SIZE_WORDS  # noqa: E402
from pipeline.sample import grounded  # noqa: E402
from pipeline.sample.captions import fill  # noqa: E402
from pipeline.sample.plan import HEIGHT, MAX_WIDTH, make_specs, plan_clips  # noqa: E402

# The words of the committed refer proxy's expressions (data/eval/refer/*_expressions.json of `dvc repro`)
# are these phrasings' words with the palette, shapes and sizes filled in; the proxy never chooses
# `colour_object` and `shape` (expressions.py), so "thing", "one" and "only" do not occur in it.
REFER_WORDS = {w for kind, ts in PHRASINGS.items() if kind not in ("colour_object", "shape") for t in ts
               for w in re.findall(r"[a-z]+", re.sub(r"\{\w+\}", " ", t))}
REFER_WORDS |= set(tabletop.COLOURS) | set(tabletop.SHAPES) | {w for ws in SIZE_WORDS.values() for w in ws} | {"object"}


@pytest.fixture(scope="module")
def sim():
    s = grounded.TableSim(HEIGHT, MAX_WIDTH)
    yield s
    s.close()


def _words(phrase: str) -> set[str]:
    return set(re.findall(r"[a-z]+", phrase.lower()))


def _fits(phrase: str, name: str) -> bool:
    """Whether every colour, shape and size word of `phrase` is true of the object called `name`."""
    size, colour, shape = name.split()
    sizes = {w: s for s, ws in SIZE_WORDS.items() for w in ws}
    words = _words(phrase)
    return all(w == colour for w in words & set(tabletop.COLOURS)) and all(
        w == shape for w in words & set(tabletop.SHAPES)) and all(sizes[w] == size for w in words & set(sizes))


def _centre_x(sim, frame_geom: np.ndarray, item_name: str) -> float:
    k = next(i for i, it in enumerate(sim.items) if it.name == item_name)
    cols = np.nonzero(frame_geom == sim.geoms[k])[1]
    assert cols.size, f"{item_name} is not visible"
    return float(cols.mean())


@pytest.mark.parametrize("motion", list(grounded.MOTIONS))
def test_captions_are_true_of_the_frames(sim, motion):
    for seed in range(3):
        camera = list(grounded.CAMERAS)[seed]
        clip = grounded.record(sim, motion, camera, grounded.WIDTH, np.random.default_rng([seed, 7]))
        f = clip.facts
        assert len(clip.frames) == 2 * grounded.STILL + grounded.MOVE
        assert clip.frames[0].shape == (HEIGHT, grounded.WIDTH, 3) and not np.array_equal(clip.frames[0], clip.frames[-1])
        target = clip.placeholders[0]
        # the moved object's phrase fits it and no other object on the table; what it names is shared
        assert _fits(target, f["target"]) and sum(_fits(target, n) for n in f["objects"]) == 1
        named = _words(target) & (set(tabletop.COLOURS) | set(tabletop.SHAPES) | set(sum(SIZE_WORDS.values(), ())))
        assert len(named) >= 2, f"{target!r} names too little"
        if f["landmark"]:
            assert _fits(clip.placeholders[1], f["landmark"])
            assert sum(_fits(clip.placeholders[1], n) for n in f["objects"]) == 1
        caption = fill(clip.template, clip.placeholders)
        assert caption.startswith(clip.template.split(" ")[0])
        if motion in ("table-push-left", "table-push-right"):
            assert f["side_before"] <= -grounded.MARGIN and f["side_after"] >= grounded.MARGIN
        elif motion == "table-push-together":
            assert f["gap_before"] >= 0.08 and f["gap_after"] <= 2 * grounded.TOUCH
        elif motion == "table-pull-apart":
            assert f["gap_before"] <= 2 * grounded.TOUCH and f["gap_after"] >= 0.08
        elif motion == "table-stack":
            assert f["gap_on_top"] <= 2 * grounded.TOUCH and f["above_after"] > f["above_before"]
        elif motion == "table-unstack":
            assert f["above_before"] > 0.02 and abs(f["above_after"]) < 0.03
        else:
            assert f["lead_before"] < 0 and f["lead_after"] >= min(grounded.MARGIN, grounded.DEPTH_MARGIN)


@pytest.mark.parametrize("motion, sign", [("table-push-left", -1), ("table-push-right", 1)])
def test_left_and_right_are_the_image_s(sim, motion, sign):
    """Read from the last frame's segmentation, not from the generator's own projection."""
    for seed, camera in enumerate(grounded.CAMERAS):
        clip = grounded.record(sim, motion, camera, grounded.WIDTH, np.random.default_rng(seed), keep=True)
        frame = sim.renderer.frame(sim.data, camera, depth=False, width=grounded.WIDTH)
        sim.park()
        assert frame.rgb.tobytes() == clip.frames[-1].tobytes()
        dx = _centre_x(sim, frame.geom, clip.facts["target"]) - _centre_x(sim, frame.geom, clip.facts["landmark"])
        assert sign * dx > 0.05 * grounded.WIDTH
        again = grounded.record(sim, motion, camera, grounded.WIDTH, np.random.default_rng(seed))
        assert again.frames[-1].tobytes() == clip.frames[-1].tobytes(), "a clip depends on its generator only"


def test_vocabulary_covers_the_refer_proxy(sim):
    words: set[str] = set()
    for i in range(60):
        motion = list(grounded.MOTIONS)[i % len(grounded.MOTIONS)]
        clip = grounded.record(sim, motion, list(grounded.CAMERAS)[i % 3], grounded.WIDTH, np.random.default_rng(i))
        words |= _words(fill(clip.template, clip.placeholders))
    covered = REFER_WORDS & words
    print(f"grounded captions cover {len(covered)} of the refer proxy's {len(REFER_WORDS)} words; "
          f"missing: {sorted(REFER_WORDS - words)}")
    assert len(covered) >= 0.9 * len(REFER_WORDS)


def _direction(azimuth: float, tilt: float) -> np.ndarray:
    a, t = math.radians(azimuth), math.radians(tilt)
    return np.array([math.sin(t) * math.cos(a), math.sin(t) * math.sin(a), math.cos(t)])


def test_no_scene_camera_or_instance_is_an_evaluation_s():
    from pipeline.proxies import grasp

    refer_view = _direction(-90, 45)             # tabletop._camera_position: 45 degrees above, from -y
    for name, (azimuth, tilt, _, _) in grounded.CAMERAS.items():
        view = _direction(azimuth, tilt)
        assert math.degrees(math.acos(view @ refer_view)) >= 30, f"{name} looks like the refer camera"
        off = abs((azimuth - grasp.CAMERA_AZIMUTH_DEG + 180) % 360 - 180)
        assert off > grasp.CAMERA_AZIMUTH_JITTER_DEG + 15, f"{name} looks from grasp's side"
    sizes = {s for _, s in tabletop.GEOMETRY.values()}
    assert not sizes & {s for _, s in grounded.GEOMETRY.values()}, "an object instance of the refer proxy"
    assert all(grounded.shade(rgb) != tuple(round(c / 255, 4) for c in rgb) for rgb in tabletop.COLOURS.values())
    assert tabletop.TABLE_RGB not in grounded.TABLES
    assert set(grounded.CAMERAS).isdisjoint({tabletop.CAMERA, grasp.CAMERA})


def test_families_share_a_run_equally_each_from_its_own_cameras():
    plan = plan_clips(40, "claims,grounded", "claims,grounded")
    grounded_clips = [(t, c) for t, c in plan if t in grounded.MOTIONS]
    assert len(grounded_clips) == 20 and all(c in grounded.CAMERAS for _, c in grounded_clips)
    assert all(c not in grounded.CAMERAS for t, c in plan if t not in grounded.MOTIONS)
    assert {t for t, _ in grounded_clips} == set(grounded.MOTIONS)
    assert plan_clips(40, "claims", "claims") == [p for p in plan_clips(80, "claims,grounded", "claims,grounded")
                                                  if p[0] not in grounded.MOTIONS][:40]
    assert len(make_specs(10, 0, "grounded", "grounded")) == 10
    with pytest.raises(ValueError, match="has no camera of its scene family"):
        plan_clips(4, "push,table-stack", "corner3")
    with pytest.raises(ValueError, match="films no named task"):
        plan_clips(4, "push", "corner3,table-left")
