# r-m3ae at ViT-S on the claims-gpu set, read over base.yaml
model: {model: r-m3ae}
trainer: {default_root_dir: runs/claims-gpu/r-m3ae}
