# r-mvp at ViT-S on the claims-gpu set, read over base.yaml
model: {model: r-mvp}
trainer: {default_root_dir: runs/claims-gpu/r-mvp}
