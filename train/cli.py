"""`python -m train fit --config train/configs/<family>/<model>.yaml`: LightningCLI over
`PretrainModule` and `PretrainData`, with the conventions that keep a recipe a few lines:

- a recipe is read over the `base.yaml` of its folder (given first, so the recipe and the command
  line override it);
- `trainer.default_root_dir` is the run folder: the CSV and TensorBoard logs, the checkpoints
  (`checkpoints/`, step-based ones in `checkpoints/steps/`), the export and `metrics.json` go there
  unless a recipe names them;
- a fit that trains no step or writes no export is an error (exit 2), as is any `RunError`.
"""
from __future__ import annotations

import logging
import sys
import warnings
from pathlib import Path

from lightning.pytorch.callbacks import ModelCheckpoint
from lightning.pytorch.cli import LightningCLI
from lightning.pytorch.loggers import CSVLogger, TensorBoardLogger

from .datamodule import PretrainData
from .module import PretrainModule
from .needs import RunError
from .summary import Summary
from .throughput import Throughput

BASE = "base.yaml"
DEFAULTS = {"reload_dataloaders_every_n_epochs": 1, "use_distributed_sampler": False, "accelerator": "cpu",
            "devices": 1, "deterministic": True, "enable_model_summary": False}   # train/summary.py prints ours


class _NoTip(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        return not str(record.msg).startswith("💡 Tip")


def quiet() -> None:
    """Silence what a user cannot act on: Lightning's advert for its cloud logger, its use of a
    pytree API torch deprecates, and its eval-mode warning (the frozen language model is meant to
    be; train/summary.py warns, by name, about any other module in eval mode)."""
    for name in ("lightning.pytorch.utilities.rank_zero", "lightning.fabric.utilities.rank_zero"):
        log = logging.getLogger(name)
        if not any(isinstance(f, _NoTip) for f in log.filters):      # once, however often it is called
            log.addFilter(_NoTip())
    warnings.filterwarnings("ignore", message=r".*isinstance\(treespec, LeafSpec\)` is deprecated")
    warnings.filterwarnings("ignore", message=r"Found \d+ module\(s\) in eval mode at the start of training")


def with_bases(args: list[str]) -> list[str]:
    """Each `--config <folder>/<recipe>.yaml` preceded by `--config <folder>/base.yaml` where one exists."""
    out, i = [], 0
    while i < len(args):
        if args[i] == "--config" and i + 1 < len(args):
            path, i = args[i + 1], i + 2
        elif args[i].startswith("--config="):
            path, i = args[i][len("--config="):], i + 1
        else:
            out.append(args[i])
            i += 1
            continue
        base = Path(path).parent / BASE
        out += ["--config", str(base)] if Path(path).name != BASE and base.is_file() else []
        out += ["--config", path]
    return out


def _under(root: str | None, name: str) -> str | None:
    return None if root is None else str(Path(root) / name)


class PretrainCLI(LightningCLI):
    def add_arguments_to_parser(self, parser) -> None:
        parser.link_arguments("trainer.default_root_dir", "model.export_dir", compute_fn=lambda r: _under(r, "export"))
        parser.link_arguments("trainer.default_root_dir", "model.metrics_file",
                              compute_fn=lambda r: _under(r, "metrics.json"))

    def instantiate_trainer(self, **kwargs):
        cfg = self._get(self.config_init, "trainer", default={})
        root = cfg.get("default_root_dir")
        if root is not None:
            if cfg.get("logger") is None:                 # CSV feeds `dvc plots`; version "" keeps one folder
                kwargs["logger"] = [CSVLogger(root, name="csv", version=""),
                                    TensorBoardLogger(root, name="tensorboard", version="")]
            for cb in cfg.get("callbacks") or []:
                if isinstance(cb, ModelCheckpoint) and cb.dirpath is None:
                    steps = getattr(cb, "_every_n_train_steps", 0) > 0
                    cb.dirpath = str(Path(root).resolve() / "checkpoints" / ("steps" if steps else ""))
        trainer = super().instantiate_trainer(**kwargs)
        trainer.callbacks += [Summary(), Throughput(patch=self.model.cfg.patch)]
        return trainer

    def after_fit(self) -> None:
        t, m = self.trainer, self.model
        if m.steps_this_fit == 0:
            raise RunError(f"fit ended without training a step (at global step {t.global_step}, epoch "
                           f"{t.current_epoch} of trainer.max_epochs={t.max_epochs}: a finished run's checkpoint?)")
        export = m.hparams.export_dir                   # written by rank 0 only
        if export and t.is_global_zero and not (Path(export) / "model.safetensors").is_file():
            raise RunError(f"fit ended without writing its export {export}/model.safetensors")


def main(args: list[str] | None = None) -> None:
    quiet()
    if args is None:                     # LightningCLI warns when it gets both args and sys.argv
        sys.argv[1:] = with_bases(sys.argv[1:])
    try:
        PretrainCLI(PretrainModule, PretrainData, args=None if args is None else with_bases(args),
                    save_config_kwargs={"overwrite": True}, trainer_defaults=DEFAULTS)
    except RunError as e:
        print(f"error: {e}", file=sys.stderr)
        raise SystemExit(2) from None
