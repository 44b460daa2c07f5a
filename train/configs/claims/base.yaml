# `claims` recipes (results/claims, experiments/claims): every model at one size and resolution on the
# claims set, for one compute budget: 1280 optimiser steps of 16 examples. An epoch holds 5 single
# frames, 4 pairs or 1 quintet per clip (pipeline/index.py), so single-frame models train 4 epochs,
# pair models 5 and R-R3M 20 of the same data-locked index; warm-up is the first 10 % of steps.
seed_everything: 21
model:
  size: tiny
  base_lr: 1.0e-2          # peak 6.25e-4 at batch 16, as the sample recipes
  warmup_epochs: 0.4
  export_init: true        # runs/claims/<model>/init: the model's own random initialisation, a baseline
data:
  manifests: data/claims/manifests
  shards: data/claims/shards
  batch_size: 16
trainer:
  max_epochs: 4
  log_every_n_steps: 10
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint   # <default_root_dir>/checkpoints, resumable
      init_args: {every_n_epochs: 1, save_top_k: -1, save_last: true}
