# r-mvp on the claims set, read over base.yaml
model: {model: r-mvp}
trainer: {default_root_dir: runs/claims/r-mvp}
