"""Zero-shot intent scoring proxy: score curves of utterances over Meta-World expert videos.

``metrics.py`` has the numbers (Spearman rank correlation with task progress, the contrast of the
true utterance against its distractors, the true utterance's win rate); ``plots.py`` draws one
scorer's raw curves as the paper's intent figure does; ``episodes.py`` renders the held-out
shared-scene expert episodes, ``videos.py`` reads a folder of real videos; ``scorers.py`` puts
V-Gen, R-R3M, any pairwise score and the baselines behind one ``score()``; ``task.py`` scores
episodes and writes the results (``python -m eval intent``). Those import torch and
MuJoCo, so they are not imported here.
"""
from .metrics import contrast, spearman, task_progress, true_utterance_win_rate
from .plots import Panel, plot_score_curves

__all__ = ["Panel", "contrast", "plot_score_curves", "spearman", "task_progress",
           "true_utterance_win_rate"]
