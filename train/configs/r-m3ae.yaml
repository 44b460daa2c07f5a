# r-m3ae on the embedded sample, read over base.yaml
model: {model: r-m3ae}
trainer: {default_root_dir: runs/r-m3ae}
