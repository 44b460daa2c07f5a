# r-r3m-vit at ViT-S, read over base.yaml: one quintet an epoch per clip, so 40 epochs; Adam at
# lr 1e-4 without weight decay, as the CPU claims recipe (train/configs/claims/r-r3m-vit.yaml)
model: {model: r-r3m-vit, optimizer: adam, lr: 1.0e-4, weight_decay: 0.0, warmup_epochs: 4}
trainer: {default_root_dir: runs/claims-gpu/r-r3m-vit, max_epochs: 40}
