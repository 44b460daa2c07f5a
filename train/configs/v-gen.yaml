# v-gen on the embedded sample, read over base.yaml
model: {model: v-gen}
trainer: {default_root_dir: runs/v-gen}
