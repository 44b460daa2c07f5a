# v-dual on the embedded sample, read over base.yaml
model: {model: v-dual}
trainer: {default_root_dir: runs/v-dual}
