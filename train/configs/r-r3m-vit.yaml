# r-r3m-vit on the embedded sample, read over base.yaml. R3M: Adam, no weight decay (the authors' R3M
# builds a plain torch.optim.Adam).
model: {model: r-r3m-vit, optimizer: adam, lr: 1.0e-3, weight_decay: 0.0}   # lr: sample (paper 1e-4)
trainer: {default_root_dir: runs/r-r3m-vit}
