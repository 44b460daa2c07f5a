# v-cond-nolang at ViT-S on the claims-gpu set, read over base.yaml
model: {model: v-cond-nolang}
trainer: {default_root_dir: runs/claims-gpu/v-cond-nolang}
