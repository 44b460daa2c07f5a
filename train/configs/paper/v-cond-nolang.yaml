# v-cond-nolang, `paper` recipe, read over base.yaml
model: {model: v-cond-nolang}
trainer: {default_root_dir: runs/paper/v-cond-nolang}
