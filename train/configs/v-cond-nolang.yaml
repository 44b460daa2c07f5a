# v-cond-nolang on the embedded sample, read over base.yaml
model: {model: v-cond-nolang}
trainer: {default_root_dir: runs/v-cond-nolang}
