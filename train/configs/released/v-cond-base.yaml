# v-cond-base (ViT-B/16, paper l.456), `released` recipe, read over base.yaml
model: {model: v-cond-base}
trainer: {default_root_dir: runs/released/v-cond-base}
