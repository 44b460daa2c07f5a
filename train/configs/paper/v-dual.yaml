# v-dual, `paper` recipe, read over base.yaml
model: {model: v-dual}
trainer: {default_root_dir: runs/paper/v-dual}
