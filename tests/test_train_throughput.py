"""Throughput logging (train/throughput.py): the FLOPs of a step are counted without changing the
run, and examples/s, tokens/s and TFLOP/s reach the TensorBoard-like loggers but never the CSV."""
import copy

import lightning as L
import pytest
import torch
from lightning.pytorch.loggers import CSVLogger, Logger
from torch.utils.data import DataLoader
from torch.utils.flop_counter import FlopCounterMode

from pipeline.embed import embed
from train.datamodule import PretrainData
from train.module import PretrainModule
from train.throughput import Throughput, step_flops, tokens

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


@pytest.fixture(scope="module")
def data(built):
    _, m, s = built
    embed(m)
    return m, s


def first_batch(module, m, s):
    dm = PretrainData(str(m), str(s), batch_size=4)
    dm.connect(module.data_needs)
    return next(iter(DataLoader(dm._dataset(0), batch_size=4)))


@pytest.mark.parametrize("name", ["v-cond", "r-r3m-rn50"])
def test_step_flops_count_forward_and_backward_and_leave_no_trace(data, name):
    torch.manual_seed(0)
    module = PretrainModule(model=name, size="tiny", resolution=64)
    net, batch = module.net, first_batch(module, *data)
    with torch.no_grad(), FlopCounterMode(display=False) as fwd:
        net(batch, generator=torch.Generator().manual_seed(0))
    before = copy.deepcopy(net.state_dict())
    total = step_flops(net, batch)
    assert 2.0 * fwd.get_total_flops() < total <= 3.0 * fwd.get_total_flops()   # backward: up to 2x the forward
    after = net.state_dict()
    assert all(torch.equal(before[k], after[k]) for k in before)               # batch-norm statistics put back
    assert all(p.grad is None for p in net.parameters())


class Memory(Logger):
    name, version = "memory", "0"

    def __init__(self):
        super().__init__()
        self.rows = []

    def log_metrics(self, metrics, step=None):
        self.rows.append(dict(metrics))

    def log_hyperparams(self, *args, **kwargs):
        pass


def test_throughput_reaches_tensorboard_like_loggers_and_not_the_csv(data, tmp_path):
    m, s = data
    module = PretrainModule(model="v-cond", size="tiny", resolution=64, warmup_epochs=1)
    memory, csv = Memory(), CSVLogger(tmp_path, name="csv", version="")
    trainer = L.Trainer(max_epochs=1, limit_train_batches=6, limit_val_batches=0, accelerator="cpu",
                        logger=[csv, memory], callbacks=[Throughput(patch=16, window_size=2)], log_every_n_steps=1,
                        enable_checkpointing=False, enable_progress_bar=False, reload_dataloaders_every_n_epochs=1,
                        use_distributed_sampler=False, deterministic=True)
    trainer.fit(module, PretrainData(str(m), str(s), batch_size=4))
    rates = [r for r in memory.rows if "train/tflops_per_s" in r]
    assert rates and all(r["train/examples_per_s"] > 0 and r["train/tokens_per_s"] > r["train/examples_per_s"]
                         for r in rates)
    assert "train/mfu" not in rates[0]                              # no peak is known for a CPU
    assert module.flops_per_batch > 0
    header = (tmp_path / "csv" / "metrics.csv").read_text().splitlines()[0]
    assert "train/loss_step" in header and "per_s" not in header and "mfu" not in header


def test_tokens_count_every_frame_patch_and_caption_token():
    batch = {"frames": torch.zeros(2, 3, 3, 64, 64), "input_ids": torch.zeros(2, 20, dtype=torch.long)}
    assert tokens(batch, 16) == 2 * 3 * 16 + 40
