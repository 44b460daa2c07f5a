# r-m3ae on the claims set, read over base.yaml
model: {model: r-m3ae}
trainer: {default_root_dir: runs/claims/r-m3ae}
