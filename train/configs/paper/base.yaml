# `paper` recipes: what the paper's text says. ViT-S/16 (paper l.245; ResNet-50 for r-r3m-rn50),
# Something-Something-v2, 400 epochs of 5 frames per clip at batch 1024, no augmentation (l.247), the
# frame rule of l.215; DDP through Lightning. Each <model>.yaml is read over this file (train/cli.py).
# First point params.yaml at the real data (data.root, index.epochs: 400, embed.language: distilbert)
# and run `dvc repro embed`. Keep data.batch_size x trainer.devices x trainer.num_nodes x
# trainer.accumulate_grad_batches = model.effective_batch.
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
data:
  manifests: manifests
  shards: shards
  batch_size: 128
  num_workers: null         # the CPUs per device, less one (train/datamodule.py); pinned memory on GPUs
  frame_rule: paper         # the index must be drawn with index.mode: paper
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
