# v-cond at ViT-S on the claims-gpu set, every clip reading another clip's caption (the caption-shuffle
# control), read over base.yaml
model: {model: v-cond}
data: {shuffle_captions: 1}
trainer: {default_root_dir: runs/claims-gpu/v-cond-shuffled}
