# r-r3m-vit, `paper` recipe: ViT-S/16 (ResNet-50 for r-r3m-rn50) on Something-Something-v2, 400 epochs,
# effective batch 1024, DDP over GPUs and nodes through Lightning. First point params.yaml at the real
# data (data.root, index.epochs: 400, embed.language: distilbert) and run `dvc repro embed`. Keep
# data.batch_size x trainer.devices x trainer.num_nodes x trainer.accumulate_grad_batches = 1024.
seed_everything: 21
model:
  model: r-r3m-vit
  size: small
  resolution: 224
  language: distilbert      # distilbert-base-uncased from the local Hugging Face cache (never downloaded)
  base_lr: 1.5e-4           # x effective batch / 256 = 6e-4 peak
  min_lr: 0.0
  warmup_epochs: 20
  max_epochs: 400
  effective_batch: 1024
  export_dir: runs/paper/r-r3m-vit/export
  metrics_file: runs/paper/r-r3m-vit/metrics.json
  optimizer: adam
  lr: 1.0e-4
  weight_decay: 0.0
data:
  manifests: manifests
  shards: shards
  kind: quintet
  batch_size: 32
  num_workers: 8
  resolution: 224
  features: true
  normalize: none
trainer:
  accelerator: gpu
  devices: 8
  num_nodes: 1
  strategy: ddp
  precision: 32             # or bf16-mixed
  accumulate_grad_batches: 4
  gradient_clip_val: null
  max_epochs: 400
  default_root_dir: runs/paper/r-r3m-vit
  log_every_n_steps: 50
  logger:
    - class_path: lightning.pytorch.loggers.CSVLogger
      init_args: {save_dir: runs/paper/r-r3m-vit, name: csv, version: ""}
    - class_path: lightning.pytorch.loggers.TensorBoardLogger
      init_args: {save_dir: runs/paper/r-r3m-vit, name: tensorboard, version: ""}
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args: {dirpath: runs/paper/r-r3m-vit/checkpoints, every_n_epochs: 20, save_top_k: -1, save_last: true}
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint   # mid-epoch, resumable at the next example
      init_args: {dirpath: runs/paper/r-r3m-vit/checkpoints/steps, every_n_train_steps: 1500, save_top_k: 1}
