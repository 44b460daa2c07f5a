# scaling probe: v-cond 4 blocks x 128 wide (decoder 2 x 64) at 112 px (49 patches), the full budget
model: {model: v-cond, depth: 4, width: 128, heads: 4, decoder_depth: 2, decoder_width: 64, decoder_heads: 2, resolution: 112}
trainer: {default_root_dir: runs/claims/probe-wide}
