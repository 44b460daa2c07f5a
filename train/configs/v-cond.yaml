# v-cond on the embedded sample, read over base.yaml
model: {model: v-cond}
trainer: {default_root_dir: runs/v-cond}
