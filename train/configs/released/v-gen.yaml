# v-gen, `released` recipe, read over base.yaml: 64 per device x 2 accumulated (notes section 3)
model: {model: v-gen}
data: {batch_size: 64}
trainer: {default_root_dir: runs/released/v-gen, accumulate_grad_batches: 2}
