# r-r3m-vit, `paper` recipe, read over base.yaml. R3M: Adam at 1e-4, no weight decay, 32 x 4 accumulated
model: {model: r-r3m-vit, optimizer: adam, lr: 1.0e-4, weight_decay: 0.0, compile: false}
data: {batch_size: 32}
trainer: {default_root_dir: runs/paper/r-r3m-vit, accumulate_grad_batches: 4}
