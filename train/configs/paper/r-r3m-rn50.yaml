# r-r3m-rn50, `paper` recipe, read over base.yaml. R3M: Adam at a constant 1e-4, no weight decay
model: {model: r-r3m-rn50, optimizer: adam, lr: 1.0e-4, weight_decay: 0.0, schedule: constant, compile: false}
data: {batch_size: 32}
trainer: {default_root_dir: runs/paper/r-r3m-rn50, accumulate_grad_batches: 4}
