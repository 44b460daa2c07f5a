# v-gen at ViT-S, read over base.yaml: pairs, 4 an epoch per clip, so 10 epochs
model: {model: v-gen, warmup_epochs: 1.0}
trainer: {default_root_dir: runs/claims-gpu/v-gen, max_epochs: 10}
