# v-dual at ViT-S, read over base.yaml: pairs, 4 an epoch per clip, so 10 epochs
model: {model: v-dual, warmup_epochs: 1.0}
trainer: {default_root_dir: runs/claims-gpu/v-dual, max_epochs: 10}
