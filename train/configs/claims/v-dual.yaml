# v-dual on the claims set, read over base.yaml: pairs, 4 an epoch per clip, so 5 epochs
model: {model: v-dual, warmup_epochs: 0.5}
trainer: {default_root_dir: runs/claims/v-dual, max_epochs: 5}
