# r-m3ae, `paper` recipe, read over base.yaml
model: {model: r-m3ae}
trainer: {default_root_dir: runs/paper/r-m3ae}
