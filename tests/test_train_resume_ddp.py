"""Resuming mid-epoch gives the losses of an uninterrupted run, bit for bit; two-process DDP (gloo)
ranks see disjoint, equal-sized slices whose union is the epoch."""
import json
import warnings

import lightning as L
import pytest
from lightning.pytorch.callbacks import ModelCheckpoint

from train.datamodule import PretrainData
from train.module import PretrainModule

pytestmark = pytest.mark.filterwarnings("ignore:You're resuming from a checkpoint")


class Record(L.Callback):
    def __init__(self, out=None):
        self.rows, self.out = [], out

    def on_train_batch_end(self, trainer, module, outputs, batch, idx):
        self.rows.append((trainer.current_epoch, trainer.global_step, outputs["loss"].item(),
                          batch["position"].tolist()))

    def on_train_end(self, trainer, module):
        if self.out:
            with open(f"{self.out}/rank{trainer.global_rank}.json", "w") as f:
                json.dump(self.rows, f)


def fit(m, s, name="v-gen", ckpt=None, ckpt_dir=None, max_steps=-1, batch=None, limit=5, **trainer):
    L.seed_everything(0)
    module = PretrainModule(model=name, size="tiny", resolution=64, warmup_epochs=1,
                            **({"optimizer": "adam", "lr": 1e-3} if name.startswith("r-r3m") else {}))
    dm = PretrainData(str(m), str(s), batch_size=batch or (2 if name.startswith("r-r3m") else 4), validate=False,
                      features=False)
    rec = Record(trainer.pop("out", None))
    callbacks = [rec] + ([ModelCheckpoint(dirpath=ckpt_dir, every_n_train_steps=3, save_top_k=-1,
                                          save_on_train_epoch_end=False)] if ckpt_dir else [])
    t = L.Trainer(max_epochs=2, max_steps=max_steps, limit_train_batches=limit, accelerator="cpu", logger=False,
                  enable_checkpointing=bool(ckpt_dir), enable_progress_bar=False, enable_model_summary=False,
                  reload_dataloaders_every_n_epochs=1, use_distributed_sampler=False, deterministic=True,
                  callbacks=callbacks, **trainer)
    t.fit(module, dm, ckpt_path=ckpt)
    return rec.rows


@pytest.mark.parametrize("name", ["v-gen", "r-r3m-vit"])
def test_killed_and_resumed_run_matches_uninterrupted(built, tmp_path, name):
    _, m, s = built
    full = fit(m, s, name)
    assert len(full) == 10
    fit(m, s, name, ckpt_dir=tmp_path, max_steps=4)                 # "killed" after 4 steps
    resumed = fit(m, s, name, ckpt=str(tmp_path / "epoch=0-step=3.ckpt"))
    assert resumed == full[3:], "same examples, same losses (bitwise), from the next unseen example on"


@pytest.mark.slow
def test_ddp_ranks_get_disjoint_equal_slices_that_cover_the_epoch(built, tmp_path):
    _, m, s = built
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit(m, s, "v-cond", strategy="ddp_spawn", devices=2, num_nodes=1, out=str(tmp_path), batch=5, limit=None,
            limit_val_batches=0)
    ranks = [json.loads((tmp_path / f"rank{r}.json").read_text()) for r in range(2)]
    for epoch in (0, 1):                   # 10 clips x 5 frames = 50 examples = 2 ranks x 5 batches x 5
        seen = [[p for e, _, _, pos in rows if e == epoch for p in pos] for rows in ranks]
        assert len(seen[0]) == len(seen[1]) == 25
        assert not set(seen[0]) & set(seen[1])
        assert sorted(seen[0] + seen[1]) == list(range(50)), "the union over ranks is the epoch"
