# r-r3m-rn50 on the embedded sample, read over base.yaml. ResNet-50 has no tiny size: 112-pixel
# frames and batch 4 keep it in minutes; the reference's RN50 has no schedule.
model: {model: r-r3m-rn50, resolution: 112, optimizer: adam, lr: 1.0e-3, weight_decay: 0.0, schedule: constant}
data: {batch_size: 4}
trainer: {default_root_dir: runs/r-r3m-rn50}
