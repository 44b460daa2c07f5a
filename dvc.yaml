# The pipeline as a table: stages generated (matrix / foreach) over params.yaml's models, tasks and baselines.
# Deps: the code a command imports (tests/test_dvc_deps.py checks). DVC takes no list spliced into `deps` and YAML
# joins no lists, so a list is shared whole, by a stage merged from another (`<<:`) with its own paths interpolated.
# Stages that take minutes and import little list files (an intent edit reruns no grasp evaluation); episodic stages,
# importing most of eval/ and pipeline/, quick ones and experiments/claims/dvc.yaml take folders (eval, models, pipeline).
plots:                   # `dvc plots show` (offline: .dvc/plots/offline.html inlines vega); `dvc plots diff HEAD~1`
  - results/curves: {template: by-model, x: step, y: value}   # a chart per loss term (val-loss, ...), a line per model
  - results/report       # the report's figures: headline metric per task with intervals and baselines
  - results/eval/intent/plots
  - results/calibration/grasp/calibration.png
  - results/calibration/refer/calibration.png
stages:                  # --- data: clips, manifests, shards, training examples, captions, language features ---
  sample:                # data/sample: the embedded dataset, MuJoCo-rendered clips in the Sth-Sth layout
    cmd: python -m pipeline sample --out ${sample.out} --clips ${sample.clips} --seed ${sample.seed} --workers ${workers}
    deps: [pipeline/sample, pipeline/render.py, pipeline/layout.py, pipeline/reasons.py, pipeline/__init__.py,
      pipeline/__main__.py, pipeline/errors.py, pipeline/io.py, pipeline/proxies/__init__.py,
      pipeline/proxies/expressions.py, pipeline/proxies/tabletop.py]   # the grounded clips share the refer proxy's words
    params: [sample]
    outs: ["${sample.out}"]
  ingest:                # manifests/clips.parquet: the usable clips, captioned; rejects.parquet: the others and why
    cmd: python -m pipeline ingest --root ${data.root} --manifests manifests --splits ${ingest.splits}
      --min-frames ${ingest.min_frames} --max-caption-chars ${ingest.max_caption_chars}
      --val-fraction ${ingest.val_fraction} --confine ${ingest.confine} --workers ${workers}
    deps: ["${data.root}", pipeline/ingest.py, pipeline/probe.py, pipeline/video.py, pipeline/layout.py, pipeline/reasons.py,
      pipeline/manifest_layout.py, pipeline/source.py, pipeline/frame_folder.py,
      pipeline/manifest.py, pipeline/parts.py, pipeline/progress.py, pipeline/__init__.py, pipeline/__main__.py,
      pipeline/errors.py, pipeline/io.py]
    params: [data.root, ingest]
    outs: [manifests/clips.parquet, manifests/rejects.parquet]
  decode:                # shards/: the frames as JPEG tar shards; manifests/frames.parquet: where each frame is
    cmd: python -m pipeline decode --root ${data.root} --manifests manifests --shards shards --resolution ${decode.resolution}
      --quality ${decode.quality} --clips-per-shard ${decode.clips_per_shard} --threads ${decode.threads}
      --preprocess ${decode.preprocess} --crop-seed ${decode.crop_seed} --workers ${workers}
    deps: [manifests/clips.parquet, pipeline/decode.py, pipeline/frames.py, pipeline/tario.py, pipeline/video.py,
      pipeline/source.py, pipeline/frame_folder.py, pipeline/layout.py, pipeline/reasons.py, pipeline/manifest.py,
      pipeline/parts.py, pipeline/progress.py, pipeline/__init__.py, pipeline/__main__.py, pipeline/errors.py, pipeline/io.py]
    params: [decode]
    # shards: kept and verified when a killed run resumes; hashed in dvc.lock, not cached (twice the disk)
    outs: [shards: {persist: true, cache: false}, manifests/frames.parquet, manifests/decode-rejects.parquet]
  index:                 # manifests/index/: the sampled training examples of every epoch
    cmd: python -m pipeline index --manifests manifests --epochs ${index.epochs} --seed ${index.seed}
      --mode ${index.mode} --val-clips ${index.val_clips} --workers ${workers}
    deps: [manifests/clips.parquet, manifests/frames.parquet, pipeline/index.py, pipeline/sampling.py, pipeline/manifest.py,
      pipeline/parts.py, pipeline/progress.py, pipeline/__init__.py, pipeline/__main__.py, pipeline/errors.py, pipeline/io.py]
    params: [index]
    outs: [manifests/index]
  tokenize:              # manifests/captions.parquet: the captions as WordPiece ids
    cmd: python -m pipeline tokenize --manifests manifests --tokenizer ${tokenize.tokenizer} --max-length ${tokenize.max_length}
    deps: [manifests/clips.parquet, pipeline]   # seconds to rerun: the whole package
    params: [tokenize]
    outs: [manifests/captions.parquet]
  embed:                 # manifests/language/: the frozen language model's features of every caption
    cmd: python -m pipeline embed --manifests manifests --language ${embed.language}
      --batch-size ${embed.batch_size} --threads ${embed.threads}
    deps: [manifests/captions.parquet, pipeline/embed.py, pipeline/language.py, pipeline/language_files.py,
      pipeline/manifest.py, pipeline/progress.py, pipeline/__init__.py, pipeline/__main__.py, pipeline/errors.py, pipeline/io.py]
    params: [embed]
    outs: [manifests/language]
  pretrain:              # --- pretraining: runs/<model>/{export, metrics.json}, results/train-logs/<model>.csv ---
    foreach: ${pretrain.models}
    do:
      cmd: python -m train fit --config train/configs/${item}.yaml
        && mkdir -p results/train-logs && cp runs/${item}/csv/metrics.csv results/train-logs/${item}.csv
      deps: [manifests/index, manifests/frames.parquet, manifests/captions.parquet, manifests/language, shards, train,
        models, pipeline/embed.py, pipeline/index.py, pipeline/language.py, pipeline/language_files.py, pipeline/manifest.py,
        pipeline/parts.py, pipeline/reader.py, pipeline/sampling.py, pipeline/tario.py, pipeline/progress.py,
        pipeline/__init__.py, pipeline/io.py]
      params: [train/configs/base.yaml: null, "train/configs/${item}.yaml": null]
      outs: ["runs/${item}/export", "results/train-logs/${item}.csv": {cache: false}]   # checkpoints: kept, untracked
      metrics: ["runs/${item}/metrics.json": {cache: false}]
  curves:                # results/curves/: a long CSV per loss term, every model in it (what `dvc plots show` overlays)
    cmd: python -m eval curves --logs results/train-logs --out results/curves
    deps: [results/train-logs, eval/curves.py, eval/cli.py, eval/command.py, eval/images.py, eval/__init__.py, eval/__main__.py,
      pipeline/__init__.py, pipeline/io.py]
    outs: [results/curves: {cache: false}]
  # --- evaluation: proxies in the real formats (not cached: regenerated from their seeds), then every model and baseline
  # on every task: results/eval/<task>/<model>/{metrics.json {metric: {mean, ci95, n}}, details.json, items.json} ---
  proxy-grasp:           # data/eval/grasp (357 MB; 200 of its images a test split under shift): MuJoCo scenes in the ARC grasp-affordance layout
    cmd: python -m pipeline proxy-grasp --out data/eval/grasp --n-train ${proxy.grasp.n_train}
      --n-test ${proxy.grasp.n_test} --n-shift ${proxy.grasp.n_shift} --seed ${proxy.grasp.seed} --workers ${workers}
    deps: [pipeline/proxies/grasp.py, pipeline/proxies/files.py, pipeline/proxies/__init__.py, pipeline/render.py,
      pipeline/parts.py, pipeline/__init__.py, pipeline/__main__.py, pipeline/errors.py, pipeline/io.py]
    params: [proxy.grasp]
    outs: [data/eval/grasp: {cache: false}]
  proxy-refer:           # data/eval/refer (68 MB): MuJoCo tabletop sequences in the OCID-Ref layout
    cmd: python -m pipeline proxy-refer --out data/eval/refer --sequences ${proxy.refer.sequences}
      --seed ${proxy.refer.seed} --workers ${workers}
    deps: [pipeline/proxies, pipeline/render.py, pipeline/parts.py, pipeline/__init__.py, pipeline/__main__.py,
      pipeline/errors.py, pipeline/io.py]
    params: [proxy.refer]
    outs: [data/eval/refer: {cache: false}]
  evaluate: &evaluate    # every trained model on grasp and refer (evaluate-released sets `interface` and `suffix`)
    matrix: {model: "${evaluate.models}", task: "${evaluate.tasks}"}
    vars: [{interface: "", suffix: ""}]
    cmd: python -m eval ${item.task} --model runs/${item.model}/export${interface} --data data/eval/${item.task}
      --out results/eval/${item.task}/${item.model}${suffix} --profile ${evaluate.profile} --seeds ${evaluate.seeds}
      --workers ${workers} --cache ${evaluate.cache}
    deps: ["runs/${item.model}/export", "data/eval/${item.task}", "eval/${item.task}", eval/features.py, eval/featurizer.py,
      eval/fit.py, eval/heads.py, eval/routing.py, eval/images.py, eval/stats.py, eval/seeds.py, eval/plugins.py,
      eval/results.py, eval/precision.py, eval/baselines.py, eval/oracle.py, eval/ladder.py, eval/__init__.py, eval/__main__.py, eval/cli.py, eval/command.py, eval/driver.py, eval/protocol.py, eval/profiles, models,
      pipeline/language.py, pipeline/language_files.py, pipeline/progress.py, pipeline/__init__.py, pipeline/io.py]
    params: [evaluate.profile, evaluate.seeds]
    outs: ["results/eval/${item.task}/${item.model}${suffix}/details.json": {cache: false},
      "results/eval/${item.task}/${item.model}${suffix}/items.json": {cache: false}]
    metrics: ["results/eval/${item.task}/${item.model}${suffix}/metrics.json": {cache: false}]
  evaluate-released:     # R-R3M as the authors release it, one mean-pooled vector an image: <task>/<model>-released/
    <<: *evaluate
    matrix: {model: "${evaluate.released}", task: "${evaluate.tasks}"}
    vars: [{interface: " --interface released", suffix: -released}]
  evaluate-blind:        # refer by selection with no sentence reaching backbone or head: <model>-blind/
    <<: *evaluate
    matrix: {model: "${evaluate.models}", task: [refer]}
    vars: [{interface: " --blind", suffix: -blind}]
  baseline-grasp:        # oracle (token-resolution ground truth), random (frozen random net), pixels, prior (mean label map), chance
    foreach: ${evaluate.baselines.grasp}
    do: &baseline        # evaluate's code without weights; baseline-refer sets `task`
      vars: [{task: grasp}]
      cmd: python -m eval ${task} --model ${item} --data data/eval/${task} --out results/eval/${task}/${item}
        --profile ${evaluate.profile} --seeds ${evaluate.seeds} --workers ${workers} --cache ${evaluate.cache}
      deps: ["data/eval/${task}", "eval/${task}", eval/features.py, eval/featurizer.py, eval/fit.py, eval/heads.py,
        eval/routing.py, eval/images.py, eval/stats.py, eval/seeds.py, eval/plugins.py, eval/results.py, eval/precision.py,
        eval/baselines.py, eval/oracle.py, eval/ladder.py, eval/__init__.py, eval/__main__.py, eval/cli.py, eval/command.py, eval/driver.py, eval/protocol.py, eval/profiles, models, pipeline/language.py,
        pipeline/language_files.py, pipeline/progress.py, pipeline/__init__.py, pipeline/io.py]
      params: [evaluate.profile, evaluate.seeds]
      outs: ["results/eval/${task}/${item}/details.json": {cache: false},
        "results/eval/${task}/${item}/items.json": {cache: false}]
      metrics: ["results/eval/${task}/${item}/metrics.json": {cache: false}]
  baseline-refer:        # oracle, random, pixels, random-object, newest-object (sentence-blind pickers)
    foreach: ${evaluate.baselines.refer}
    do: {<<: *baseline, vars: [{task: refer}]}
  calibrate:             # results/calibration/<task>/: a ladder of featurizers of known quality, what the task can detect
    foreach: ${evaluate.tasks}
    do:                  # the oracle and random runs are reused (first seeds) when run alike: see eval/calibrate.py
      cmd: python -m eval calibrate ${item} --data data/eval/${item} --out results/calibration/${item}
        --profile ${evaluate.profile} --seeds ${calibrate.seeds} --noise ${calibrate.noise} --workers ${workers}
        --reuse results/eval/${item} --cache ${evaluate.cache}
      deps: ["data/eval/${item}", "results/eval/${item}/oracle", "results/eval/${item}/random", "eval/${item}",
        eval/calibrate.py, eval/ladder.py, eval/report.py, eval/features.py, eval/featurizer.py, eval/fit.py, eval/heads.py,
        eval/routing.py, eval/images.py, eval/stats.py, eval/seeds.py, eval/plugins.py, eval/results.py, eval/precision.py,
        eval/baselines.py, eval/oracle.py, eval/__init__.py, eval/__main__.py, eval/cli.py, eval/command.py, eval/driver.py, eval/protocol.py, eval/profiles, models, pipeline/language.py,
        pipeline/language_files.py, pipeline/progress.py, pipeline/__init__.py, pipeline/io.py]
      params: [evaluate.profile, calibrate]
      outs: ["results/calibration/${item}/details.json": {cache: false},
        "results/calibration/${item}/calibration.png": {cache: false}]
      metrics: ["results/calibration/${item}/metrics.json": {cache: false}]
  report:                # results/report.{md,json}, results/report/: every model and baseline, intervals, calibration
    cmd: python -m eval report --results results/eval --calibration results/calibration --out results
    deps: [results/eval/grasp, results/eval/refer, results/eval/control, results/eval/imitate, results/eval/intent,
      results/calibration, eval, pipeline]   # seconds to rerun: whole packages
    outs: [results/report.md: {cache: false}, results/report.json: {cache: false}, results/report: {cache: false}]
  # --- episodic: live MuJoCo rollouts; the -baseline stages: the same for episodic.baselines ---
  intent:                # zero-shot intent scoring on held-out expert episodes of shared-scene task pairs
    cmd: python -m eval intent --model ${intent.models} --profile ${evaluate.profile}
      --out results/eval/intent --cache ${evaluate.cache}
    deps: [runs/v-gen/export, runs/r-r3m-vit/export, eval, models, pipeline]
    params: [intent, evaluate.profile]
    outs: [results/eval/intent/details.json: {cache: false}, results/eval/intent/items.json: {cache: false},
      results/eval/intent/plots: {cache: false}]
    metrics: [results/eval/intent/metrics.json: {cache: false}]
  control: &control      # single-task visuomotor control: BC on frozen features (no language), Meta-World rollouts
    matrix: {model: "${episodic.models}"}
    cmd: python -m eval control --model runs/${item.model}/export --profile ${evaluate.profile}
      ${episodic.control_args} --workers ${workers} --cache ${evaluate.cache} --out results/eval/control/${item.model}
    deps: ["runs/${item.model}/export", eval, models, pipeline]
    params: [evaluate.profile, episodic.control_args]
    outs: ["results/eval/control/${item.model}/details.json": {cache: false},
      "results/eval/control/${item.model}/items.json": {cache: false}]
    metrics: ["results/eval/control/${item.model}/metrics.json": {cache: false}]
  control-baseline:      # oracle (ground-truth object state, the upper bound), random (a frozen random network)
    <<: *control
    matrix: {model: "${episodic.baselines}"}
    cmd: python -m eval control --model ${item.model} --profile ${evaluate.profile}
      ${episodic.control_args} --workers ${workers} --cache ${evaluate.cache} --out results/eval/control/${item.model}
    deps: [eval, models, pipeline]
  imitate: &imitate      # language-conditioned keyframe imitation on shared-scene task pairs, clean and distractor splits
    matrix: {model: "${episodic.models}"}
    cmd: python -m eval imitate --model runs/${item.model}/export --profile ${evaluate.profile}
      ${episodic.imitate_args} --cache ${evaluate.cache} --out results/eval/imitate/${item.model}
    deps: ["runs/${item.model}/export", eval, models, pipeline]
    params: [evaluate.profile, episodic.imitate_args]
    outs: ["results/eval/imitate/${item.model}/details.json": {cache: false},
      "results/eval/imitate/${item.model}/items.json": {cache: false}]
    metrics: ["results/eval/imitate/${item.model}/metrics.json": {cache: false}]
  imitate-baseline:      # oracle and random under the same protocol
    <<: *imitate
    matrix: {model: "${episodic.baselines}"}
    cmd: python -m eval imitate --model ${item.model} --profile ${evaluate.profile}
      ${episodic.imitate_args} --cache ${evaluate.cache} --out results/eval/imitate/${item.model}
    deps: [eval, models, pipeline]
  imitate-blind:         # the same model with every instruction removed: which-task must fall to chance
    cmd: python -m eval imitate --model runs/${episodic.blind}/export --language-blind --profile ${evaluate.profile}
      ${episodic.imitate_args} --cache ${evaluate.cache} --out results/eval/imitate/language-blind
    deps: ["runs/${episodic.blind}/export", eval, models, pipeline]
    params: [evaluate.profile, episodic.blind, episodic.imitate_args]
    outs: [results/eval/imitate/language-blind/details.json: {cache: false},
      results/eval/imitate/language-blind/items.json: {cache: false}]
    metrics: [results/eval/imitate/language-blind/metrics.json: {cache: false}]
