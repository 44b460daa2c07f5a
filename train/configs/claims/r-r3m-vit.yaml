# r-r3m-vit on the claims set, read over base.yaml: one quintet an epoch per clip, so 20 epochs.
# R3M: Adam at the paper recipe's lr 1e-4, no weight decay (the authors' R3M builds a plain
# torch.optim.Adam). At 1e-3 (the sample recipe's) the language reward saturated by step ~75 and its
# loss stayed at ln 5 (docs/claims.md).
model: {model: r-r3m-vit, optimizer: adam, lr: 1.0e-4, weight_decay: 0.0, warmup_epochs: 2}
trainer: {default_root_dir: runs/claims/r-r3m-vit, max_epochs: 20}
