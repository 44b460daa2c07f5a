# The claims experiment: `dvc repro experiments/claims/dvc.yaml` (README "Claims"). Every stage runs
# from the repository root; its data live under data/claims and runs/claims, its results under
# results/claims. The evaluation proxies and the grasp / refer / imitate baselines are the root
# pipeline's (same data, same protocol), so DVC makes them first when they are missing. The data and
# training stages depend on the whole pipeline/, train/ and models/ folders; the evaluations and the
# report list the modules they import, as the root stages do (tests/test_dvc_deps.py checks both).
vars:
  - ../../params.yaml:workers,decode,tokenize,embed,evaluate,episodic

stages:
  claims-sample:
    wdir: ../..
    cmd: >-
      python -m pipeline sample --out ${sample.out} --clips ${sample.clips} --seed ${sample.seed}
      --tasks ${sample.tasks} --cameras ${sample.cameras} --workers ${workers}
    deps: [pipeline]
    params:
      - experiments/claims/params.yaml: [sample]
    outs: [data/claims/clips]

  claims-ingest:
    wdir: ../..
    cmd: >-
      python -m pipeline ingest --root ${sample.out} --manifests data/claims/manifests --splits train,validation
      --min-frames 5 --workers ${workers}
    deps: [data/claims/clips, pipeline]
    outs: [data/claims/manifests/clips.parquet, data/claims/manifests/rejects.parquet]

  claims-decode:
    wdir: ../..
    cmd: >-
      python -m pipeline decode --root ${sample.out} --manifests data/claims/manifests --shards data/claims/shards
      --resolution ${decode.resolution} --quality ${decode.quality} --clips-per-shard ${decode.clips_per_shard}
      --threads ${decode.threads} --preprocess ${decode.preprocess} --crop-seed ${decode.crop_seed} --workers ${workers}
    deps: [data/claims/manifests/clips.parquet, pipeline]
    params:
      - params.yaml: [decode]
    outs:
      - data/claims/shards
      - data/claims/manifests/frames.parquet
      - data/claims/manifests/decode-rejects.parquet

  claims-index:
    wdir: ../..
    cmd: >-
      python -m pipeline index --manifests data/claims/manifests --epochs ${index.epochs} --seed ${index.seed}
      --mode ${index.mode} --val-clips ${index.val_clips} --workers ${workers}
    deps: [data/claims/manifests/clips.parquet, data/claims/manifests/frames.parquet, pipeline]
    params:
      - experiments/claims/params.yaml: [index]
    outs: [data/claims/manifests/index]

  claims-tokenize:
    wdir: ../..
    cmd: >-
      python -m pipeline tokenize --manifests data/claims/manifests --tokenizer ${tokenize.tokenizer}
      --max-length ${tokenize.max_length}
    deps: [data/claims/manifests/clips.parquet, pipeline]
    params:
      - params.yaml: [tokenize]
    outs: [data/claims/manifests/captions.parquet]

  claims-embed:
    wdir: ../..
    cmd: >-
      python -m pipeline embed --manifests data/claims/manifests --language ${embed.language}
      --batch-size ${embed.batch_size} --threads ${embed.threads}
    deps: [data/claims/manifests/captions.parquet, pipeline, models]
    params:
      - params.yaml: [embed]
    outs: [data/claims/manifests/language]

  claims-pretrain:       # train/configs/claims/<model>.yaml; init/ holds the weights before the first step
    foreach: ${pretrain.models}
    do:
      wdir: ../..
      cmd: python -m train fit --config train/configs/claims/${item}.yaml
      deps:
        - data/claims/manifests/index
        - data/claims/manifests/frames.parquet
        - data/claims/manifests/captions.parquet
        - data/claims/manifests/language
        - data/claims/shards
        - train
        - models
        - pipeline
      params:
        - train/configs/claims/base.yaml:
        - train/configs/claims/${item}.yaml:
      outs:
        - runs/claims/${item}/export
        - runs/claims/${item}/init
        - runs/claims/${item}/csv/metrics.csv:   # the loss curves of the report
            cache: false
      metrics:
        - runs/claims/${item}/metrics.json:
            cache: false

  claims-probe:          # the scaling probe: v-cond at another size or budget
    matrix:
      run: ${probe}
    wdir: ../..
    cmd: python -m train fit --config train/configs/claims/${item.run.name}.yaml
    deps:
      - data/claims/manifests/index
      - data/claims/manifests/frames.parquet
      - data/claims/manifests/captions.parquet
      - data/claims/manifests/language
      - data/claims/shards
      - train
      - models
      - pipeline
    params:
      - train/configs/claims/base.yaml:
      - train/configs/claims/${item.run.name}.yaml:
    outs:
      - runs/claims/${item.run.name}/export
      - runs/claims/${item.run.name}/init
      - runs/claims/${item.run.name}/csv/metrics.csv:
          cache: false
    metrics:
      - runs/claims/${item.run.name}/metrics.json:
          cache: false

  claims-probe-evaluate: &probe-evaluate   # grasp and refer of each probe run, at its own resolution
    matrix:
      run: ${probe}
      weights: [export]
      task: ${claims_eval.tasks}
    wdir: ../..
    cmd: >-
      python -m eval ${item.task} --model runs/claims/${item.run.name}/${item.weights} --data data/eval/${item.task}
      --out results/claims/eval/${item.task}/${item.weights}/${item.run.name} --profile ${evaluate.profile}
      --seeds ${claims_eval.seeds} --workers ${workers} --cache ${evaluate.cache} --resolution ${item.run.resolution}
    deps:
      - runs/claims/${item.run.name}/${item.weights}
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
      - params.yaml: [evaluate.profile]
      - experiments/claims/params.yaml: [claims_eval.seeds]
    outs:
      - results/claims/eval/${item.task}/${item.weights}/${item.run.name}/details.json:
          cache: false
      - results/claims/eval/${item.task}/${item.weights}/${item.run.name}/items.json:
          cache: false
      - results/claims/eval/${item.task}/${item.weights}/${item.run.name}/metrics.json:
          cache: false

  claims-probe-init:     # ... and of its own initialisation (the probe-evaluate stage over probe_init)
    <<: *probe-evaluate
    matrix:
      run: ${probe_init}
      weights: [init]
      task: ${claims_eval.tasks}

  claims-evaluate: &evaluate   # grasp and refer of every trained model
    matrix:
      model: ${pretrain.models}
      weights: [export]
      task: ${claims_eval.tasks}
    wdir: ../..
    cmd: >-
      python -m eval ${item.task} --model runs/claims/${item.model}/${item.weights} --data data/eval/${item.task}
      --out results/claims/eval/${item.task}/${item.weights}/${item.model} --profile ${evaluate.profile}
      --seeds ${claims_eval.seeds} --workers ${workers} --cache ${evaluate.cache}
    deps:
      - runs/claims/${item.model}/${item.weights}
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
      - params.yaml: [evaluate.profile]
      - experiments/claims/params.yaml: [claims_eval.seeds]
    outs:
      - results/claims/eval/${item.task}/${item.weights}/${item.model}/details.json:
          cache: false
      - results/claims/eval/${item.task}/${item.weights}/${item.model}/items.json:
          cache: false
      - results/claims/eval/${item.task}/${item.weights}/${item.model}/metrics.json:
          cache: false

  claims-evaluate-init:  # ... and of the own random initialisation of claims_eval.init
    <<: *evaluate
    matrix:
      model: ${claims_eval.init}
      weights: [init]
      task: ${claims_eval.tasks}

  claims-control:        # single-task control of the trained models, MAP / mean / CLS pooling
    foreach: ${claims_eval.control}
    do:
      wdir: ../..
      cmd: >-
        python -m eval control --model runs/claims/${item.model}/export --extractor ${item.extractor}
        --profile ${evaluate.profile} ${claims_eval.control_args} --cache ${evaluate.cache}
        --out results/claims/eval/control/${key}
      deps:
        - runs/claims/${item.model}/export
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
        - params.yaml: [evaluate.profile]
        - experiments/claims/params.yaml: [claims_eval.control_args]
      outs:
        - results/claims/eval/control/${key}/details.json:
            cache: false
        - results/claims/eval/control/${key}/items.json:
            cache: false
        - results/claims/eval/control/${key}/metrics.json:
            cache: false

  claims-control-baseline:
    foreach: [oracle, random]
    do:
      wdir: ../..
      cmd: >-
        python -m eval control --model ${item} --profile ${evaluate.profile} ${claims_eval.control_args}
        --cache ${evaluate.cache} --out results/claims/eval/control/${item}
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
        - params.yaml: [evaluate.profile]
        - experiments/claims/params.yaml: [claims_eval.control_args]
      outs:
        - results/claims/eval/control/${item}/details.json:
            cache: false
        - results/claims/eval/control/${item}/items.json:
            cache: false
        - results/claims/eval/control/${item}/metrics.json:
            cache: false

  claims-imitate:        # the root's protocol, so its oracle and random rows bound these
    foreach: ${claims_eval.imitate}
    do:
      wdir: ../..
      cmd: >-
        python -m eval imitate --model runs/claims/${item}/export --profile ${evaluate.profile}
        ${episodic.imitate_args} --cache ${evaluate.cache} --out results/claims/eval/imitate/${item}
      deps:
        - runs/claims/${item}/export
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
        - params.yaml: [evaluate.profile, episodic.imitate_args]
      outs:
        - results/claims/eval/imitate/${item}/details.json:
            cache: false
        - results/claims/eval/imitate/${item}/items.json:
            cache: false
        - results/claims/eval/imitate/${item}/metrics.json:
            cache: false

  claims-intent:
    wdir: ../..
    cmd: >-
      python -m eval intent --model runs/claims/v-gen/export,runs/claims/r-r3m-vit/export,oracle,random,time
      --profile ${evaluate.profile} --out results/claims/eval/intent --cache ${evaluate.cache}
    deps:
      - runs/claims/v-gen/export
      - runs/claims/r-r3m-vit/export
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
      - params.yaml: [evaluate.profile]
    outs:
      - results/claims/eval/intent/details.json:
          cache: false
      - results/claims/eval/intent/items.json:
          cache: false
      - results/claims/eval/intent/plots:
          cache: false
      - results/claims/eval/intent/metrics.json:
          cache: false

  claims-report:         # results/claims/{claims.json, report.md, figures/}: committed to git
    wdir: ../..
    cmd: >-
      python -m eval.claims --runs runs/claims --results results/claims/eval --baselines results/eval
      --out results/claims --params experiments/claims/params.yaml --header "Made by \`dvc repro experiments/claims/dvc.yaml\` at commit
      $(git rev-parse --short HEAD 2>/dev/null || echo unknown) (the README's Claims section says how long it took)"
    deps:
      - runs/claims/v-cond/metrics.json
      - runs/claims/v-cond/csv/metrics.csv
      - runs/claims/v-cond-nolang/metrics.json
      - runs/claims/v-cond-nolang/csv/metrics.csv
      - runs/claims/v-dual/metrics.json
      - runs/claims/v-dual/csv/metrics.csv
      - runs/claims/v-gen/metrics.json
      - runs/claims/v-gen/csv/metrics.csv
      - runs/claims/r-mvp/metrics.json
      - runs/claims/r-mvp/csv/metrics.csv
      - runs/claims/r-r3m-vit/metrics.json
      - runs/claims/r-r3m-vit/csv/metrics.csv
      - runs/claims/r-m3ae/metrics.json
      - runs/claims/r-m3ae/csv/metrics.csv
      - runs/claims/probe-short/metrics.json
      - runs/claims/probe-short/csv/metrics.csv
      - runs/claims/probe-wide/metrics.json
      - runs/claims/probe-wide/csv/metrics.csv
      - runs/claims/probe-short/init       # the report checks it is v-cond's, whose evaluation it reuses
      - runs/claims/v-cond/init
      - results/claims/eval
      - results/eval/grasp/oracle/items.json
      - results/eval/grasp/random/items.json
      - results/eval/grasp/prior/items.json
      - results/eval/grasp/chance/items.json
      - results/eval/refer/oracle/items.json
      - results/eval/refer/random/items.json
      - results/eval/refer/mean-box/items.json
      - results/eval/refer/random-object/items.json
      - results/eval/refer/newest-object/items.json
      - results/eval/imitate/oracle/items.json
      - results/eval/imitate/random/items.json
      - eval/claims
      - eval/report.py
      - eval/stats.py
      - eval/results.py
      - eval/__init__.py
      - pipeline/__init__.py
      - pipeline/io.py
      - pipeline/language_files.py
      - pipeline/progress.py
    params:
      - experiments/claims/params.yaml: [claims_eval.init]
    outs:
      - results/claims/claims.json:
          cache: false
      - results/claims/report.md:
          cache: false
      - results/claims/figures:
          cache: false
