# v-cond, `paper` recipe, read over base.yaml
model: {model: v-cond}
trainer: {default_root_dir: runs/paper/v-cond}
