# v-cond-nolang on the claims set, read over base.yaml
model: {model: v-cond-nolang}
trainer: {default_root_dir: runs/claims/v-cond-nolang}
