# r-mvp on the embedded sample, read over base.yaml
model: {model: r-mvp}
trainer: {default_root_dir: runs/r-mvp}
