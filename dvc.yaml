plots:                   # `dvc plots show` (offline: .dvc/plots/offline.html inlines vega); `dvc plots diff HEAD~1`
  - results/curves:      # one chart per loss term (train-recon, val-loss, ...), a line per model
      template: by-model
      x: step
      y: value
  - results/report       # the report's figures: headline metric per task with intervals and baselines
  - results/eval/intent/plots
  - results/calibration/grasp/calibration.png
  - results/calibration/refer/calibration.png

stages:
  sample:
    cmd: python -m pipeline sample --out ${sample.out} --clips ${sample.clips} --seed ${sample.seed} --workers ${workers}
    deps:
      - pipeline/sample
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/errors.py
      - pipeline/io.py
      - pipeline/language_files.py
      - pipeline/progress.py
      - pipeline/layout.py
      - pipeline/reasons.py
    params:
      - sample
    outs:
      - ${sample.out}

  ingest:
    cmd: >-
      python -m pipeline ingest --root ${data.root} --manifests manifests --splits ${ingest.splits}
      --min-frames ${ingest.min_frames} --workers ${workers}
    deps:
      - ${data.root}
      - pipeline/ingest.py
      - pipeline/layout.py
      - pipeline/probe.py
      - pipeline/video.py
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/errors.py
      - pipeline/io.py
      - pipeline/language_files.py
      - pipeline/progress.py
      - pipeline/manifest.py
      - pipeline/parts.py
      - pipeline/reasons.py
    params:
      - data.root
      - ingest
    outs:
      - manifests/clips.parquet
      - manifests/rejects.parquet

  decode:
    cmd: >-
      python -m pipeline decode --root ${data.root} --manifests manifests --shards shards
      --resolution ${decode.resolution} --quality ${decode.quality}
      --clips-per-shard ${decode.clips_per_shard} --threads ${decode.threads} --preprocess ${decode.preprocess}
      --crop-seed ${decode.crop_seed} --workers ${workers}
    deps:
      - manifests/clips.parquet
      - pipeline/decode.py
      - pipeline/frames.py
      - pipeline/tario.py
      - pipeline/video.py
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/errors.py
      - pipeline/io.py
      - pipeline/language_files.py
      - pipeline/progress.py
      - pipeline/manifest.py
      - pipeline/parts.py
      - pipeline/reasons.py
    params:
      - decode
    outs:
      - shards:
          persist: true     # finished shards are verified and kept when a killed run is resumed
          cache: false      # hashed in dvc.lock, not copied into .dvc/cache (the frames would take twice the disk)
      - manifests/frames.parquet
      - manifests/decode-rejects.parquet

  index:
    cmd: >-
      python -m pipeline index --manifests manifests --epochs ${index.epochs} --seed ${index.seed}
      --mode ${index.mode} --val-clips ${index.val_clips} --workers ${workers}
    deps:
      - manifests/clips.parquet
      - manifests/frames.parquet
      - pipeline/index.py
      - pipeline/sampling.py
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/errors.py
      - pipeline/io.py
      - pipeline/language_files.py
      - pipeline/progress.py
      - pipeline/manifest.py
      - pipeline/parts.py
    params:
      - index
    outs:
      - manifests/index

  tokenize:
    cmd: python -m pipeline tokenize --manifests manifests --tokenizer ${tokenize.tokenizer} --max-length ${tokenize.max_length}
    deps:
      - manifests/clips.parquet
      - pipeline/tokenize.py
      - pipeline/language_files.py
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/errors.py
      - pipeline/io.py
      - pipeline/progress.py
      - pipeline/manifest.py
      - pipeline/parts.py
    params:
      - tokenize
    outs:
      - manifests/captions.parquet

  embed:
    cmd: >-
      python -m pipeline embed --manifests manifests --language ${embed.language}
      --batch-size ${embed.batch_size} --threads ${embed.threads}
    deps:
      - manifests/captions.parquet
      - pipeline/embed.py
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/errors.py
      - pipeline/io.py
      - pipeline/language_files.py
      - pipeline/progress.py
      - pipeline/manifest.py
      - models               # models/language.py, and the package it imports with
    params:
      - embed
    outs:
      - manifests/language

  pretrain:
    foreach: ${pretrain.models}
    do:
      cmd: >-
        python -m train fit --config train/configs/${item}.yaml
        && mkdir -p results/train-logs && cp runs/${item}/csv/metrics.csv results/train-logs/${item}.csv
      deps:
        - manifests/index
        - manifests/frames.parquet
        - manifests/captions.parquet
        - manifests/language
        - shards
        - train
        - models
        - pipeline/__init__.py
        - pipeline/embed.py
        - pipeline/index.py
        - pipeline/io.py
        - pipeline/language_files.py
        - pipeline/progress.py
        - pipeline/manifest.py
        - pipeline/parts.py
        - pipeline/reader.py
        - pipeline/sampling.py
        - pipeline/tario.py
      params:
        - train/configs/base.yaml:
        - train/configs/${item}.yaml:
      outs:                # checkpoints (runs/<model>/checkpoints) hold absolute paths: kept, not tracked
        - runs/${item}/export
        - results/train-logs/${item}.csv:   # the CSV log, where the curves stage reads every model's
            cache: false
      metrics:
        - runs/${item}/metrics.json:
            cache: false

  curves:                # one long CSV per loss term, every model in it: what `dvc plots show` overlays
    cmd: python -m eval.curves --logs results/train-logs --out results/curves
    deps:
      - results/train-logs
      - eval/curves.py
      - eval/__init__.py
      - pipeline/__init__.py
      - pipeline/io.py
    outs:
      - results/curves:
          cache: false

  # --- evaluation: proxy datasets in the real formats, then every model and baseline on every task ---
  proxy-grasp:
    cmd: >-
      python -m eval.data grasp --out data/eval/grasp --n-train ${proxy.grasp.n_train}
      --n-test ${proxy.grasp.n_test} --seed ${proxy.grasp.seed} --workers ${workers}
    deps:
      - eval/data/grasp.py
      - eval/data/files.py
      - eval/data/mjrender.py
      - pipeline/io.py
      - pipeline/language_files.py
      - pipeline/progress.py
      - eval/__init__.py
      - eval/data/__init__.py
      - eval/data/__main__.py
      - pipeline/__init__.py
      - pipeline/parts.py
    params:
      - proxy.grasp
    outs:
      - data/eval/grasp:
          cache: false   # hashed, not copied into .dvc/cache (288 MB): regenerated from its seed

  proxy-refer:
    cmd: >-
      python -m eval.data refer --out data/eval/refer --sequences ${proxy.refer.sequences}
      --seed ${proxy.refer.seed} --workers ${workers}
    deps:
      - eval/data/refer.py
      - eval/data/tabletop.py
      - eval/data/expressions.py
      - eval/data/files.py
      - eval/data/mjrender.py
      - pipeline/io.py
      - pipeline/language_files.py
      - pipeline/progress.py
      - eval/__init__.py
      - eval/data/__init__.py
      - eval/data/__main__.py
      - pipeline/__init__.py
      - pipeline/parts.py
    params:
      - proxy.refer
    outs:
      - data/eval/refer:
          cache: false   # hashed, not copied into .dvc/cache (39 MB): regenerated from its seed

  evaluate:              # metrics.json: {metric: {mean, ci95, n}}; details.json: seeds, folds, history; items.json: per-image counts
    matrix:
      model: ${evaluate.models}
      task: ${evaluate.tasks}
    cmd: >-
      python -m eval ${item.task} --model runs/${item.model}/export --data data/eval/${item.task}
      --out results/eval/${item.task}/${item.model} --profile ${evaluate.profile} --seeds ${evaluate.seeds}
      --workers ${workers} --cache ${evaluate.cache}
    deps:
      - runs/${item.model}/export
      - data/eval/${item.task}
      - eval/${item.task}
      - eval/features.py
      - eval/featurizer.py
      - eval/fit.py
      - eval/heads.py
      - eval/routing.py
      - eval/images.py
      - eval/stats.py
      - eval/seeds.py
      - eval/plugins.py
      - eval/results.py
      - eval/__main__.py
      - eval/precision.py
      - eval/baselines.py
      - eval/oracle.py
      - eval/__init__.py
      - models
      - pipeline/__init__.py
      - pipeline/io.py
      - pipeline/language_files.py
      - pipeline/progress.py
    params:
      - evaluate.profile
      - evaluate.seeds
    outs:
      - results/eval/${item.task}/${item.model}/details.json:
          cache: false
      - results/eval/${item.task}/${item.model}/items.json:
          cache: false
    metrics:
      - results/eval/${item.task}/${item.model}/metrics.json:
          cache: false

  evaluate-released:     # R-R3M as the authors release it: one mean-pooled vector per image
    matrix:
      model: ${evaluate.released}
      task: ${evaluate.tasks}
    cmd: >-
      python -m eval ${item.task} --model runs/${item.model}/export --interface released
      --data data/eval/${item.task} --out results/eval/${item.task}/${item.model}-released
      --profile ${evaluate.profile} --seeds ${evaluate.seeds} --workers ${workers} --cache ${evaluate.cache}
    deps:
      - runs/${item.model}/export
      - data/eval/${item.task}
      - eval/${item.task}
      - eval/features.py
      - eval/featurizer.py
      - eval/fit.py
      - eval/heads.py
      - eval/routing.py
      - eval/images.py
      - eval/stats.py
      - eval/seeds.py
      - eval/plugins.py
      - eval/results.py
      - eval/__main__.py
      - eval/precision.py
      - eval/baselines.py
      - eval/oracle.py
      - eval/__init__.py
      - models
      - pipeline/__init__.py
      - pipeline/io.py
      - pipeline/language_files.py
      - pipeline/progress.py
    params:
      - evaluate.profile
      - evaluate.seeds
    outs:
      - results/eval/${item.task}/${item.model}-released/details.json:
          cache: false
      - results/eval/${item.task}/${item.model}-released/items.json:
          cache: false
    metrics:
      - results/eval/${item.task}/${item.model}-released/metrics.json:
          cache: false

  baseline-grasp:        # oracle (ground truth), random (frozen random net), prior (mean label map), chance
    foreach: ${evaluate.baselines.grasp}
    do:
      cmd: >-
        python -m eval grasp --model ${item} --data data/eval/grasp --out results/eval/grasp/${item}
        --profile ${evaluate.profile} --seeds ${evaluate.seeds} --workers ${workers} --cache ${evaluate.cache}
      deps:
        - data/eval/grasp
        - eval/grasp
        - eval/baselines.py
        - eval/features.py
        - eval/featurizer.py
        - eval/fit.py
        - eval/heads.py
        - eval/routing.py
        - eval/images.py
        - eval/oracle.py
        - eval/stats.py
        - eval/seeds.py
        - eval/plugins.py
        - eval/results.py
        - eval/__main__.py
        - eval/precision.py
        - eval/__init__.py
        - models
        - pipeline/__init__.py
        - pipeline/io.py
        - pipeline/language_files.py
        - pipeline/progress.py
      params:
        - evaluate.profile
        - evaluate.seeds
      outs:
        - results/eval/grasp/${item}/details.json:
            cache: false
        - results/eval/grasp/${item}/items.json:
            cache: false
      metrics:
        - results/eval/grasp/${item}/metrics.json:
            cache: false

  baseline-refer:        # oracle, random, mean-box, random-object, newest-object (sentence-blind pickers)
    foreach: ${evaluate.baselines.refer}
    do:
      cmd: >-
        python -m eval refer --model ${item} --data data/eval/refer --out results/eval/refer/${item}
        --profile ${evaluate.profile} --seeds ${evaluate.seeds} --workers ${workers} --cache ${evaluate.cache}
      deps:
        - data/eval/refer
        - eval/refer
        - eval/baselines.py
        - eval/features.py
        - eval/featurizer.py
        - eval/fit.py
        - eval/heads.py
        - eval/images.py
        - eval/oracle.py
        - eval/stats.py
        - eval/seeds.py
        - eval/plugins.py
        - eval/results.py
        - eval/__main__.py
        - eval/precision.py
        - eval/routing.py
        - eval/__init__.py
        - models
        - pipeline/__init__.py
        - pipeline/io.py
        - pipeline/language_files.py
        - pipeline/progress.py
      params:
        - evaluate.profile
        - evaluate.seeds
      outs:
        - results/eval/refer/${item}/details.json:
            cache: false
        - results/eval/refer/${item}/items.json:
            cache: false
      metrics:
        - results/eval/refer/${item}/metrics.json:
            cache: false

  calibrate:             # a ladder of featurizers of known quality: what each task can detect at this size
    foreach: ${evaluate.tasks}
    do:
      cmd: >-
        python -m eval calibrate ${item} --data data/eval/${item} --out results/calibration/${item}
        --profile ${evaluate.profile} --seeds ${calibrate.seeds} --noise ${calibrate.noise} --workers ${workers}
        --reuse results/eval/${item} --cache ${evaluate.cache}
      deps:
        - data/eval/${item}
        - results/eval/${item}/oracle/details.json      # reused (first seeds) when run alike: see eval/calibrate.py
        - results/eval/${item}/oracle/items.json
        - results/eval/${item}/random/details.json
        - results/eval/${item}/random/items.json
        - eval/${item}
        - eval/calibrate.py
        - eval/ladder.py
        - eval/report.py
        - eval/baselines.py
        - eval/features.py
        - eval/featurizer.py
        - eval/fit.py
        - eval/heads.py
        - eval/routing.py
        - eval/oracle.py
        - eval/stats.py
        - eval/seeds.py
        - eval/plugins.py
        - eval/results.py
        - eval/__main__.py
        - eval/precision.py
        - eval/images.py
        - eval/__init__.py
        - models
        - pipeline/__init__.py
        - pipeline/io.py
        - pipeline/language_files.py
        - pipeline/progress.py
      params:
        - evaluate.profile
        - calibrate
      outs:
        - results/calibration/${item}/details.json:
            cache: false
        - results/calibration/${item}/calibration.png:
            cache: false
      metrics:
        - results/calibration/${item}/metrics.json:
            cache: false

  report:                # one table: every model and baseline, with intervals and the calibration
    cmd: python -m eval report --results results/eval --calibration results/calibration --out results
    deps:
      - results/eval/grasp
      - results/eval/refer
      - results/eval/control
      - results/eval/imitate
      - results/eval/intent
      - results/calibration
      - eval/report.py
      - eval/stats.py
      - eval/__init__.py
      - eval/__main__.py
      - eval/precision.py
      - eval/images.py
      - eval/results.py
      - pipeline/__init__.py
      - pipeline/io.py
      - pipeline/language_files.py
      - pipeline/progress.py
    outs:
      - results/report.md:
          cache: false
      - results/report.json:
          cache: false
      - results/report:
          cache: false

  intent:                # zero-shot intent scoring on held-out expert episodes of shared-scene task pairs
    cmd: >-
      python -m eval intent --model ${intent.models} --profile ${evaluate.profile}
      --out results/eval/intent --cache ${evaluate.cache}
    deps:
      - runs/v-gen/export
      - runs/r-r3m-vit/export
      - eval/intent
      - eval/results.py
      - eval/stats.py
      - eval/control/demos
      - eval/imitate/scenes.py
      - eval/imitate/tasks.py
      - eval/imitate/instructions
      - pipeline/video.py
      - eval/__init__.py
      - eval/__main__.py
      - eval/precision.py
      - eval/control/__init__.py
      - eval/features.py
      - eval/featurizer.py
      - eval/images.py
      - eval/imitate/__init__.py
      - eval/imitate/credit.py
      - eval/imitate/waypoints.py
      - models
      - pipeline/__init__.py
      - pipeline/io.py
      - pipeline/language_files.py
      - pipeline/progress.py
      - pipeline/layout.py
      - pipeline/errors.py
      - pipeline/reasons.py
      - pipeline/sample/__init__.py
      - pipeline/sample/build.py
      - pipeline/sample/captions.py
      - pipeline/sample/files.py
      - pipeline/sample/plan.py
      - pipeline/sample/render.py
      - pipeline/sample/rollout.py
    params:
      - intent
      - evaluate.profile
    outs:
      - results/eval/intent/details.json:
          cache: false
      - results/eval/intent/items.json:
          cache: false
      - results/eval/intent/plots:
          cache: false
    metrics:
      - results/eval/intent/metrics.json:
          cache: false

  control:               # single-task visuomotor control: BC on frozen features (no language), live Meta-World rollouts
    matrix:
      model: ${episodic.models}
    cmd: >-
      python -m eval control --model runs/${item.model}/export --profile ${evaluate.profile}
      ${episodic.control_args} --cache ${evaluate.cache} --out results/eval/control/${item.model}
    deps:
      - runs/${item.model}/export
      - eval/control
      - eval/results.py
      - eval/stats.py
      - eval/features.py
      - eval/featurizer.py
      - eval/heads.py
      - pipeline/sample/render.py
      - pipeline/sample/rollout.py
      - eval/__init__.py
      - eval/__main__.py
      - eval/precision.py
      - eval/images.py
      - eval/routing.py
      - models
      - pipeline/__init__.py
      - pipeline/io.py
      - pipeline/language_files.py
      - pipeline/progress.py
      - pipeline/layout.py
      - pipeline/errors.py
      - pipeline/reasons.py
      - pipeline/sample/__init__.py
      - pipeline/sample/build.py
      - pipeline/sample/captions.py
      - pipeline/sample/files.py
      - pipeline/sample/plan.py
    params:
      - evaluate.profile
      - episodic.control_args
    outs:
      - results/eval/control/${item.model}/details.json:
          cache: false
      - results/eval/control/${item.model}/items.json:
          cache: false
    metrics:
      - results/eval/control/${item.model}/metrics.json:
          cache: false

  control-baseline:
    matrix:
      model: ${episodic.baselines}
    cmd: >-
      python -m eval control --model ${item.model} --profile ${evaluate.profile}
      ${episodic.control_args} --cache ${evaluate.cache} --out results/eval/control/${item.model}
    deps:
      - eval/control
      - eval/results.py
      - eval/stats.py
      - eval/features.py
      - eval/featurizer.py
      - eval/heads.py
      - pipeline/sample/render.py
      - pipeline/sample/rollout.py
      - eval/__init__.py
      - eval/__main__.py
      - eval/precision.py
      - eval/images.py
      - eval/routing.py
      - models
      - pipeline/__init__.py
      - pipeline/io.py
      - pipeline/language_files.py
      - pipeline/progress.py
      - pipeline/layout.py
      - pipeline/errors.py
      - pipeline/reasons.py
      - pipeline/sample/__init__.py
      - pipeline/sample/build.py
      - pipeline/sample/captions.py
      - pipeline/sample/files.py
      - pipeline/sample/plan.py
    params:
      - evaluate.profile
      - episodic.control_args
    outs:
      - results/eval/control/${item.model}/details.json:
          cache: false
      - results/eval/control/${item.model}/items.json:
          cache: false
    metrics:
      - results/eval/control/${item.model}/metrics.json:
          cache: false

  imitate:               # language-conditioned keyframe imitation on shared-scene task pairs, clean and distractor splits
    matrix:
      model: ${episodic.models}
    cmd: >-
      python -m eval imitate --model runs/${item.model}/export --profile ${evaluate.profile}
      ${episodic.imitate_args} --cache ${evaluate.cache} --out results/eval/imitate/${item.model}
    deps:
      - runs/${item.model}/export
      - eval/imitate
      - eval/control
      - eval/results.py
      - eval/stats.py
      - eval/features.py
      - eval/featurizer.py
      - eval/heads.py
      - pipeline/sample/render.py
      - pipeline/sample/rollout.py
      - eval/__init__.py
      - eval/__main__.py
      - eval/precision.py
      - eval/images.py
      - eval/routing.py
      - models
      - pipeline/__init__.py
      - pipeline/io.py
      - pipeline/language_files.py
      - pipeline/progress.py
      - pipeline/layout.py
      - pipeline/errors.py
      - pipeline/reasons.py
      - pipeline/sample/__init__.py
      - pipeline/sample/build.py
      - pipeline/sample/captions.py
      - pipeline/sample/files.py
      - pipeline/sample/plan.py
    params:
      - evaluate.profile
      - episodic.imitate_args
    outs:
      - results/eval/imitate/${item.model}/details.json:
          cache: false
      - results/eval/imitate/${item.model}/items.json:
          cache: false
    metrics:
      - results/eval/imitate/${item.model}/metrics.json:
          cache: false

  imitate-baseline:
    matrix:
      model: ${episodic.baselines}
    cmd: >-
      python -m eval imitate --model ${item.model} --profile ${evaluate.profile}
      ${episodic.imitate_args} --cache ${evaluate.cache} --out results/eval/imitate/${item.model}
    deps:
      - eval/imitate
      - eval/control
      - eval/results.py
      - eval/stats.py
      - eval/features.py
      - eval/featurizer.py
      - eval/heads.py
      - pipeline/sample/render.py
      - pipeline/sample/rollout.py
      - eval/__init__.py
      - eval/__main__.py
      - eval/precision.py
      - eval/images.py
      - eval/routing.py
      - models
      - pipeline/__init__.py
      - pipeline/io.py
      - pipeline/language_files.py
      - pipeline/progress.py
      - pipeline/layout.py
      - pipeline/errors.py
      - pipeline/reasons.py
      - pipeline/sample/__init__.py
      - pipeline/sample/build.py
      - pipeline/sample/captions.py
      - pipeline/sample/files.py
      - pipeline/sample/plan.py
    params:
      - evaluate.profile
      - episodic.imitate_args
    outs:
      - results/eval/imitate/${item.model}/details.json:
          cache: false
      - results/eval/imitate/${item.model}/items.json:
          cache: false
    metrics:
      - results/eval/imitate/${item.model}/metrics.json:
          cache: false

  imitate-blind:         # the same model with every instruction removed: which-task must fall to chance
    cmd: >-
      python -m eval imitate --model runs/${episodic.blind}/export --language-blind --profile ${evaluate.profile}
      ${episodic.imitate_args} --cache ${evaluate.cache} --out results/eval/imitate/language-blind
    deps:
      - runs/${episodic.blind}/export
      - eval/imitate
      - eval/control
      - eval/results.py
      - eval/stats.py
      - eval/features.py
      - eval/featurizer.py
      - eval/heads.py
      - pipeline/sample/render.py
      - pipeline/sample/rollout.py
      - eval/__init__.py
      - eval/__main__.py
      - eval/precision.py
      - eval/images.py
      - eval/routing.py
      - models
      - pipeline/__init__.py
      - pipeline/io.py
      - pipeline/language_files.py
      - pipeline/progress.py
      - pipeline/layout.py
      - pipeline/errors.py
      - pipeline/reasons.py
      - pipeline/sample/__init__.py
      - pipeline/sample/build.py
      - pipeline/sample/captions.py
      - pipeline/sample/files.py
      - pipeline/sample/plan.py
    params:
      - evaluate.profile
      - episodic.blind
      - episodic.imitate_args
    outs:
      - results/eval/imitate/language-blind/details.json:
          cache: false
      - results/eval/imitate/language-blind/items.json:
          cache: false
    metrics:
      - results/eval/imitate/language-blind/metrics.json:
          cache: false
