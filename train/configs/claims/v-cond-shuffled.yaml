# v-cond on the claims set with every clip reading another clip's caption (the caption-shuffle control:
# same steps, masks and seed as v-cond), read over base.yaml
model: {model: v-cond}
data: {shuffle_captions: 1}
trainer: {default_root_dir: runs/claims/v-cond-shuffled}
