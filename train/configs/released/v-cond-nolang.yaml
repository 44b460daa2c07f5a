# v-cond-nolang, `released` recipe, read over base.yaml
model: {model: v-cond-nolang}
trainer: {default_root_dir: runs/released/v-cond-nolang}
