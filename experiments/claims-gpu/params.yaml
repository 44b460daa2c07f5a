# claims-gpu: the claims experiment for one GPU machine with no network (docs/claims.md "claims-gpu").
# Here: `python experiments/claims-gpu/pack.py` after `dvc repro experiments/claims/dvc.yaml:claims-sample
# proxy-refer`; there: `bash experiments/claims-gpu/run.sh` with .claims-gpu carried (<= 64 MiB).
clips: 640                  # of the claims set's 1280: what fits in the carry limit beside the packed LM and wheels
index:                      # drawn there, after decoding: 40 epochs is R-R3M's budget (base.yaml)
  epochs: 40
  seed: 21
  mode: paper
  val_clips: 1000
models: [v-cond, v-cond-nolang, v-cond-shuffled, v-dual, v-gen, r-mvp, r-r3m-vit, r-m3ae]
eval:
  tasks: [grasp, refer]
  seeds: 3                  # head seeds (the CPU run has 2, one round on its 2 workers; 3 fit here: docs/claims.md "claims-gpu")
  init: [v-cond, r-mvp]     # the acceptance pair, against their own random initialisation
  baselines:
    grasp: [oracle, random, pixels, prior, chance]            # as the root params.yaml's evaluate.baselines
    refer: [oracle, random, pixels, random-object, newest-object]
wheels:                     # what the GPU image lacks (requirements.lock's versions), cp312 manylinux
  - jsonargparse==4.54.0
  - docstring_parser==0.18.0
  - typeshed_client==2.15.0
  - mujoco==3.3.0
  - PyOpenGL==4.0.0
  - glfw==2.11.1
gl_debs: [libegl1, libglvnd0, libopengl0, libgl1, libglx0, libgles2]   # EGL loaders for MuJoCo (device README)
