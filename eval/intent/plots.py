"""PNG figure of one scorer's intent score curves, as the paper's intent figure (paper l.421-422):
one panel per episode, score against frame, one line per candidate utterance.

Scores are drawn raw, on the scorer's own labelled axis (V-Gen's log-likelihood, R3M's reward):
scorers have different units, so each gets its own figure, and nothing is rescaled, since min-max
scaling stretches a flat, noisy line into what looks like tracking. For the same reason every panel
of a figure shares one y range (a panel zoomed to its own curves is min-max scaling again): a line
that looks flat is flat on the scale of the scorer's spread over all shown episodes. The true
utterance is thick and coloured, distractors thin; ground-truth progress, if given, is dashed on a
secondary [0, 1] axis. Drawn with matplotlib's object API (no pyplot state), written atomically.
"""
from __future__ import annotations

import itertools
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.io import atomic_output

TRUE_COLOUR, PROGRESS_COLOUR = "tab:red", "0.35"
DISTRACTOR_COLOURS = ("tab:blue", "tab:green", "tab:purple", "tab:olive", "tab:cyan", "tab:brown")
PANEL_INCHES = (4.6, 3.4)


@dataclass
class Panel:
    title: str
    curves: Sequence[tuple[str, Sequence[float]]]  # (utterance label, score per frame)
    true: int | None = None                        # position of the true utterance's curve
    progress: Sequence[float] | None = None        # ground truth in [0, 1], same frames


def plot_score_curves(path: str | os.PathLike, panels: Sequence[Panel], ylabel: str,
                      columns: int = 3) -> Path:
    """Write `score_figure` to `path` (PNG) and return the path."""
    path = Path(path)
    with atomic_output(path) as tmp:
        score_figure(panels, ylabel, columns).savefig(tmp, format="png", dpi=100, metadata={"Software": None})
    return path


def score_figure(panels: Sequence[Panel], ylabel: str, columns: int = 3):
    """A matplotlib Figure, one axis per panel, all sharing the y range labelled `ylabel`."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if not panels or any(not p.curves for p in panels):
        raise ValueError("plot_score_curves: need at least one panel, each with at least one curve")
    for p in panels:
        if p.true is not None and not 0 <= p.true < len(p.curves):
            raise ValueError(f"plot_score_curves: panel {p.title!r}: true={p.true} is not one of its "
                             f"{len(p.curves)} curves")
        for v in [*(c for _, c in p.curves), *([p.progress] if p.progress is not None else [])]:
            if len(v) < 2 or not np.isfinite(np.asarray(v, dtype=np.float64)).all():
                raise ValueError(f"plot_score_curves: panel {p.title!r}: every curve needs >= 2 finite values")
    columns = min(columns, len(panels))
    rows = -(-len(panels) // columns)
    fig = Figure(figsize=(PANEL_INCHES[0] * columns, PANEL_INCHES[1] * rows), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, columns, sharey=True, squeeze=False).ravel()
    for k, ax in enumerate(axes):
        if k < len(panels):
            _draw_panel(ax, panels[k], ylabel if k % columns == 0 else "",
                        k % columns == columns - 1 or k == len(panels) - 1)
        else:
            ax.set_axis_off()
    return fig


def _draw_panel(ax, panel: Panel, ylabel: str, progress_ticks: bool) -> None:
    others = itertools.cycle(DISTRACTOR_COLOURS)
    for j, (label, v) in enumerate(panel.curves):
        true = j == panel.true
        ax.plot(np.asarray(v, dtype=np.float64), label=f"true: {label}" if true else label,
                color=TRUE_COLOUR if true else next(others), linewidth=2.6 if true else 1.0,
                zorder=3 if true else 2)
    ax.set(title=panel.title, xlabel="frame", ylabel=ylabel)
    ax.ticklabel_format(axis="y", useOffset=False)
    ax.title.set_fontsize(9)
    handles, labels = ax.get_legend_handles_labels()
    if panel.progress is not None:
        twin = ax.twinx()
        handles += twin.plot(np.asarray(panel.progress, dtype=np.float64), color=PROGRESS_COLOUR,
                             linestyle="--", linewidth=1.2)
        labels.append("progress")
        twin.set_ylim(-0.05, 1.05)
        if progress_ticks:
            twin.set_ylabel("progress (ground truth, 0-1)", color=PROGRESS_COLOUR)
        else:
            twin.tick_params(labelright=False)
    ax.legend(handles, labels, fontsize=7, loc="best")
