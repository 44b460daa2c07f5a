# The CPU setting for the proxy datasets (`--profile sample`, the default DVC run). Where it leaves
# the paper's protocol (eval/profiles/paper.yaml), and why:
# grasp, refer: every backbone fed 224 px (ResNet-50's sample recipe trains at 112); tokens z-scored by
#   training statistics and projected to one width (64) with 4 MAP heads, so heads have one capacity
#   whatever the backbone; bf16 autocast where the CPU does bf16 in hardware, fp32 elsewhere.
grasp:                    # one validation fold (the reference: five); more epochs of smaller batches and a
  resolution: 224         # higher learning rate (the proxy is ~100x smaller than ARC); the patch tokens
  width: 64               # average-pooled to the 5 x 5 grid SETR-PUP decodes (`grid`) rather than a 25-latent
  extractor: grid         # MAP: measured at 2 seeds, raw pixels vs constant tokens 0.203 [0.170, 0.240] vs
                          # 0.139 [0.113, 0.167] Top-1 % with grid, 0.125 vs 0.134 with the routed MAP, which
                          # must learn where each latent looks from 600 images (no patch grid: the MAP)
  map_heads: 4
  standardize: true
  precision: auto
  epochs: 10
  batch_size: 16
  lr: 0.003
  folds: 1
refer:                    # refer by selection (eval/refer/select.py): the proxy's objects are the candidates
  protocol: select        # (box regression, the paper's protocol, stays the default of real OCID-Ref: --protocol paper)
  resolution: 224
  width: 64
  map_heads: 4
  standardize: true
  precision: auto
  epochs: 12              # at 4 epochs of lr 1e-3 the select head underfit (best epoch the last, training loss
  lr: 0.003               # falling): raw pixels 0.299 below position-only tokens 0.407; at 12 of 3e-3, 0.536 vs 0.450
  batch_size: 64          # (2 seeds, with the box projected apart: eval/refer/select.py SelectHead)
  box_norm: true          # paper protocol only: boxes predicted as offsets from the training mean box
control:                  # one task whose expert finishes in ~70-100 steps: 1 camera x 5 demos x 5 seeds,
  tasks: [button-press-topdown]   # 800 steps evaluated at 400 and 800 on 3 episodes of at most 100 steps
  cameras: [corner]       # at 128 px: ~65 s a tiny ViT on 2 cores (--workers 2), the oracle ~15 s
  demos_per_task: [5]
  seeds: [0, 1, 2, 3, 4]
  steps: 800
  eval_every: 400
  episodes: 3
  horizon: 100
  resolution: 128
  max_width: 384
imitate:                  # 8 demos and 5 episodes (one per held-out instruction) per task, 400 steps of
  demos_per_task: 8       # batch 32, 96 px renders, up to 5 queries (the scenes' demos have 3-5
  episodes: 5             # waypoints): about a minute for a tiny ViT on 2 cores
  steps: 400
  batch_size: 32
  resolution: 96
  max_keyframes: 5
intent:                   # about a minute on a CPU
  episodes: 8
  resolution: 128
  stride: 4
