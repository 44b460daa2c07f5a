"""The LightningModule that pretrains any `models/` network: optimiser, schedule, logging, export.

It holds no model code: `model` names a preset (`models.preset`) and every loss term the network
returns is logged. The learning rate follows the reference: base_lr x effective batch / 256, linear
warm-up then cosine decay, set after every optimiser step from the fractional epoch (the first step
uses the warm-up's first value, not 0 as in the reference).
"""
from __future__ import annotations

from pathlib import Path
from typing import Literal

import lightning as L
import torch

import models
import models.config
from pipeline.io import write_json
from .needs import DataNeeds, RunError, data_needs
from .optim import make_optimizer, param_groups, scaled_lr, warmup_cosine


class PretrainModule(L.LightningModule):
    def __init__(self, model: str = "v-cond", base_lr: float = 1.5e-4, min_lr: float = 0.0, lr: float | None = None,
                 warmup_epochs: float = 20, weight_decay: float = 0.05, betas: tuple[float, float] = (0.9, 0.95),
                 optimizer: Literal["adamw", "adam"] = "adamw", schedule: Literal["cosine", "constant"] = "cosine",
                 decay_tokens: bool = False,
                 effective_batch: int | None = None, export_dir: str | None = None, metrics_file: str | None = None,
                 seed: int = 0, compile: bool = False, export_init: bool = False,
                 matmul_precision: Literal["highest", "high", "medium"] = "highest", **config):
        """Every `ModelConfig` field can override the preset (`config`; LightningCLI `--model.mask_ratio 0.5`);
        the exported config.json records the result. The schedule's length is trainer.max_epochs.

        Args:
            model: the preset (v-cond, v-dual, v-gen, v-cond-nolang, v-cond-base, r-mvp, r-r3m-vit, r-r3m-rn50, r-m3ae)
            base_lr: learning rate per 256 examples; the peak is base_lr x effective batch / 256
            min_lr: the cosine schedule's floor
            lr: the peak learning rate itself, overriding base_lr (R3M: 1e-4)
            warmup_epochs: linear warm-up length in (fractional) epochs
            weight_decay: AdamW weight decay on >= 2-D weights (Adam for R3M: 0)
            betas: Adam(W) betas
            optimizer: adamw (decay grouping as the reference) or adam
            schedule: cosine (warm-up then cosine decay) or constant
            decay_tokens: also decay learned tokens and frame embeddings (the reference's released runs)
            effective_batch: the batch the lr scales with (default: batch x devices x accumulation)
            export_dir: where the final weights go in the models.load format (the CLI: <root>/export)
            metrics_file: the final losses as JSON (the CLI: <root>/metrics.json, a DVC metric)
            seed: seed of the model-side randomness (R3M negatives, M3AE text masks), with the step
            compile: torch.compile every transformer block (needs a C++ compiler on CPU; 10-25 % off a ViT-S step)
            export_init: also export the weights before the first step to init/ beside the export (the
                model's own random initialisation, a baseline; results/claims)
            matmul_precision: torch.set_float32_matmul_precision; high lets fp32 products use TF32 on GPUs
        """
        super().__init__()
        self.save_hyperparameters()
        try:
            self.cfg = models.config.overridden(model, models.config.Overrides(**config))
        except ValueError as e:                 # an unknown preset or an invalid field value: the CLI's one line
            raise RunError(f"--model.model {model}: {e}") from None
        self.net = models.build(self.cfg)
        if compile:
            models.compile_blocks(self.net)
        self.flops_per_batch: int | None = None     # train/throughput.py counts them on the first batch
        self.steps_this_fit = 0

    @property
    def data_needs(self) -> DataNeeds:
        lm = getattr(self.net, "lm", None)
        return data_needs(self.cfg, lm.dim if lm is not None else None)

    def setup(self, stage: str) -> None:
        """The data module reads what this model needs (kind, alpha, resolution, language, ...)."""
        torch.set_float32_matmul_precision(self.hparams.matmul_precision)
        dm = self.trainer.datamodule if self.trainer is not None else None
        if hasattr(dm, "connect"):
            dm.connect(self.data_needs)
        self.steps_this_fit = 0
        h = self.hparams               # setup runs before a checkpoint's weights are restored: these are the initial ones
        if stage == "fit" and h.export_init and h.export_dir and (self.trainer is None or self.trainer.is_global_zero):
            models.save(self.net, Path(h.export_dir).with_name("init"))

    def forward(self, batch: dict) -> dict[str, torch.Tensor]:
        return self.net(batch)

    def _log_terms(self, out: dict, stage: str, batch_size: int) -> None:
        for k, v in out.items():
            self.log(f"{stage}/{k}", v.detach().float(), on_step=stage == "train", on_epoch=True,
                     batch_size=batch_size, sync_dist=stage == "val", prog_bar=k == "loss")

    def _generator(self) -> torch.Generator:
        """Model-side randomness (R3M negatives, M3AE text masks) from (seed, step): resumable."""
        return torch.Generator().manual_seed(self.hparams.seed * 1_000_003 + self.global_step)

    def training_step(self, batch: dict, batch_idx: int) -> torch.Tensor:
        out = self.net(batch, generator=self._generator())
        self.steps_this_fit += 1
        n = batch["frames"].shape[0]
        self._log_terms(out, "train", n)
        self.log("train/lr", self.optimizers().param_groups[0]["lr"], on_step=True, on_epoch=False)
        return out["loss"]

    def on_validation_epoch_start(self) -> None:
        self.val_batches: dict[str, list[float]] = {}

    def validation_step(self, batch: dict, batch_idx: int) -> None:
        g = torch.Generator().manual_seed(self.hparams.seed * 1_000_003 - 1 - batch_idx)
        out = self.net(batch, generator=g)
        self._log_terms(out, "val", batch["frames"].shape[0])
        for k in ("recon", "lm", "mlm"):     # per batch: every model sees the same batches and masks, so
            if k in out:                      # two runs' validation losses pair batch by batch (claims)
                self.val_batches.setdefault(k, []).append(round(float(out[k]), 6))

    def _effective_batch(self) -> int:
        if self.hparams.effective_batch:
            return self.hparams.effective_batch
        dm = self.trainer.datamodule
        return dm.hparams.batch_size * self.trainer.world_size * self.trainer.accumulate_grad_batches

    def _steps_per_epoch(self) -> int:
        """Optimiser steps in one epoch, from the data (not from max_steps, so a run cut short or
        resumed follows the same schedule)."""
        t, dm = self.trainer, self.trainer.datamodule
        n = dm.epoch_length() // (dm.hparams.batch_size * t.world_size)
        lim = t.limit_train_batches
        n = min(n, lim) if isinstance(lim, int) else int(n * lim)
        return max(1, n // t.accumulate_grad_batches)

    def configure_optimizers(self):
        h = self.hparams
        peak = h.lr if h.lr is not None else scaled_lr(h.base_lr, self._effective_batch())
        params = (param_groups(self.net, h.weight_decay, h.decay_tokens) if h.optimizer == "adamw"
                  else [p for p in self.net.parameters() if p.requires_grad])
        opt = make_optimizer(params, h.optimizer, peak, h.betas)
        steps_per_epoch, epochs = self._steps_per_epoch(), self.trainer.max_epochs
        if h.schedule != "constant" and (epochs is None or epochs < 1):
            raise RunError(f"the {h.schedule} schedule runs over trainer.max_epochs, which is {epochs}: set it")

        def factor(step: int) -> float:
            if h.schedule == "constant":
                return 1.0
            t = (step + 1) / steps_per_epoch
            return warmup_cosine(t, h.warmup_epochs, epochs, peak, h.min_lr) / peak

        sched = torch.optim.lr_scheduler.LambdaLR(opt, factor)
        return {"optimizer": opt, "lr_scheduler": {"scheduler": sched, "interval": "step"}}

    def on_train_end(self) -> None:
        """Export the final weights in the `models.load` format and the final epoch losses (DVC metrics)."""
        if not self.trainer.is_global_zero:
            return
        if self.hparams.export_dir:
            models.save(self.net, Path(self.hparams.export_dir))
        if self.hparams.metrics_file:
            final = {k: round(float(v), 6) for k, v in sorted(self.trainer.callback_metrics.items())
                     if k.endswith("_epoch") or k.startswith("val/")}
            path = Path(self.hparams.metrics_file)
            path.parent.mkdir(parents=True, exist_ok=True)
            batches = {f"val_batches/{k}": v for k, v in getattr(self, "val_batches", {}).items()}
            write_json(path, {"model": self.hparams.model, "epochs": self.trainer.current_epoch,
                              "steps": self.global_step, **final, **batches}, sort_keys=False)
