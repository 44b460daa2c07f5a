# r-m3ae, `released` recipe, read over base.yaml
model: {model: r-m3ae}
trainer: {default_root_dir: runs/released/r-m3ae}
