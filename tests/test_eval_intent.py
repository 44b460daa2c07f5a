"""Intent-scoring metrics on curves with known answers (spearman, contrast, win rate), and the figure."""
from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")   # before anything imports mujoco

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from PIL import Image  # noqa: E402

from eval.intent import (  # noqa: E402
    Panel, contrast, plot_score_curves, spearman, task_progress, true_utterance_win_rate,
)
from eval.intent.plots import score_figure  # noqa: E402


def test_spearman_known_answers():
    t = np.arange(20.0)
    assert spearman(np.exp(t / 4), t) == pytest.approx(1.0)          # any monotone curve
    assert spearman(-t ** 3, t) == pytest.approx(-1.0)
    # one swap in each of two pairs: sum d^2 = 4, rho = 1 - 6 * 4 / (5 * 24) = 0.8
    assert spearman([2, 1, 4, 3, 5], [1, 2, 3, 4, 5]) == pytest.approx(0.8)
    # ties: ranks [1, 2.5, 2.5, 4] vs [1, 2, 3, 4]: 4.5 / sqrt(4.5 * 5) = sqrt(0.9)
    assert spearman([1, 2, 2, 3], [1, 2, 3, 4]) == pytest.approx(np.sqrt(0.9))


def test_spearman_flat_score_is_zero_flat_progress_undefined():
    assert spearman([1, 1, 1], [0, 0.5, 1]) == 0.0         # a flat score: measured, did not track
    assert np.isnan(spearman([0, 1, 2], [0, 0, 0]))        # no progress: nothing to correlate with
    assert np.isnan(spearman([1], [1]))
    with pytest.raises(ValueError, match="equal length"):
        spearman([1, 2, 3], [1, 2])
    with pytest.raises(ValueError, match="finite"):
        spearman([1, np.nan, 3], [1, 2, 3])


def test_contrast_known_answers():
    t = np.arange(30.0)
    progress = np.minimum(t / 20, 1.0)                      # ties at the end, as an expert's tail
    flat = np.full_like(t, -2.0)
    rising = np.stack([np.log1p(t), flat, flat + 0.5], 1)   # true rises, distractors flat
    tracks = spearman(t, progress)                           # < 1 only through progress's ties
    assert tracks > 0.95 and contrast(rising, 0, [1, 2], progress) == pytest.approx(tracks)
    clock = np.repeat(t[:, None] / 7, 3, axis=1)             # every utterance the same rising curve
    assert spearman(clock[:, 0], progress) > 0.95
    assert contrast(clock, 0, [1, 2], progress) == 0.0       # exactly 0, not NaN
    falling = np.stack([-t, flat, flat], 1)
    assert contrast(falling, 0, [1, 2], progress) == pytest.approx(-tracks)
    lifted = rising + 3 * t[:, None] ** 2                    # what lifts every utterance cancels
    assert contrast(lifted, 0, [1, 2], progress) == pytest.approx(contrast(rising, 0, [1, 2], progress))
    # the distractors falling while the true one is flat is the same contrast as the true one rising
    assert contrast(np.stack([flat, -t, -t], 1), 0, [1, 2], progress) == pytest.approx(tracks)
    assert np.isnan(contrast(rising, 0, [1, 2], np.zeros_like(t)))    # no progress: undefined
    with pytest.raises(ValueError, match="contrast"):
        contrast(rising, 0, [], progress)
    with pytest.raises(ValueError, match="contrast"):
        contrast(rising, 0, [0, 1], progress)
    with pytest.raises(ValueError, match="contrast"):
        contrast(rising, 3, [1], progress)


def test_progress_from_infos():
    infos = [{"obj_to_target": d, "in_place_reward": 0.0} for d in (0.2, 0.1, 0.0, 0.3)]
    assert task_progress(infos).tolist() == [0.0, 0.5, 1.0, 0.0]          # clipped below at 0
    flat = [{"obj_to_target": 0.0, "in_place_reward": r} for r in (0.1, 0.6, 1.2)]
    assert task_progress(flat).tolist() == [0.1, 0.6, 1.0]               # fallback, clipped
    with pytest.raises(ValueError):
        task_progress([])


def test_progress_of_an_expert_run_rises():
    from eval.control import generate_demos

    path = generate_demos("drawer-open", 1, ("corner",), seed=2, resolution=16)["corner"][0]
    progress = task_progress([{k: v[t] for k, v in path["env_infos"].items()} for t in range(len(path["actions"]))])
    assert progress[0] == 0 and progress[-1] > 0.8
    assert spearman(progress, progress) == pytest.approx(1.0)               # an oracle scorer
    # progress is flat (tied at 0) while the hand approaches the handle; a scorer that already
    # rises then loses a little, not much
    assert 0.9 < spearman(progress + 1e-3 * np.arange(len(progress)), progress) < 1.0


def test_true_utterance_win_rate():
    scores = [[3, 1, 2],            # wins
              [1, 2, 0],            # wins
              [2, 2, 1],            # tie with a distractor: loss
              [np.nan, 0, 0],       # NaN: loss
              [0, 1, 5]]            # loses
    assert true_utterance_win_rate(scores, [0, 1, 0, 0, 0]) == pytest.approx(2 / 5)
    assert true_utterance_win_rate([[0, 1], [1, 0]], [1, 0]) == 1.0
    with pytest.raises(ValueError):
        true_utterance_win_rate([[1, 2]], [2])
    with pytest.raises(ValueError):
        true_utterance_win_rate([[1], [2]], [0, 0])
    with pytest.raises(ValueError):
        true_utterance_win_rate([[1, 2], [2, 1]], [0])


def test_plot_is_a_png_with_raw_scores(tmp_path):
    t = np.linspace(0, 1, 40)
    panels = [Panel(f"episode {e}", [("open the drawer", np.log1p(9 * t) - 3 + e),
                                     ("close the drawer", -np.exp(-3 * t))], true=e % 2, progress=t ** 2)
              for e in range(4)]
    out = plot_score_curves(tmp_path / "figs" / "intent.png", panels, "log-likelihood (nats per token)", columns=2)
    assert out.stat().st_size > 1000
    with Image.open(out) as image:
        assert image.format == "PNG" and image.size[0] > image.size[1] > 0
        pixels = np.asarray(image.convert("RGB"))
    assert (pixels != 255).any(axis=2).mean() > 0.01                 # something was drawn
    assert [p.name for p in out.parent.iterdir()] == ["intent.png"]  # no temporary file left
    again = plot_score_curves(tmp_path / "again.png", panels, "log-likelihood (nats per token)", columns=2)
    assert again.read_bytes() == out.read_bytes()                     # deterministic bytes
    # raw values on the unit's axis: a near-flat curve stays near-flat, the true one stands out
    wiggle = 5 + 1e-3 * np.sin(9 * t)
    fig = score_figure([Panel("flat", [("open", wiggle), ("close", 5 + t)], true=0, progress=t)], "reward")
    ax, twin = fig.axes
    (true, other), (progress,) = ax.lines, twin.lines
    assert np.array_equal(true.get_ydata(), wiggle) and np.array_equal(other.get_ydata(), 5 + t)
    assert true.get_linewidth() > other.get_linewidth() and true.get_label() == "true: open"
    assert ax.get_ylabel() == "reward" and ax.get_ylim()[1] - ax.get_ylim()[0] >= 1
    assert np.array_equal(progress.get_ydata(), t) and "progress" in twin.get_ylabel()
    with pytest.raises(ValueError, match="at least one"):
        plot_score_curves(tmp_path / "bad.png", [Panel("empty", [])], "score")
    with pytest.raises(ValueError, match=">= 2 finite"):
        plot_score_curves(tmp_path / "bad.png", [Panel("short", [("a", [1.0])])], "score")
    with pytest.raises(ValueError, match="true=2"):
        plot_score_curves(tmp_path / "bad.png", [Panel("p", [("a", t)], true=2)], "score")
