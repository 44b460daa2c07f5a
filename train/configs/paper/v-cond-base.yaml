# v-cond-base (ViT-B/16, paper l.456), `paper` recipe, read over base.yaml
model: {model: v-cond-base}
trainer: {default_root_dir: runs/paper/v-cond-base}
