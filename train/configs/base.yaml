# `sample` recipes: tiny models on the embedded sample, a minute or two each on 2 CPU cores. Each
# <model>.yaml is read over this file (train/cli.py); paper/ and released/ are the full-scale families.
seed_everything: 21
model:
  size: tiny
  base_lr: 1.0e-2          # high enough that the loss visibly falls in 2 epochs (paper: 1.5e-4)
  warmup_epochs: 1
data:
  manifests: manifests
  shards: shards
  batch_size: 16
trainer:
  max_epochs: 2            # the one epoch count: the schedule reads it too
  log_every_n_steps: 5
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint   # <default_root_dir>/checkpoints, resumable
      init_args: {every_n_epochs: 1, save_top_k: -1, save_last: true}
