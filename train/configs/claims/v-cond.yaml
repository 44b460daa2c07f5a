# v-cond on the claims set, read over base.yaml
model: {model: v-cond}
trainer: {default_root_dir: runs/claims/v-cond}
