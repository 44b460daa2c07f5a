# r-r3m-vit on the claims set, read over base.yaml: one quintet an epoch per clip, so 20 epochs.
# R3M: Adam, no weight decay (reference notes §3), lr as the sample recipe.
model: {model: r-r3m-vit, optimizer: adam, lr: 1.0e-3, weight_decay: 0.0, warmup_epochs: 2}
trainer: {default_root_dir: runs/claims/r-r3m-vit, max_epochs: 20}
