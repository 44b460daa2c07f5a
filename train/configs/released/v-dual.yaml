# v-dual, `released` recipe, read over base.yaml
model: {model: v-dual}
trainer: {default_root_dir: runs/released/v-dual}
