"""Intent scoring end to end: shared-scene held-out episodes, scorers, metrics with known answers, CLI,
video folders (a truncated one included)."""
from __future__ import annotations

import json
import os

os.environ.setdefault("MUJOCO_GL", "egl")   # before anything imports mujoco

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import torch  # noqa: E402
from PIL import Image  # noqa: E402

import models  # noqa: E402
from eval.cli import main as eval_main  # noqa: E402


def main(argv):
    return eval_main(["intent", *argv])
from eval.intent.episodes import Episode, load_episodes  # noqa: E402
from eval.intent.scorers import OracleScorer, RandomScorer, TimeScorer, adapt, load_scorer  # noqa: E402
from eval.intent.task import evaluate  # noqa: E402
from eval.intent.videos import load_videos  # noqa: E402

TASKS = ("drawer-open", "drawer-close")     # one shared scene: a half-open drawer
SMALL = dict(resolution=32, stride=10)


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("intent-cache")


@pytest.fixture(scope="module")
def episodes(cache):
    return load_episodes(TASKS, 1, seed=0, cache=cache, **SMALL)


def test_episodes_are_held_out_shared_scene_deterministic_and_cached(episodes, cache, tmp_path):
    from eval.control import episode_seed
    from eval.imitate.tasks import load_instructions

    assert [e.name for e in episodes] == ["drawer-open-0", "drawer-close-0"]
    heldout = load_instructions(TASKS)
    for position, e in enumerate(episodes):
        T = len(e.frames)
        assert e.frames.dtype == np.uint8 and e.frames.shape[1:] == (3, 32, 32) and T >= 3
        assert e.steps[0] == 0 and (np.diff(e.steps) > 0).all() and len(e.infos) == T
        assert e.progress[0] == 0 and e.progress[-1] > 0.4 and e.infos[-1]["success"] == 1
        # the candidates are the scene's tasks in the scene's order: the partner is the distractor
        assert e.true_index == position and e.utterances == [heldout[t].heldout[0] for t in TASKS]
        assert e.env_seed not in {episode_seed(s, k) for s in range(3) for k in range(50)}  # not a control demo
    opened, closed = episodes
    assert opened.env_seed == closed.env_seed and np.array_equal(opened.frames[0], closed.frames[0])
    assert not np.array_equal(opened.frames[-1], closed.frames[-1])      # what happens next differs
    again = load_episodes(TASKS, 1, seed=0, cache=tmp_path, **SMALL)          # rendered afresh
    cached = load_episodes(TASKS, 1, seed=0, cache=cache, **SMALL)            # read back
    for a, b, c in zip(episodes, again, cached):
        for x in (b, c):
            assert np.array_equal(a.frames, x.frames) and np.array_equal(a.steps, x.steps)
            assert a.infos == x.infos and a.env_seed == x.env_seed and a.utterances == x.utterances
    assert len(list((tmp_path / "intent").glob("*.npz"))) == len(TASKS)
    [alone] = load_episodes(TASKS[1:], 1, seed=0, cache=cache, **SMALL)        # a partner need not be rendered
    assert alone.utterances == closed.utterances and alone.true_index == 1
    assert load_episodes(TASKS, 1, seed=0, cache=cache, utterances="caption", **SMALL)[0].utterances[0] \
        == "Opening a drawer"
    with pytest.raises(ValueError, match="no shared scene"):
        load_episodes(("button-press-topdown",), 1, cache=cache, **SMALL)


def _check_summary(s, n):
    assert set(s) == {"mean", "ci95", "n"} and s["n"] == n and len(s["ci95"]) == 2
    assert s["mean"] is None or s["ci95"][0] <= s["mean"] <= s["ci95"][1]


def test_oracle_is_perfect_on_rendered_episodes(episodes):
    m = evaluate([OracleScorer()], episodes)["models"]["oracle"]
    for name in ("spearman", "contrast", "win_rate"):
        assert m["metrics"][name] == {"mean": 1.0, "ci95": [1.0, 1.0], "n": 2}
    assert m["chance_win_rate"] == 0.5 and m["per_task"]["drawer-open"]["spearman"]["mean"] == 1.0
    with pytest.raises(ValueError, match="ground-truth"):
        OracleScorer().score(episodes[0].frames, episodes[0].utterances)


def test_time_scorer_tracks_progress_but_carries_no_instruction(episodes):
    m = evaluate([TimeScorer()], episodes)["models"]["time"]
    assert [r["contrast"] for r in m["episodes"]] == [0.0, 0.0]          # exactly 0, not NaN
    assert all(r["spearman"] > 0.8 for r in m["episodes"])
    assert m["metrics"]["contrast"] == {"mean": 0.0, "ci95": [0.0, 0.0], "n": 2}
    assert m["metrics"]["win_rate"]["mean"] == 0.0                       # every utterance ties
    assert m["unit"] == "frame index" and load_scorer("time").name == "time"


def test_random_scorer_is_at_chance():
    rng = np.random.default_rng(1)
    frames = np.zeros((30, 3, 2, 2), np.uint8)
    fake = [Episode(f"e{i}", frames, ["a", "b", "c", "d"], i % 4,
                    infos=[{"obj_to_target": d, "in_place_reward": 0.0} for d in np.sort(rng.random(30))[::-1] + 0.1])
            for i in range(400)]
    result = evaluate([RandomScorer(0), OracleScorer()], fake)["models"]
    random = result["random"]["metrics"]
    for name in ("spearman", "contrast"):
        _check_summary(random[name], 400)
        assert abs(random[name]["mean"]) < 0.03 and random[name]["ci95"][0] < 0 < random[name]["ci95"][1]
    assert abs(random["win_rate"]["mean"] - 0.25) < 0.06 and result["random"]["chance_win_rate"] == 0.25
    oracle = result["oracle"]["metrics"]
    assert oracle["spearman"]["mean"] == oracle["contrast"]["mean"] == oracle["win_rate"]["mean"] == 1.0


@pytest.mark.parametrize("preset", ["v-gen", "r-r3m-vit"])
def test_tiny_models_score_every_frame_and_utterance(episodes, preset):
    torch.manual_seed(0)
    cfg = models.preset(preset, size="tiny", language="random")
    model = models.build(cfg).eval().requires_grad_(False)
    scorer = adapt(model, models.make_preprocess(cfg), preset)
    scorer.batch_size = 3                                    # several batches over t
    e = episodes[0]
    s = scorer.score(e.frames, e.utterances)
    assert s.shape == (len(e.frames), len(e.utterances)) and np.isfinite(s).all()
    x = models.make_preprocess(cfg)(torch.from_numpy(e.frames))
    t = len(x) - 1                                           # the last frame, against frame 0
    if preset == "v-gen":
        direct = model.score(torch.stack([x[:1], x[t:]], 1), e.utterances)[0]
    else:
        direct = torch.stack([model.score(x[:1], x[t:], u)[0] for u in e.utterances])
    assert np.allclose(s[t], direct.numpy(), atol=1e-5)
    assert load_scorer(f"random-{preset}").score(e.frames[:2], e.utterances[:1]).shape == (2, 1)


def test_models_without_a_vision_language_score_are_refused():
    cfg = models.preset("v-cond", size="tiny", language="random")
    with pytest.raises(ValueError, match="no vision-language score"):
        adapt(models.build(cfg), models.make_preprocess(cfg), "v-cond")


def _pngs(folder):
    pngs = sorted(folder.glob("*.png"))
    for p in pngs:
        with Image.open(p) as im:
            assert im.size[0] > 100 and im.getextrema() != ((255, 255),) * 3   # drawn on
    return [p.name for p in pngs]


def test_cli_writes_metrics_items_details_and_plots(episodes, cache, tmp_path):
    out = tmp_path / "out"
    argv = ["--model", "oracle,random,time,random-v-gen", "--tasks", *TASKS,
            "--episodes", "1", "--resolution", "32", "--stride", "10", "--cache", str(cache), "--out", str(out)]
    assert main(argv) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    scorers = ["oracle", "random", "random-v-gen", "time"]
    assert sorted(metrics) == scorers
    for label in scorers:
        assert sorted(metrics[label]) == ["contrast", "spearman", "win_rate"]
        for s in metrics[label].values():
            _check_summary(s, 2)
    assert metrics["oracle"]["contrast"]["mean"] == 1.0 and metrics["time"]["contrast"]["mean"] == 0.0
    timings = json.loads((out / "timings.json").read_text())
    assert timings["details"]["seconds"]["total"] > 0 and "seconds" in timings["details"]["models"]["oracle"]
    items = json.loads((out / "items.json").read_text())
    assert sorted(items) == scorers and items["time"]["groups"] == ["drawer-open-0", "drawer-close-0"]
    assert items["time"]["metrics"]["contrast"] == {"values": [[0.0, 0.0]]}
    assert items["oracle"]["metrics"]["win_rate"] == {"values": [[1.0, 1.0]]}
    details = json.loads((out / "details.json").read_text())
    row = details["models"]["random-v-gen"]["episodes"][0]
    assert len(row["curves"]) == 2 and len(row["curves"][0]) == len(episodes[0].frames)
    assert row["spearman"] == items["random-v-gen"]["metrics"]["spearman"]["values"][0][0]
    assert details["models"]["random-v-gen"]["unit"] == "log-likelihood (nats per token)"
    assert details["episodes"][0]["progress"] == pytest.approx(episodes[0].progress.tolist())
    assert _pngs(out / "plots") == sorted(f"scores-{s}.png" for s in scorers)
    assert main(argv[:2] + ["--model", "v-cond-nope", "--out", str(out)]) == 2      # no such checkpoint


def _write_video(path, frames: int = 12):
    import av
    with av.open(str(path), "w") as container:
        stream = container.add_stream("mpeg4", rate=12)
        stream.width, stream.height, stream.pix_fmt = 64, 48, "yuv420p"
        for t in range(frames):
            image = np.zeros((48, 64, 3), np.uint8)
            image[:, : 5 * t + 4] = (200, 40, 40)                   # a bar sweeping left to right
            for packet in stream.encode(av.VideoFrame.from_ndarray(image, format="rgb24")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)


def test_video_folder_curves(tmp_path):
    videos = tmp_path / "videos"
    videos.mkdir()
    _write_video(videos / "sweep.mp4")
    (videos / "sweep.txt").write_text("moving a red bar to the right\n\nopening a drawer\n")
    [clip] = load_videos(videos, max_frames=6, short_side=24)
    assert clip.frames.shape == (6, 3, 24, 32) and clip.utterances[0] == "moving a red bar to the right"
    assert clip.frames[0, 0].mean() < 50 < 150 < clip.frames[-1, 0].mean()      # the first and last frames
    out = tmp_path / "out"
    assert main(["--model", "random", "--videos", str(videos), "--video-frames", "6", "--out", str(out)]) == 0
    details = json.loads((out / "details.json").read_text())
    row = details["models"]["random"]["episodes"][0]
    assert row["name"] == "sweep" and np.array(row["curves"]).shape == (2, 6)
    assert row["spearman"] is None and row["contrast"] is None and row["win_rate"] in (0.0, 1.0)
    metrics = json.loads((out / "metrics.json").read_text())["random"]
    assert metrics["spearman"] == {"mean": None, "ci95": [None, None], "n": 0} and metrics["win_rate"]["n"] == 1
    assert details["episodes"][0]["progress"] is None
    assert _pngs(out / "plots") == ["scores-random.png"]
    assert main(["--model", "oracle", "--videos", str(videos), "--out", str(out)]) == 2
    (videos / "sweep.txt").unlink()
    assert main(["--model", "random", "--videos", str(videos), "--out", str(out)]) == 2


def test_truncated_video_is_a_one_line_error(tmp_path, capsys):
    from synth import make_clip

    videos = tmp_path / "videos"
    clip = make_clip(videos / "clip.webm", n_frames=24, width=64, height=48)
    (videos / "clip.txt").write_text("opening a drawer\nclosing a drawer\n")
    assert len(load_videos(videos, max_frames=6, short_side=24)[0].frames) == 6     # whole: decodes
    clip.write_bytes(clip.read_bytes()[: clip.stat().st_size // 2])
    capsys.readouterr()
    assert main(["--model", "random", "--videos", str(videos), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: ") and str(clip) in err and "truncated" in err
    assert not (tmp_path / "out").exists()
