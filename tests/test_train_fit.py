"""Pretraining through Lightning: every model fits a few steps on tiny shards; configs parse."""
from pathlib import Path

import lightning as L
import pytest
import torch

import models
from pipeline.embed import embed
from train.__main__ import main as cli
from train.datamodule import PretrainData
from train.module import PretrainModule
from train.needs import RunError

CONFIGS = sorted(c for c in (Path(__file__).resolve().parents[1] / "train" / "configs").rglob("*.yaml")
                 if c.name != "base.yaml")
MODELS = ["r-m3ae", "r-mvp", "r-r3m-rn50", "r-r3m-vit", "v-cond", "v-cond-nolang", "v-dual", "v-gen"]


@pytest.fixture(scope="module")
def data(built):
    _, m, s = built
    embed(m)
    return m, s


@pytest.mark.parametrize("name", MODELS)
def test_every_model_fits_a_few_steps_and_exports(data, name, tmp_path):
    m, s = data
    opt = {"optimizer": "adam", "lr": 1e-4, "weight_decay": 0.0} if name.startswith("r-r3m") else {}
    module = PretrainModule(model=name, size="tiny", resolution=64, warmup_epochs=1,
                            export_dir=str(tmp_path / "export"), **opt)
    dm = PretrainData(str(m), str(s), batch_size=4)
    trainer = L.Trainer(max_epochs=1, limit_train_batches=3, limit_val_batches=1, accelerator="cpu",
                        logger=False, enable_checkpointing=False, enable_progress_bar=False,
                        reload_dataloaders_every_n_epochs=1, use_distributed_sampler=False, deterministic=True)
    trainer.fit(module, dm)
    logged = trainer.logged_metrics
    assert torch.isfinite(logged["train/loss_epoch"]) and "val/loss" in logged and "train/lr" in logged
    exported, _ = models.load(tmp_path / "export")
    assert type(exported).__name__ == type(module.net).__name__


@pytest.mark.slow
def test_compiled_blocks_fit_like_eager_ones(data):
    """`compile: true` (the paper recipes) inside Lightning's deterministic mode: the same losses."""
    m, s = data
    losses = []
    for compile in (False, True):
        L.seed_everything(3)
        module = PretrainModule(model="v-cond", size="tiny", resolution=64, warmup_epochs=1, compile=compile)
        trainer = L.Trainer(max_epochs=1, limit_train_batches=2, limit_val_batches=0, accelerator="cpu",
                            logger=False, enable_checkpointing=False, enable_progress_bar=False,
                            reload_dataloaders_every_n_epochs=1, use_distributed_sampler=False,
                            deterministic=True)
        trainer.fit(module, PretrainData(str(m), str(s), batch_size=4))
        losses.append(trainer.logged_metrics["train/loss_epoch"].item())
    assert losses[1] == pytest.approx(losses[0], abs=1e-5)


@pytest.mark.parametrize("config", CONFIGS, ids=[f"{c.parent.name}/{c.stem}" for c in CONFIGS])
def test_configs_parse_with_print_config(config, capsys):
    with pytest.raises(SystemExit) as e:
        cli(["fit", "--config", str(config), "--print_config"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    # claims/ probes and the caption-shuffle control are v-cond runs
    model = "v-cond" if config.stem.startswith("probe-") or config.stem == "v-cond-shuffled" else config.stem
    assert f"model: {model}" in out and "max_epochs" in out
    if config.stem == "v-cond-shuffled":
        assert "shuffle_captions: 1" in out
    family = "" if config.parent.name == "configs" else config.parent.name + "/"
    assert f"default_root_dir: runs/{family}{config.stem}" in out          # each recipe has its own run folder


@pytest.mark.parametrize("name", ["v-cond", "v-gen", "r-r3m-vit", "r-m3ae"])
def test_loss_of_a_repeated_batch_goes_down(data, name):
    m, s = data
    opt = {"optimizer": "adam", "lr": 1e-3, "weight_decay": 0.0} if name.startswith("r-r3m") else {"base_lr": 0.3}
    module = PretrainModule(model=name, size="tiny", resolution=64, warmup_epochs=0.01, **opt)
    dm = PretrainData(str(m), str(s), batch_size=4, validate=False)
    losses = []

    class Record(L.Callback):
        def on_train_batch_end(self, trainer, module, outputs, batch, idx):
            losses.append(outputs["loss"].item())

    trainer = L.Trainer(max_epochs=12, overfit_batches=1, accelerator="cpu", logger=False, enable_checkpointing=False,
                        enable_progress_bar=False, enable_model_summary=False, use_distributed_sampler=False,
                        reload_dataloaders_every_n_epochs=0, callbacks=[Record()])
    trainer.fit(module, dm)
    first, last = sum(losses[:4]) / 4, sum(losses[-4:]) / 4      # R3M's negatives vary step to step
    assert len(losses) == 12 and last < 0.97 * first, losses


def test_an_epoch_smaller_than_one_batch_is_an_error(data):
    """drop_last would leave no batch at all: say so instead of training on nothing."""
    m, s = data
    dm = PretrainData(str(m), str(s), batch_size=10_000, validate=False)
    dm.connect(PretrainModule(model="v-cond", size="tiny", resolution=64).data_needs)
    with pytest.raises(RunError, match="fewer than data.batch_size=10000"):
        dm.train_dataloader()


def test_persistent_workers_serve_every_epoch_as_fresh_loaders_would(data, monkeypatch):
    """One loader through a 3-epoch fit with 2 persistent workers: its workers start once (once for
    validation), and every epoch's batches are that epoch's index in order, as per-epoch loaders give."""
    from torch.utils.data import dataloader
    m, s = data
    started, seen = [], []
    original = dataloader._MultiProcessingDataLoaderIter.__init__

    def counting(self, loader):
        started.append(loader)
        original(self, loader)

    monkeypatch.setattr(dataloader._MultiProcessingDataLoaderIter, "__init__", counting)

    class Record(L.Callback):
        def on_train_batch_end(self, trainer, module, outputs, batch, idx):
            seen.append((int(batch["epoch"][0]), batch["position"].tolist()))

    module = PretrainModule(model="v-cond", size="tiny", resolution=64, warmup_epochs=1)
    dm = PretrainData(str(m), str(s), batch_size=4, num_workers=2)
    trainer = L.Trainer(max_epochs=3, limit_val_batches=1, accelerator="cpu", logger=False,
                        enable_checkpointing=False, enable_progress_bar=False, callbacks=[Record()],
                        reload_dataloaders_every_n_epochs=1, use_distributed_sampler=False, deterministic=True)
    trainer.fit(module, dm)
    assert len(started) == 2 and started[0] is not started[1]            # train and validation, once each
    fresh = PretrainData(str(m), str(s), batch_size=4, num_workers=0)
    fresh.connect(module.data_needs)
    for epoch in range(3):
        ds = fresh._dataset(epoch)
        want = [list(range(i, i + 4)) for i in range(0, len(ds) - len(ds) % 4, 4)]
        assert [p for e, p in seen if e == epoch] == want
        switched = dm._loaders[True].dataset[(epoch, 1)]                  # the kept dataset, moved to the epoch
        assert torch.equal(switched["frames"], ds[1]["frames"]) and int(switched["epoch"]) == epoch
