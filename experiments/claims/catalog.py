"""The paper's claims that the claims experiment tests, each as one signed effect (positive = the
paper's direction) with the paper's effect size in the same units, or, where the paper reports no
number, the smallest effect of interest (`paper_effect`, stated in `measure`)."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from eval.report import load_rows
from . import curves, effects


@dataclass(frozen=True)
class Results:
    """Where the claims experiment's runs and results are; `baselines`: the root pipeline's."""
    runs: Path = Path("runs/claims")
    results: Path = Path("results/claims/eval")
    baselines: Path = Path("results/eval")
    calibrations: Path = Path("results/calibration")
    clips: Path = Path("data/claims/clips")          # the pretraining set, for what its captions say
    refer: Path = Path("data/eval/refer")            # the refer proxy, for its expressions' words

    def curve(self, model: str, column: str) -> tuple:
        return curves.read_curve(self.runs / model / "csv" / "metrics.csv", column)

    def val_batches(self, model: str, term: str = "recon"):
        return curves.val_batches(self.runs / model / "metrics.json", term)

    def baseline(self, task: str, name: str) -> dict:
        return effects.read_row(self.baselines / task / name)

    def gate(self, task: str, metric: str) -> dict:
        return effects.gate(self.calibrations / task / "metrics.json", metric)

    def row(self, task: str, name: str, weights: str = "export") -> dict:
        folder = self.results / task / weights / name if task in ("grasp", "refer") else self.results / task / name
        return effects.read_row(folder)

    def scorer(self, name: str) -> dict:
        return load_rows(self.results / "intent")[name]


@dataclass(frozen=True)
class Claim:
    id: str
    claim: str
    paper_source: str
    measure: str
    paper_effect: float
    effect: Callable[[Results], dict]
    kind: str = "paper"                 # "paper": a claim of the paper; "control": a check of the instrument

    @property
    def task(self) -> str:
        """What it reads: "pretrain" (the loss curves) or an evaluation task."""
        return getattr(self.effect, "task", "pretrain")

    @property
    def metric(self) -> str | None:
        """The evaluation metric it reads, whose sensitivity gate applies (None: no gated task)."""
        return getattr(self.effect, "metric", None)


def _on(task: str, effect: Callable[[Results], dict], metric: str | None = None) -> Callable[[Results], dict]:
    effect.task, effect.metric = task, metric       # the evaluation it reads (Claim.task, Claim.metric)
    return effect


def _task(task: str, metric: str, a: str, b: str, b_weights: str = "export") -> Callable[[Results], dict]:
    """`a` minus `b` (a claims row, or `b_weights` "init": its own initialisation, "baseline": the root's)."""
    def effect(r: Results) -> dict:
        other = r.baseline(task, b) if b_weights == "baseline" else r.row(task, b, b_weights)
        return effects.difference(r.row(task, a), other, metric)
    return _on(task, effect, metric if task in GATED else None)


GATED = ("grasp", "refer")              # tasks with an `eval calibrate` gate (results/calibration/<task>)


def _intent(a: str, b: str) -> Callable[[Results], dict]:
    return _on("intent", lambda r: effects.difference(r.scorer(a), r.scorer(b), "contrast"))


_SEEDS = "means over head seeds: 2 in the CPU run, 3 in claims-gpu"
_GRASP = ("grasp `top1_pct` of {a} minus {b} (" + _SEEDS + "; paired bootstrap over the 400 test images); "
          "paper: Top-1 % {pa} vs {pb}")
_REFER = ("refer by selection, `acc` of {a} minus {b} (" + _SEEDS + "; paired bootstrap over the test images); "
          "paper (box accuracy, another protocol: its effect is the size of interest): total {pa} vs {pb}")
_FEW = ("grasp {split}, {a} minus its own initialisation (the seedless ridge probe on frozen patch tokens, "
        "`{metric}`; paired bootstrap over the test images); smallest effect of interest 0.05")
_SELECT = ("refer by selection, `acc` of {a} minus {b} (" + _SEEDS + "; paired bootstrap over the test images); "
           "V-Cond pretrained with grounded captions (`grounded` clips); smallest effect of interest 0.05")
_CONTROL = ("control `success` of {a} minus {b} (policy seeds x held-out episodes as `claims_eval.control_args`; "
            "paired by seed, whose held-out episodes both share; Student-t over seeds); "
            "paper (Franka Kitchen, n = 10 demos, l.923-927): {pa} vs {pb} %")

CLAIMS: tuple[Claim, ...] = (
    Claim("language-lowers-reconstruction",
          "Conditioning on language lowers masked-reconstruction loss at equal steps (V-Cond vs no-language).",
          "paper l.811, l.818",
          "(no-language - V-Cond) / no-language training reconstruction loss at the same steps and masks, "
          "second half of training, blocks of 8 logged steps (80 optimiser steps in the CPU run; t-interval over "
          "blocks); the paper gives curves only: "
          "smallest effect of interest 1 %",
          0.01, lambda r: curves.relative_gap(r.curve("v-cond", "train/recon_step"),
                                              r.curve("v-cond-nolang", "train/recon_step"))),
    Claim("generation-keeps-learning",
          "V-Gen's language loss keeps falling through training while R-M3AE's masked-LM loss collapses early.",
          "paper l.833, l.839",
          "share of the language loss's fall that comes in the second half of training (window means of the "
          "first, middle and last 10 %), V-Gen (`lm`) minus R-M3AE (`mlm`), bootstrap over logged steps; the "
          "paper gives curves only (R-M3AE at PPL 1 within 5 % of training): smallest effect of interest 0.2",
          0.2, lambda r: curves.late_fall_difference(r.curve("v-gen", "train/lm_step"),
                                                     r.curve("r-m3ae", "train/mlm_step"))),
    Claim("v-cond-over-r-mvp-grasp", "V-Cond >= R-MVP on grasp affordance.", "paper l.304-306, l.355",
          _GRASP.format(a="V-Cond", b="R-MVP", pa=80.71, pb=61.47), 0.1924, _task("grasp", "top1_pct", "v-cond", "r-mvp")),
    Claim("v-cond-over-r-mvp-refer", "V-Cond >= R-MVP on referring expressions.", "paper l.331-333, l.380",
          _REFER.format(a="V-Cond", b="R-MVP", pa=89.38, pb=49.58), 0.398, _task("refer", "acc", "v-cond", "r-mvp")),
    Claim("v-cond-over-r-r3m-grasp", "Language-driven V-Cond >= R-R3M on grasp (R3M's weakness on spatial tasks).",
          "paper l.304-306, l.355", _GRASP.format(a="V-Cond", b="R-R3M (ViT)", pa=80.71, pb=40.55), 0.4016,
          _task("grasp", "top1_pct", "v-cond", "r-r3m-vit")),
    Claim("v-cond-over-r-r3m-refer", "Language-driven V-Cond >= R-R3M on referring expressions.",
          "paper l.331-333, l.380", _REFER.format(a="V-Cond", b="R-R3M (ViT)", pa=89.38, pb=63.30), 0.2608,
          _task("refer", "acc", "v-cond", "r-r3m-vit")),
    Claim("v-dual-over-v-cond-control", "V-Dual >= V-Cond on single-task control (the value of two frames).",
          "paper l.130, l.926-927", _CONTROL.format(a="V-Dual", b="V-Cond", pa=33.07, pb=27.33), 0.0574,
          _task("control", "success", "v-dual", "v-cond")),
    Claim("v-gen-over-v-cond-control", "V-Gen >= V-Cond on single-task control (two frames).",
          "paper l.130, l.926-928", _CONTROL.format(a="V-Gen", b="V-Cond", pa=30.33, pb=27.33), 0.03,
          _task("control", "success", "v-gen", "v-cond")),
    Claim("v-gen-intent-over-r-r3m", "V-Gen's zero-shot intent scores track the instruction better than R-R3M's.",
          "paper l.439", "intent `contrast` (Spearman of true minus distractor utterance score with progress, per "
          "held-out episode, paired) of V-Gen minus R-R3M (ViT); the paper is qualitative: smallest effect of "
          "interest 0.2", 0.2, _intent("v-gen", "r-r3m-vit")),
    Claim("v-gen-intent-over-time", "V-Gen's intent scores track the instruction better than a clock (`time`).",
          "paper l.439", "intent `contrast` of V-Gen minus the `time` scorer (whose contrast is 0 by construction); "
          "smallest effect of interest 0.2", 0.2, _intent("v-gen", "time")),
    Claim("map-over-mean-r-mvp", "MAP pooling >= mean pooling on control (R-MVP).", "paper l.916, l.925",
          _CONTROL.format(a="R-MVP with MAP", b="R-MVP with mean pooling", pa=26.73, pb=9.50), 0.1723,
          _task("control", "success", "r-mvp", "r-mvp-mean")),
    Claim("mean-over-cls-r-mvp", "Mean pooling >= the CLS token on control (R-MVP).", "paper l.916, l.925",
          _CONTROL.format(a="R-MVP with mean pooling", b="R-MVP's CLS token", pa=9.50, pb=7.90), 0.016,
          _task("control", "success", "r-mvp-mean", "r-mvp-cls")),
    Claim("map-over-mean-v-cond", "MAP pooling >= mean pooling on control (V-Cond).", "paper l.916, l.926",
          _CONTROL.format(a="V-Cond with MAP", b="V-Cond with mean pooling", pa=27.33, pb=19.07), 0.0826,
          _task("control", "success", "v-cond", "v-cond-mean")),
    # --- controls: does language reach the model, and can the yardstick see pretraining at all? ---
    Claim("captions-are-used",
          "V-Cond's validation reconstruction is lower with each clip's own caption than with another clip's "
          "(the caption-shuffle control of `language-lowers-reconstruction`).",
          "paper l.811 (the premise of language-conditioned reconstruction)",
          "(shuffled - true) / shuffled validation reconstruction loss, V-Cond trained with every clip reading "
          "another clip's caption (`v-cond-shuffled`: same steps, masks and seed) against V-Cond, per validation "
          "batch (same batches and masks; t-interval over batches); smallest effect of interest 1 %",
          0.01, lambda r: curves.relative_batch_gap(r.val_batches("v-cond"), r.val_batches("v-cond-shuffled")),
          kind="control"),
    Claim("grounded-v-cond-over-init-refer", "Positive control: pretrained V-Cond beats its own initialisation "
          "on refer by selection.", "the premise of paper l.331-333", _SELECT.format(a="V-Cond", b="its own init"),
          0.05, _task("refer", "acc", "v-cond", "v-cond", "init"), kind="control"),
    Claim("grounded-v-cond-over-nolang-refer", "Positive control: V-Cond beats the no-language model on refer "
          "by selection.", "paper l.331-333, l.811", _SELECT.format(a="V-Cond", b="the no-language model"),
          0.05, _task("refer", "acc", "v-cond", "v-cond-nolang"), kind="control"),
    Claim("grounded-v-cond-over-pixels-refer", "Positive control: V-Cond beats the raw-pixel floor on refer "
          "by selection.", "the premise of paper l.331-333",
          _SELECT.format(a="V-Cond", b="the raw-pixel floor (the root pipeline's `pixels` row)"),
          0.05, _task("refer", "acc", "v-cond", "pixels", "baseline"), kind="control"),
    *(Claim(f"{m}-over-init-grasp-{tag}", f"Positive control: pretrained {label} beats its own initialisation on "
            f"grasp {split}.", "the premise of paper l.304-306",
            _FEW.format(split=split, a=label, metric=metric), 0.05, _task("grasp", metric, m, m, "init"), kind="control")
      for m, label in (("v-cond", "V-Cond"), ("r-mvp", "R-MVP"))
      for tag, split, metric in (("few", "with 1/16 of the training images", "probe_top1_pct_1of16"),
                                 ("shift", "under shift (a camera pose and looks no training image has)",
                                  "probe_shift_top1_pct"))),
)
