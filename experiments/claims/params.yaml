# The claims experiment (results/claims/report.md): `dvc repro experiments/claims/dvc.yaml`
# (docs/claims.md says how long it took). Opt-in: the root `dvc repro` never runs it.
# Decoding, tokenizing, embedding, the evaluation profile, seeds, cache and workers are the root
# params.yaml's (dvc.yaml `vars`).
sample:                     # more clips, tasks and cameras than the default sample, none of them evaluated
  out: data/claims/clips
  clips: 1280               # half Meta-World (32 tasks x 5 cameras x 4), half grounded tabletop (10 motions x 3 cameras)
  seed: 1
  tasks: claims,grounded    # pipeline/sample/plan.py CLAIMS_TASKS, GROUNDED_TASKS (captions that say what the frames show)
  cameras: claims,grounded

index:
  epochs: 20                # R-R3M reads 20 (one quintet a clip an epoch), pair models 5, single-frame models 4
  seed: 21
  mode: paper
  val_clips: 1000

pretrain:                   # train/configs/claims/<model>.yaml: one size, one resolution, 1280 steps x 16
  models: [v-cond, v-cond-nolang, v-cond-shuffled, v-dual, v-gen, r-mvp, r-r3m-vit, r-m3ae]   # v-cond-shuffled: the
                            # caption-shuffle control (every clip reads another clip's caption)

probe:                      # the scaling probe beside the main v-cond run: train/configs/claims/<name>.yaml
  - {name: probe-short, resolution: 224}
  - {name: probe-wide, resolution: 112}
probe_init:                 # probes whose own initialisation is evaluated: probe-short's is v-cond's (same seed and
  - {name: probe-wide, resolution: 112}   # shape; the report checks the bytes), so it is not evaluated twice

claims_eval:
  tasks: [grasp, refer]
  seeds: 2                  # grasp / refer head seeds: one round on 2 workers (4 were two rounds, ~7 min more; the root's baselines run 5)
  init: [v-cond, r-mvp]     # models whose own random initialisation is evaluated beside them (the acceptance pair;
                            # all seven took 14 more evaluations, ~15 min: docs/claims.md)
  control_args: --seeds 0 1 2 3 4 5 6 7 8 9 10 11 --episodes 6
                            # over the sample profile. Policy seeds, not episodes, set control's power: at 24 x 6
                            # V-Cond scored 0.33 [0.18, 0.47] (MDD 0.28; per seed 0 to 1.0), the random network
                            # 0.25 [0.13, 0.37], their paired difference 0.08 [-0.13, 0.28] (MDD 0.30), above every
                            # paper control effect (0.016-0.17): control claims are `untestable` at 24 seeds as at 12,
                            # so 12 (~3.7 min a row on 2 cores) keep the run within its 150-min budget. An MDD of
                            # 0.15 for one row would take ~80 seeds a row (~25 min a row)
  control:                  # model (a run under runs/claims) and the extractor pooling its tokens
    v-cond: {model: v-cond, extractor: map}
    v-cond-mean: {model: v-cond, extractor: mean}
    v-dual: {model: v-dual, extractor: map}
    v-gen: {model: v-gen, extractor: map}
    r-mvp: {model: r-mvp, extractor: map}
    r-mvp-mean: {model: r-mvp, extractor: mean}
    r-mvp-cls: {model: r-mvp, extractor: cls}
  imitate: [v-cond, v-dual, v-gen]    # with the root's episodic.imitate_args, beside its baselines
