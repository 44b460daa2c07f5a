"""The LightningDataModule over the frozen shards: one epoch index file per training epoch.

Resuming: `state_dict()` (saved in every checkpoint) records the epoch, how many examples each rank
has consumed and whether the epoch was finished; after `load_state_dict()` the training loader of
the resumed epoch starts at the next unseen example (of the next epoch, for a finished one).
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Literal

import lightning as L
from torch.utils.data import DataLoader

from pipeline.index import epoch_name, frame_rule_of
from pipeline.manifest import index_dir, preprocess_of
from pipeline.reader import EpochIndex, FrameStore

from .data import Captions, EpochDataset, EpochSampler, Transform
from .features import check_features
from .needs import DataNeeds, RunError


class PretrainData(L.LightningDataModule):
    def __init__(self, manifests: str = "manifests", shards: str = "shards", batch_size: int = 8,
                 num_workers: int | None = 0, features: bool = True, validate: bool = True, seed: int = 0,
                 frame_rule: Literal["paper", "reference"] | None = None, preprocess: Literal["v2", "v1"] | None = None,
                 pin_memory: bool | None = None, persistent_workers: bool = True, shuffle_captions: int | None = None):
        """What the model determines (example kind, alpha, resolution, captions, pixel scaling) comes
        from `connect()`, which the training module calls in its `setup`.

        Args:
            manifests: the manifests folder (index/, frames.parquet, captions.parquet, language/)
            shards: the frame shards folder
            batch_size: examples per batch and device
            num_workers: DataLoader worker processes; null: the CPUs per device, less one (at most 16)
            features: read the frozen LM's cached features (`pipeline embed`) instead of running it
            validate: run the validation epoch (index/validation.parquet)
            seed: seed of the per-example patch-masking draws, with (epoch, position)
            frame_rule: the frame rule the index must have been drawn with (paper | reference; null: either)
            preprocess: the frame preprocessing the shards must hold (v2 | v1; null: either)
            pin_memory: page-locked batches for faster host-to-GPU copies; null: on when training on a GPU
            persistent_workers: keep the worker processes from one epoch to the next (one loader serves
                every epoch, switching its index file); applies when num_workers > 0
            shuffle_captions: a seed: every clip reads another clip's caption (a derangement drawn from
                it, train and validation alike), the control that tells whether a model uses what its
                caption says; null: each clip its own caption
        """
        super().__init__()
        self.save_hyperparameters()
        self.needs: DataNeeds | None = None
        self._resume: tuple[int, int] | None = None     # (epoch, examples consumed per rank)
        self._shared: tuple[FrameStore, Captions | None] | None = None   # built once, for every epoch and worker
        self._loaders: dict[bool, DataLoader] = {}       # train / validation, kept for the whole fit

    def connect(self, needs: DataNeeds) -> None:
        self.needs, self._shared, self._loaders = needs, None, {}
        self.transform = Transform(needs.resolution, needs.normalize)
        manifests = Path(self.hparams.manifests)
        if self.use_features:
            check_features(manifests, needs)
        rule, pre = self.hparams.frame_rule, self.hparams.preprocess
        if rule is not None and (made := frame_rule_of(manifests)) != rule:
            raise RunError(f"{index_dir(manifests)} was drawn with the {made!r} frame rule, the recipe needs "
                           f"{rule!r}: rebuild it with `python -m pipeline index --mode {rule}` (index.mode in "
                           f"params.yaml)")
        if pre is not None and (made := preprocess_of(manifests)["preprocess"]) != pre:
            raise RunError(f"{self.hparams.shards} holds {made!r}-preprocessed frames, the recipe needs {pre!r}: "
                           f"decode again with `python -m pipeline decode --preprocess {pre}` (decode.preprocess "
                           f"in params.yaml)")

    @property
    def use_features(self) -> bool:
        return bool(self.hparams.features and self.needs.features)

    def _need(self) -> DataNeeds:
        if self.needs is None:
            raise RunError("PretrainData has no model settings: call connect(module.data_needs) (the training "
                           "module does so in its setup)")
        return self.needs

    def _check_epoch(self, epoch: int) -> None:
        index = index_dir(Path(self.hparams.manifests)) / epoch_name(epoch)
        if not index.is_file():
            raise RunError(f"{index} is missing: the index stage wrote fewer epochs than training asks "
                           f"for (raise index.epochs in params.yaml or lower trainer.max_epochs)")

    def _dataset(self, epoch: int) -> EpochDataset:
        h, n = self.hparams, self._need()
        self._check_epoch(epoch)
        if self._shared is None:
            self._shared = (FrameStore(h.manifests, h.shards),
                            Captions(Path(h.manifests), self.use_features, h.shuffle_captions) if n.captions else None)
        store, captions = self._shared
        return EpochDataset(h.manifests, h.shards, epoch, n.kind, self.transform, n.captions,
                            self.use_features, n.alpha, n.n_patches, h.seed, store=store, captions=captions)

    def workers(self) -> int:
        if self.hparams.num_workers is not None:
            return self.hparams.num_workers
        t = self.trainer
        local = t.num_devices if t is not None else 1
        return max(0, min(16, len(os.sched_getaffinity(0)) // max(1, local) - 1))

    def _loader(self, epoch: int, train: bool, start: int = 0) -> DataLoader:
        """The loader of `epoch` from example `start`: built once per fit and split, then moved to each
        new epoch, so persistent workers live through the fit."""
        if train in self._loaders:
            self._check_epoch(epoch)
            loader = self._loaders[train]
            loader.sampler.move_to(epoch, start)
            return loader
        ds, t = self._dataset(epoch), self.trainer
        rank, world = (t.global_rank, t.world_size) if t is not None else (0, 1)
        if train and len(ds) // world < self.hparams.batch_size:
            raise RunError(f"epoch {epoch} has {len(ds)} {self.needs.kind} examples ({len(ds) // world} per "
                           f"rank), fewer than data.batch_size={self.hparams.batch_size}: not one full batch "
                           f"(the last partial batch is dropped); lower the batch size or use more clips")
        pin = self.hparams.pin_memory
        if pin is None:
            pin = t is not None and t.strategy.root_device.type == "cuda"
        workers = self.workers()
        loader = DataLoader(ds, batch_size=self.hparams.batch_size,
                            sampler=EpochSampler(len(ds), rank, world, start, epoch=epoch),
                            num_workers=workers, drop_last=train, pin_memory=pin,
                            persistent_workers=self.hparams.persistent_workers and workers > 0)
        self._loaders[train] = loader
        return loader

    def train_dataloader(self) -> DataLoader:
        epoch = self.trainer.current_epoch if self.trainer else 0
        start = 0
        if self._resume is not None and self._resume[0] == epoch:
            start, self._resume = self._resume[1], None
        return self._loader(epoch, train=True, start=start)

    def epoch_length(self) -> int:
        """Examples of this kind in one epoch (every epoch file has the same count)."""
        return EpochIndex(self.hparams.manifests, 0).count(self._need().kind)

    def state_dict(self) -> dict:
        t = self.trainer
        if t is None:
            return {"epoch": 0, "consumed": 0, "finished": False}
        # checkpoints are written from on_train_batch_end (after "processed" counts the batch) or at the
        # epoch's end; an epoch is finished once its last batch is processed
        done = t.fit_loop.epoch_loop.batch_progress.current.processed
        return {"epoch": t.current_epoch, "consumed": done * self.hparams.batch_size,
                "finished": done >= t.num_training_batches}

    def load_state_dict(self, state: dict) -> None:
        """Resume at the next unseen example, or at the next epoch's first when the epoch was finished
        (end-of-epoch checkpoints and last.ckpt)."""
        epoch, consumed = state["epoch"], state["consumed"]
        self._resume = (epoch + 1, 0) if state.get("finished") else (epoch, consumed)

    def val_dataloader(self):
        return self._loader(-1, train=False) if self.hparams.validate else []
