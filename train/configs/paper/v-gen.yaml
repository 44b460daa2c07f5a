# v-gen, `paper` recipe, read over base.yaml: 64 per device x 2 accumulated (the authors' V-Gen
# `device_bsz` is 64 in voltron-robotics' `voltron/conf/models.py`: 64 x 8 TPU cores x 2 = 1024)
model: {model: v-gen}
data: {batch_size: 64}
trainer: {default_root_dir: runs/paper/v-gen, accumulate_grad_batches: 2}
