"""One source of truth for a run: every ModelConfig field is a `--model.<field>` option that reaches
the network, the export and the data; cached features and data records are checked against the
recipe; resuming from any checkpoint exports the uninterrupted run's bytes; a fit that trains
nothing is an error."""
from __future__ import annotations

import dataclasses
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from models.config import ModelConfig
from pipeline.embed import embed
from pipeline.reader import EpochIndex
from train.cli import PretrainCLI, main, with_bases
from train.datamodule import PretrainData
from train.module import PretrainModule
from train.needs import RunError

REPO = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


@pytest.fixture(scope="module")
def data(built):
    _, m, s = built
    embed(m)
    return m, s


def args(m, s, root, recipe="v-cond", *extra):
    return ["fit", "--config", str(REPO / "train" / "configs" / f"{recipe}.yaml"), "--data.manifests", str(m),
            "--data.shards", str(s), "--model.resolution", "64", "--data.batch_size", "4",
            "--trainer.default_root_dir", str(root), "--trainer.enable_progress_bar", "false",
            "--trainer.enable_model_summary", "false", *extra]


def instantiate(argv):
    return PretrainCLI(PretrainModule, PretrainData, args=with_bases(argv[1:]), run=False)   # no subcommand


def test_every_model_config_field_is_a_cli_option(data, tmp_path, capsys):
    m, s = data
    with pytest.raises(SystemExit):
        main(args(m, s, tmp_path, "v-cond", "--print_config"))
    printed = capsys.readouterr().out
    model = printed[printed.index("\nmodel:"):printed.index("\ndata:")]
    missing = [f.name for f in dataclasses.fields(ModelConfig) if f"\n  {f.name}:" not in model]
    assert not missing


def test_mask_ratio_reaches_the_network_and_the_export(data, tmp_path, monkeypatch):
    m, s = data
    seen = []
    encoder = PretrainModule.setup

    def spy(self, stage):                 # record how many patch tokens per frame the encoder sees
        encoder(self, stage)
        inner = self.net.forward_encoder
        self.net.forward_encoder = lambda patches, *a: (seen.append(patches.shape[2]), inner(patches, *a))[1]

    monkeypatch.setattr(PretrainModule, "setup", spy)
    main(args(m, s, tmp_path, "v-cond", "--model.mask_ratio", "0.5", "--trainer.max_steps", "2"))
    config = json.loads((tmp_path / "export" / "config.json").read_text())["config"]
    assert config["mask_ratio"] == 0.5 and config["size"] == "tiny"
    assert seen and set(seen[:2]) == {(64 // 16) ** 2 // 2}, "half of the 16 patches stay visible"


def test_alpha_reaches_the_export_and_the_generate_gating(data, tmp_path):
    m, s = data
    cli = instantiate(args(m, s, tmp_path, "v-gen", "--model.alpha", "0.3"))
    assert cli.model.cfg.alpha == 0.3 and cli.model.cfg.frames == 2
    cli.datamodule.connect(cli.model.data_needs)
    ds, index = cli.datamodule._dataset(0), EpochIndex(m, 0)
    gen = [bool(ds[k]["generate"]) for k in range(len(ds))]
    assert gen == [index.example("pair", k).u < 0.3 for k in range(len(ds))]
    assert 0 < sum(gen) < len(gen)


@pytest.mark.parametrize("name, kind, captions, normalize", [
    ("v-cond", "single", True, "imagenet"), ("v-gen", "pair", True, "imagenet"),
    ("v-cond-nolang", "single", False, "imagenet"), ("r-mvp", "single", False, "imagenet"),
    ("r-r3m-vit", "quintet", True, "none"), ("r-m3ae", "single", True, "imagenet")])
def test_the_data_follows_the_model(name, kind, captions, normalize):
    needs = PretrainModule(model=name, size="tiny", resolution=64).data_needs
    assert (needs.kind, needs.captions, needs.normalize, needs.resolution, needs.n_patches) == \
        (kind, captions, normalize, 64, 16)
    assert needs.features == (captions and name != "r-m3ae")
    assert PretrainModule(model="v-cond", size="tiny", frames=2).data_needs.kind == "pair"


def test_features_of_another_language_model_stop_the_run_before_a_step(built, tmp_path, capsys):
    _, m, s = built
    other = tmp_path / "manifests"
    shutil.copytree(m, other)
    embed(other, language="random")                 # a 32-d random BERT, not the recipe's MiniLM
    with pytest.raises(SystemExit) as e:
        main(args(other, s, tmp_path / "run"))
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert e.value.code == 2 and "'random' (32-d" in err and "'minilm' (384-d" in err
    assert "python -m pipeline embed" in err and "--language minilm" in err
    assert not (tmp_path / "run" / "checkpoints").exists()


def test_released_recipes_refuse_data_drawn_another_way(data, tmp_path, capsys):
    m, s = data
    with pytest.raises(SystemExit) as e:
        main(args(m, s, tmp_path, "v-cond", "--data.frame_rule", "reference", "--trainer.max_steps", "1"))
    assert e.value.code == 2 and "'paper' frame rule, the recipe needs 'reference'" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        main(args(m, s, tmp_path, "v-cond", "--data.preprocess", "v1", "--trainer.max_steps", "1"))
    assert e.value.code == 2 and "'v2'-preprocessed frames, the recipe needs 'v1'" in capsys.readouterr().err


def test_recipes_are_read_over_their_folder_base():
    r = str(REPO / "train/configs/paper/v-gen.yaml")
    assert with_bases(["fit", "--config", r, "--x", "1"]) == \
        ["fit", "--config", str(REPO / "train/configs/paper/base.yaml"), "--config", r, "--x", "1"]
    base = str(REPO / "train/configs/base.yaml")
    assert with_bases(["fit", f"--config={base}"]) == ["fit", "--config", base]


def export_bytes(root: Path) -> bytes:
    return (root / "export" / "model.safetensors").read_bytes()


def test_resume_from_an_end_of_epoch_checkpoint_exports_the_same_bytes(data, tmp_path, capsys):
    m, s = data
    main(args(m, s, tmp_path / "full"))
    main(args(m, s, tmp_path / "resumed", "v-cond", "--ckpt_path", str(tmp_path / "full/checkpoints/epoch=0-step=12.ckpt")))
    assert export_bytes(tmp_path / "resumed") == export_bytes(tmp_path / "full")
    done = json.loads((tmp_path / "full/metrics.json").read_text())
    assert json.loads((tmp_path / "resumed/metrics.json").read_text()) == done
    with pytest.raises(SystemExit) as e:             # last.ckpt of a finished run: nothing left to train
        main(args(m, s, tmp_path / "again", "v-cond", "--ckpt_path", str(tmp_path / "full/checkpoints/last.ckpt")))
    assert e.value.code == 2 and "without training a step" in capsys.readouterr().err


@pytest.mark.slow
def test_a_run_killed_after_its_first_checkpoint_resumes_from_last_ckpt(data, tmp_path):
    """SIGKILL while the second epoch runs (slowed by a callback that changes nothing else), then
    `--ckpt_path last.ckpt`: the uninterrupted run's bytes. Every run is its own process, as a user's
    would be (thread settings, and so the float sums, are a process's)."""
    m, s = data
    env = {**os.environ, "PYTHONPATH": f"{REPO}{os.pathsep}{Path(__file__).parent}"}
    cli = [sys.executable, "-m", "train"]
    slow = ["--trainer.callbacks+=slow_callback.SlowSecondEpoch"]
    proc = subprocess.Popen([*cli, *args(m, s, tmp_path / "killed", "v-cond", *slow)], cwd=REPO, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    last = tmp_path / "killed/checkpoints/last.ckpt"
    deadline = time.time() + 120
    while not last.exists() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.05)
    time.sleep(1.0)                                   # let the checkpoint finish writing
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL and not (tmp_path / "killed/export").exists()
    for argv in (args(m, s, tmp_path / "full"), args(m, s, tmp_path / "killed", "v-cond", "--ckpt_path", str(last))):
        subprocess.run([*cli, *argv], cwd=REPO, env=env, check=True, capture_output=True)
    assert export_bytes(tmp_path / "killed") == export_bytes(tmp_path / "full")


def test_the_schedule_needs_an_epoch_count(data, tmp_path, capsys):
    m, s = data
    with pytest.raises(SystemExit) as e:
        main(args(m, s, tmp_path, "v-cond", "--trainer.max_epochs", "-1", "--trainer.max_steps", "3"))
    assert e.value.code == 2 and "trainer.max_epochs" in capsys.readouterr().err


def test_connect_is_required_before_data_is_read(data):
    m, s = data
    with pytest.raises(RunError, match="connect"):
        PretrainData(str(m), str(s)).train_dataloader()


def test_export_init_keeps_the_weights_before_the_first_step_also_on_resume(data, tmp_path):
    import lightning as L
    import torch

    import models
    m, s = data
    main(args(m, s, tmp_path / "full", "v-cond", "--model.export_init", "true"))
    init, _ = models.load(tmp_path / "full" / "init")
    L.seed_everything(21)                           # the recipe's seed_everything, then the module is built
    fresh = PretrainModule(model="v-cond", size="tiny", resolution=64).net.state_dict()
    assert all(torch.equal(v, fresh[k]) for k, v in init.state_dict().items())
    trained, _ = models.load(tmp_path / "full" / "export")
    assert not all(torch.equal(v, init.state_dict()[k]) for k, v in trained.state_dict().items())
    main(args(m, s, tmp_path / "resumed", "v-cond", "--model.export_init", "true",
              "--ckpt_path", str(tmp_path / "full/checkpoints/epoch=0-step=12.ckpt")))
    assert (tmp_path / "resumed/init/model.safetensors").read_bytes() == (tmp_path / "full/init/model.safetensors").read_bytes()
