# `released` recipes: what produced the authors' released checkpoints (docs/training.md):
# the reference code's frame rule, its v1 frame preprocessing, weight decay on every >= 2-D tensor and
# its losses and masks (reference_compat), on the paper's scale. Each <model>.yaml is read over this file.
# First point params.yaml at the real data (data.root, index.epochs: 400, embed.language: distilbert,
# index.mode: reference, decode.preprocess: v1, decode.resolution: 224, decode.quality: 95) and run
# `dvc repro embed`. Keep data.batch_size x trainer.devices x trainer.num_nodes x
# trainer.accumulate_grad_batches = 1024.
seed_everything: 21
model:
  size: small
  language: distilbert      # distilbert-base-uncased from the local Hugging Face cache (never downloaded)
  base_lr: 1.5e-4           # x effective batch / 256 = 6e-4 peak (the authors' `configure_optimizer` scaling)
  min_lr: 0.0
  warmup_epochs: 20
  effective_batch: 1024
  compile: true             # models.compile_blocks: fused norms/activations around the GEMMs
  matmul_precision: high    # TF32 for what bf16 autocast leaves in fp32
  decay_tokens: true        # the reference decays learned tokens and frame embeddings too (any >= 2-D non-bias)
  reference_compat: true    # the reference's attention masks and loss counts (models/voltron.py, r3m.py)
data:
  manifests: manifests
  shards: shards
  batch_size: 128
  num_workers: null         # the CPUs per device, less one (train/datamodule.py); pinned memory on GPUs
  frame_rule: reference     # first frame in the first 20 %, last in the last 20 % (`voltron/preprocessing/core.py`)
  preprocess: v1            # 246 x 246 resize, one random 224 crop per clip (`voltron/preprocessing/v1/transforms.py`)
trainer:
  accelerator: gpu
  devices: 8
  num_nodes: 1
  strategy: ddp
  precision: bf16-mixed     # 32 for full fp32 (then TF32 as matmul_precision says)
  deterministic: false      # the sample recipes stay deterministic; here cuDNN and SDPA pick their fastest kernels
  max_epochs: 400           # the one epoch count: the schedule reads it too
  log_every_n_steps: 50
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint   # <default_root_dir>/checkpoints
      init_args: {every_n_epochs: 20, save_top_k: -1, save_last: true}
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint   # checkpoints/steps: mid-epoch, resumable
      init_args: {every_n_train_steps: 1500, save_top_k: 1}
