# `claims-gpu` recipes (experiments/claims-gpu/run.sh): the claims experiment at ViT-S/16 and 224 px on
# one GPU. Every model gets the same compute budget, 40 examples per training clip (steps x batch): an
# epoch holds 5 single frames, 4 pairs or 1 quintet per clip, so single-frame models train 8 epochs,
# pair models 10 and R-R3M 40 of one data-locked index (index.epochs 40 in params.yaml). Sized from
# FLOP counts, not yet measured on a GPU: docs/claims.md "claims-gpu".
seed_everything: 21
model:
  size: small               # ViT-S/16 (paper l.245)
  language: .claims-gpu/lm  # the packed all-MiniLM-L6-v2 (experiments/claims-gpu/lm.py), built by run.sh
  base_lr: 1.0e-3           # x batch / 256 = 5e-4 peak: a short schedule (the paper's 1.5e-4 is for 400 epochs)
  warmup_epochs: 0.8        # the first 10 % of steps
  export_init: true         # runs/claims-gpu/<model>/init: the model's own random initialisation, a baseline
  compile: false            # a few hundred steps: compiling would cost more than it saves
  matmul_precision: high
data:
  manifests: .claims-gpu/manifests
  shards: data/claims-gpu/shards
  batch_size: 128
  num_workers: null         # the CPUs less one
trainer:
  accelerator: gpu
  devices: 1
  precision: bf16-mixed
  deterministic: false
  max_epochs: 8
  log_every_n_steps: 2       # ~90 logged steps a single-frame run: the curve claims' blocks of 8 need them
  enable_checkpointing: false
  enable_progress_bar: false
