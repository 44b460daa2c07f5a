"""python -m eval imitate --model NAME_OR_PATH|oracle|random [options]

Language-conditioned keyframe imitation on Meta-World v3 (a simulated stand-in for the paper's
real-robot study, paper l.412): two shared scenes (drawer-open / drawer-close, faucet-open /
faucet-close: each pair starts from one state, so only the instruction says which task is asked),
one waypoint policy per seed trained on frozen features of keyframe demos, scored with partial
credit (0.25 per milestone) in rollouts with held-out instructions, on clean scenes and on a
distractor split (recoloured materials, changed lighting, an extra object). `which_task` says
whether an episode did the instructed task rather than its partner (chance 0.5).

`--profile paper` (default): 25 demos and 25 episodes per task, 4000 Adam steps of batch 64, 224 px,
up to 6 keyframe queries an episode, 3 policy seeds. `--profile sample`: 8 demos and 5 episodes
(one per held-out instruction) per task, 400 steps of batch 32, 96 px renders (the featurizer
resizes to its own resolution), up to 5 queries (the scenes' demos have 3-5 waypoints), 3 seeds:
about a minute for a tiny ViT on 2 cores, half that for the oracle. The oracle's credit and
which_task come out 1.0; a language-blind run's which_task is 0.5 by construction (both tasks of
a scene meet the same frame and the same "", so one trajectory is scored under each). Options
given explicitly override the profile.
`--language-blind` replaces every instruction by "" (the language ablation; default out
<model>-language-blind); `--phase` adds the keyframe index to the policy input (an ablation).
Writes <out>/metrics.json ({"credit", "success", "which_task", "distractor_credit",
"distractor_success"}, each {"mean", "ci95", "n" = seeds} over seeds x episodes), <out>/items.json
(per-episode values for paired comparisons), <out>/details.json (per-episode results, training
loss, config) and timings.json.
"""
from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

from ..results import write_results
from .task import ImitateConfig, run
from .tasks import TASKS

PROFILES = {"paper": {},
            "sample": {"demos_per_task": 8, "episodes": 5, "steps": 400, "batch_size": 32, "resolution": 96,
                       "max_keyframes": 5}}
OPTIONS = {"demos_per_task": int, "episodes": int, "steps": int, "batch_size": int, "lr": float,
           "resolution": int, "camera": str, "seed": int, "max_width": int, "language": str, "max_keyframes": int}
HELP = {"demos_per_task": "keyframe demos per task (paper: 25; sample: 8)",
        "episodes": "evaluation episodes per task and split (paper: 25; sample: 5)",
        "steps": "Adam steps of policy training (paper: 4000; sample: 400)",
        "batch_size": "training batch size (paper: 64; sample: 32)",
        "lr": "Adam learning rate (default 1e-3)",
        "resolution": "rendered frame side in px (paper: 224; sample: 96)",
        "camera": "Meta-World camera (default corner4)",
        "seed": "seed of the demos, examples, evaluation episodes and distractors (default 0)",
        "max_width": "cap on the MAP's width (default: the backbone's)",
        "language": "language pathway for backbones without language (default minilm)",
        "max_keyframes": "most keyframe queries an episode (paper: 6; sample: 5)"}


def _featurizer(model: str, seed: int):
    if model == "oracle":
        from .inputs import StateOracle
        return StateOracle()
    from ..featurizer import load_featurizer
    return load_featurizer(model, seed)


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="python -m eval imitate", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", required=True, help="model name, checkpoint folder, 'oracle' or 'random'")
    ap.add_argument("--tasks", nargs="+", choices=TASKS, default=None, help="default: the two shared scenes")
    ap.add_argument("--profile", choices=tuple(PROFILES), default="paper",
                    help="paper: the full setting; sample: about a minute on a CPU (default %(default)s)")
    ap.add_argument("--seeds", type=int, default=None, help="policy seeds 0..N-1 (default 3)")
    ap.add_argument("--language-blind", action="store_true", help="replace every instruction by the empty string")
    ap.add_argument("--phase", action="store_true", help="give the policy the keyframe index (an ablation)")
    ap.add_argument("--no-distractors", action="store_true", help="skip the distractor split")
    ap.add_argument("--cache", type=Path, default=None, help="feature cache (default $VOLTRON_EVAL_CACHE "
                                                             "or ~/.cache/voltron-repro/eval)")
    ap.add_argument("--out", type=Path, default=None,
                    help="default results/eval/imitate/<model name>[-language-blind]")
    for name, kind in OPTIONS.items():
        ap.add_argument("--" + name.replace("_", "-"), type=kind, default=None, help=HELP[name])
    a = ap.parse_args(argv)
    if a.seeds is not None and a.seeds < 1:
        ap.error(f"--seeds must be >= 1, got {a.seeds}")
    cfg = replace(ImitateConfig(), **PROFILES[a.profile])
    cfg = replace(cfg, **{k: getattr(a, k) for k in OPTIONS if getattr(a, k) is not None})
    cfg = replace(cfg, tasks=tuple(a.tasks or cfg.tasks), distractors=not a.no_distractors,
                  language_blind=a.language_blind, phase=a.phase,
                  seeds=tuple(range(a.seeds)) if a.seeds is not None else cfg.seeds)
    featurizer = _featurizer(a.model, cfg.seed)
    result = run(featurizer, cfg, cache=a.cache, log=lambda m: print(m, file=sys.stderr))
    result["profile"] = a.profile
    out = a.out or Path("results/eval/imitate") / (featurizer.name + ("-language-blind" if a.language_blind else ""))
    items = result.pop("items")
    print(json.dumps(write_results(out, result, result["metrics"], allow_nan=False, extra={"items.json": items}),
                     sort_keys=True))
    return 0
