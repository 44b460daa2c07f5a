# The claims experiment, opt-in: `dvc repro experiments/claims/dvc.yaml` from the repository root, into data/, runs/ and
# results/claims. Proxies and grasp / refer / imitate baselines are the root pipeline's (made first when missing). Deps:
# whole folders of shared code (the root dvc.yaml says why); the report lists its modules (this folder holds dvc.lock).
vars: ["../../params.yaml:workers,decode,tokenize,embed,evaluate,episodic"]
stages:                  # --- data: the root's data stages on more clips, tasks and cameras, none evaluated ---
  claims-sample:         # data/claims/clips
    wdir: ../..
    cmd: python -m pipeline sample --out ${sample.out} --clips ${sample.clips} --seed ${sample.seed}
      --tasks ${sample.tasks} --cameras ${sample.cameras} --workers ${workers}
    deps: [pipeline]
    params: [experiments/claims/params.yaml: [sample]]
    outs: [data/claims/clips]
  claims-ingest:         # data/claims/manifests/{clips,rejects}.parquet
    wdir: ../..
    cmd: python -m pipeline ingest --root ${sample.out} --manifests data/claims/manifests --splits train,validation
      --min-frames 5 --workers ${workers}
    deps: [data/claims/clips, pipeline]
    outs: [data/claims/manifests/clips.parquet, data/claims/manifests/rejects.parquet]
  claims-decode:         # data/claims/shards, data/claims/manifests/frames.parquet
    wdir: ../..
    cmd: python -m pipeline decode --root ${sample.out} --manifests data/claims/manifests --shards data/claims/shards
      --resolution ${decode.resolution} --quality ${decode.quality} --clips-per-shard ${decode.clips_per_shard}
      --threads ${decode.threads} --preprocess ${decode.preprocess} --crop-seed ${decode.crop_seed} --workers ${workers}
    deps: [data/claims/manifests/clips.parquet, pipeline]
    params: [params.yaml: [decode]]
    outs: [data/claims/shards, data/claims/manifests/frames.parquet, data/claims/manifests/decode-rejects.parquet]
  claims-index:          # data/claims/manifests/index/
    wdir: ../..
    cmd: python -m pipeline index --manifests data/claims/manifests --epochs ${index.epochs} --seed ${index.seed}
      --mode ${index.mode} --val-clips ${index.val_clips} --workers ${workers}
    deps: [data/claims/manifests/clips.parquet, data/claims/manifests/frames.parquet, pipeline]
    params: [experiments/claims/params.yaml: [index]]
    outs: [data/claims/manifests/index]
  claims-tokenize:       # data/claims/manifests/captions.parquet
    wdir: ../..
    cmd: python -m pipeline tokenize --manifests data/claims/manifests --tokenizer ${tokenize.tokenizer}
      --max-length ${tokenize.max_length}
    deps: [data/claims/manifests/clips.parquet, pipeline]
    params: [params.yaml: [tokenize]]
    outs: [data/claims/manifests/captions.parquet]
  claims-embed:          # data/claims/manifests/language/
    wdir: ../..
    cmd: python -m pipeline embed --manifests data/claims/manifests --language ${embed.language}
      --batch-size ${embed.batch_size} --threads ${embed.threads}
    deps: [data/claims/manifests/captions.parquet, pipeline]
    params: [params.yaml: [embed]]
    outs: [data/claims/manifests/language]
  claims-pretrain:       # --- pretraining: runs/claims/<model>/ (init/: the weights before the first step) ---
    foreach: ${pretrain.models}
    do:
      wdir: ../..
      cmd: python -m train fit --config train/configs/claims/${item}.yaml
      deps: &train [data/claims/manifests/index, data/claims/manifests/frames.parquet,
        data/claims/manifests/captions.parquet, data/claims/manifests/language, data/claims/shards, train, models, pipeline]
      params: [train/configs/claims/base.yaml: null, "train/configs/claims/${item}.yaml": null]
      outs: ["runs/claims/${item}/export", "runs/claims/${item}/init",
        "runs/claims/${item}/csv/metrics.csv": {cache: false}]   # the loss curves of the report
      metrics: ["runs/claims/${item}/metrics.json": {cache: false}]
  claims-probe:          # the scaling probe: v-cond at another size or budget
    matrix: {run: "${probe}"}
    wdir: ../..
    cmd: python -m train fit --config train/configs/claims/${item.run.name}.yaml
    deps: *train
    params: [train/configs/claims/base.yaml: null, "train/configs/claims/${item.run.name}.yaml": null]
    outs: ["runs/claims/${item.run.name}/export", "runs/claims/${item.run.name}/init",
      "runs/claims/${item.run.name}/csv/metrics.csv": {cache: false}]
    metrics: ["runs/claims/${item.run.name}/metrics.json": {cache: false}]
  # --- evaluation: results/claims/eval/<task>/... in the root's formats and protocols ---
  claims-probe-evaluate: &probe-evaluate   # grasp and refer of each probe run, at its own resolution
    matrix: {run: "${probe}", weights: [export], task: "${claims_eval.tasks}"}
    wdir: ../..
    cmd: python -m eval ${item.task} --model runs/claims/${item.run.name}/${item.weights} --data data/eval/${item.task}
      --out results/claims/eval/${item.task}/${item.weights}/${item.run.name} --profile ${evaluate.profile}
      --seeds ${claims_eval.seeds} --workers ${workers} --cache ${evaluate.cache} --resolution ${item.run.resolution}
    deps: ["runs/claims/${item.run.name}/${item.weights}", "data/eval/${item.task}", eval, models, pipeline]
    params: &eval-params [params.yaml: [evaluate.profile], experiments/claims/params.yaml: [claims_eval.seeds]]
    outs: ["results/claims/eval/${item.task}/${item.weights}/${item.run.name}/details.json": {cache: false},
      "results/claims/eval/${item.task}/${item.weights}/${item.run.name}/items.json": {cache: false},
      "results/claims/eval/${item.task}/${item.weights}/${item.run.name}/metrics.json": {cache: false}]
  claims-probe-init:     # ... and of its own initialisation (the probe-evaluate stage over probe_init)
    <<: *probe-evaluate
    matrix: {run: "${probe_init}", weights: [init], task: "${claims_eval.tasks}"}
  claims-evaluate: &evaluate   # grasp and refer of every trained model
    matrix: {model: "${pretrain.models}", weights: [export], task: "${claims_eval.tasks}"}
    wdir: ../..
    cmd: python -m eval ${item.task} --model runs/claims/${item.model}/${item.weights} --data data/eval/${item.task}
      --out results/claims/eval/${item.task}/${item.weights}/${item.model} --profile ${evaluate.profile}
      --seeds ${claims_eval.seeds} --workers ${workers} --cache ${evaluate.cache}
    deps: ["runs/claims/${item.model}/${item.weights}", "data/eval/${item.task}", eval, models, pipeline]
    params: *eval-params
    outs: ["results/claims/eval/${item.task}/${item.weights}/${item.model}/details.json": {cache: false},
      "results/claims/eval/${item.task}/${item.weights}/${item.model}/items.json": {cache: false},
      "results/claims/eval/${item.task}/${item.weights}/${item.model}/metrics.json": {cache: false}]
  claims-evaluate-init:  # ... and of the own random initialisation of claims_eval.init
    <<: *evaluate
    matrix: {model: "${claims_eval.init}", weights: [init], task: "${claims_eval.tasks}"}
  claims-control:        # single-task control of the trained models, MAP / mean / CLS pooling
    foreach: ${claims_eval.control}
    do:
      wdir: ../..
      cmd: python -m eval control --model runs/claims/${item.model}/export --extractor ${item.extractor}
        --profile ${evaluate.profile} ${claims_eval.control_args} --workers ${workers} --cache ${evaluate.cache}
        --out results/claims/eval/control/${key}
      deps: ["runs/claims/${item.model}/export", eval, models, pipeline]
      params: &control-params [params.yaml: [evaluate.profile], experiments/claims/params.yaml: [claims_eval.control_args]]
      outs: ["results/claims/eval/control/${key}/details.json": {cache: false},
        "results/claims/eval/control/${key}/items.json": {cache: false},
        "results/claims/eval/control/${key}/metrics.json": {cache: false}]
  claims-control-baseline:   # ... and the root's control baselines under this protocol
    foreach: [oracle, random]
    do:
      wdir: ../..
      cmd: python -m eval control --model ${item} --profile ${evaluate.profile} ${claims_eval.control_args}
        --workers ${workers} --cache ${evaluate.cache} --out results/claims/eval/control/${item}
      deps: [eval, models, pipeline]
      params: *control-params
      outs: ["results/claims/eval/control/${item}/details.json": {cache: false},
        "results/claims/eval/control/${item}/items.json": {cache: false},
        "results/claims/eval/control/${item}/metrics.json": {cache: false}]
  claims-imitate:        # the root's protocol, so its oracle and random rows bound these
    foreach: ${claims_eval.imitate}
    do:
      wdir: ../..
      cmd: python -m eval imitate --model runs/claims/${item}/export --profile ${evaluate.profile}
        ${episodic.imitate_args} --cache ${evaluate.cache} --out results/claims/eval/imitate/${item}
      deps: ["runs/claims/${item}/export", eval, models, pipeline]
      params: [params.yaml: [evaluate.profile, episodic.imitate_args]]
      outs: ["results/claims/eval/imitate/${item}/details.json": {cache: false},
        "results/claims/eval/imitate/${item}/items.json": {cache: false},
        "results/claims/eval/imitate/${item}/metrics.json": {cache: false}]
  claims-intent:         # zero-shot intent scoring of V-Gen and R-R3M beside the baselines
    wdir: ../..
    cmd: python -m eval intent --model runs/claims/v-gen/export,runs/claims/r-r3m-vit/export,oracle,random,time
      --profile ${evaluate.profile} --out results/claims/eval/intent --cache ${evaluate.cache}
    deps: [runs/claims/v-gen/export, runs/claims/r-r3m-vit/export, eval, models, pipeline]
    params: [params.yaml: [evaluate.profile]]
    outs: [results/claims/eval/intent/details.json: {cache: false}, results/claims/eval/intent/items.json: {cache: false},
      results/claims/eval/intent/plots: {cache: false}, results/claims/eval/intent/metrics.json: {cache: false}]
  claims-report:         # results/claims/{claims.json, report.md, figures/}: committed to git
    wdir: ../..
    cmd: python -m experiments.claims --runs runs/claims --results results/claims/eval --baselines results/eval
      --out results/claims --params experiments/claims/params.yaml --header "Made by \`dvc repro experiments/claims/dvc.yaml\` at commit
      $(git rev-parse --short HEAD 2>/dev/null || echo unknown) (docs/claims.md says how long it took)"
    deps: [runs/claims/v-cond/metrics.json, runs/claims/v-cond/csv/metrics.csv, runs/claims/v-cond-nolang/metrics.json,
      runs/claims/v-cond-nolang/csv/metrics.csv, runs/claims/v-cond-shuffled/metrics.json,
      runs/claims/v-cond-shuffled/csv/metrics.csv, runs/claims/v-cond-shuffled/export, runs/claims/v-cond-shuffled/init,
      runs/claims/v-dual/metrics.json, runs/claims/v-dual/csv/metrics.csv,
      runs/claims/v-gen/metrics.json, runs/claims/v-gen/csv/metrics.csv, runs/claims/r-mvp/metrics.json,
      runs/claims/r-mvp/csv/metrics.csv, runs/claims/r-r3m-vit/metrics.json, runs/claims/r-r3m-vit/csv/metrics.csv,
      runs/claims/r-m3ae/metrics.json, runs/claims/r-m3ae/csv/metrics.csv, runs/claims/probe-short/metrics.json,
      runs/claims/probe-short/csv/metrics.csv, runs/claims/probe-wide/metrics.json, runs/claims/probe-wide/csv/metrics.csv,
      runs/claims/probe-short/init, runs/claims/v-cond/init,   # the report checks probe-short's init is v-cond's
      runs/claims/v-cond/export, runs/claims/r-mvp/export, runs/claims/r-mvp/init,   # ... and how far training moved them
      data/claims/clips, data/eval/refer,   # what the pretraining captions say of the refer proxy's words
      results/calibration/grasp/metrics.json, results/calibration/refer/metrics.json,   # each task's gate
      results/claims/eval, results/eval/grasp/oracle, results/eval/grasp/random, results/eval/grasp/pixels, results/eval/grasp/prior,
      results/eval/grasp/chance, results/eval/refer/oracle, results/eval/refer/random, results/eval/refer/pixels,
      results/eval/refer/random-object, results/eval/refer/newest-object, results/eval/imitate/oracle,
      results/eval/imitate/random, experiments/claims/__init__.py, experiments/claims/__main__.py, eval/report.py,
      experiments/claims/catalog.py, experiments/claims/curves.py, experiments/claims/effects.py, eval/stats.py,
      experiments/claims/report.py, experiments/__init__.py, eval/__init__.py, eval/command.py, eval/images.py,
      pipeline/__init__.py, pipeline/io.py, pipeline/sample, pipeline/proxies/__init__.py, pipeline/proxies/expressions.py,
      pipeline/proxies/tabletop.py, pipeline/render.py, pipeline/layout.py, pipeline/reasons.py, pipeline/errors.py]
    params: [experiments/claims/params.yaml: [claims_eval.init]]
    outs: [results/claims/claims.json: {cache: false}, results/claims/report.md: {cache: false},
      results/claims/figures: {cache: false}]
