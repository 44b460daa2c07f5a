# v-cond, `released` recipe, read over base.yaml
model: {model: v-cond}
trainer: {default_root_dir: runs/released/v-cond}
