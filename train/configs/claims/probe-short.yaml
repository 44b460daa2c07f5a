# scaling probe: v-cond for a tenth of the budget (128 steps: the scale of the default `dvc repro`)
model: {model: v-cond, warmup_epochs: 0.1}
trainer: {default_root_dir: runs/claims/probe-short, max_epochs: 1, limit_train_batches: 128}
