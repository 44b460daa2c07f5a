#!/usr/bin/env bash
# The claims experiment on one GPU machine with no network, in one command from the repository root,
# with .claims-gpu/ beside it (made by experiments/claims-gpu/pack.py):
#
#   bash experiments/claims-gpu/run.sh
#
# It installs the carried wheels, decodes the carried clips (OpenCV for PyAV: opencv_av, by $VOLTRON_PYAV),
# draws the index, embeds the captions with the packed language model, renders the grasp and refer
# proxies, pretrains params.yaml's models at ViT-S/224 (configs/), evaluates them and their baselines
# (the models' forward pass on the GPU: gpu_featurizer.py) and writes results/claims-gpu/ (report.md,
# claims.json, figures/, timings.json); with $OUT set, those and the evaluation results go there too.
# CLAIMS_GPU_SMOKE=1 runs the same steps at toy size on a CPU (tests/test_claims_gpu.py).
set -euo pipefail
cd "$(dirname "$0")/../.."
P=experiments/claims-gpu C=.claims-gpu W=data/claims-gpu R=runs/claims-gpu E=results/claims-gpu
SITE=${CLAIMS_GPU_SITE:-/tmp/claims-gpu-site}
[ -f $C/lm.safetensors ] && [ -d $C/manifests ] || { echo "error: $C is not packed: run python $P/pack.py" >&2; exit 2; }
T0=$(date +%s)
rm -rf $W $R $E $C/lm && mkdir -p $W $E ${OUT:+"$OUT"}
times=()
stamp() {      # also to $OUT/progress.txt, which comes back even when the call runs past its limit
  local s=$(( $(date +%s) - T0 )); times+=("\"$1\": $s"); echo "[claims-gpu] $1 done at ${s} s" >&2
  [ -z "${OUT:-}" ] || echo "$1 $s" >> "$OUT/progress.txt"
}

if [ -d $C/gl ] && [ "$(id -u)" = 0 ]; then for f in $C/gl/*.deb; do dpkg -x "$f" /; done; ldconfig; fi
if compgen -G "$C/wheels/*.whl" >/dev/null; then
  python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target "$SITE" $C/wheels/*.whl
fi
export VOLTRON_PYAV=opencv_av PYTHONPATH=$PWD/$P:$SITE:$PWD${PYTHONPATH:+:$PYTHONPATH}
export MUJOCO_GL=${MUJOCO_GL:-egl} PYOPENGL_PLATFORM=${PYOPENGL_PLATFORM:-egl} PYTHONUNBUFFERED=1
export HF_HUB_OFFLINE=1 TRANSFORMERS_OFFLINE=1 OMP_WAIT_POLICY=PASSIVE
N=$(nproc); WK=$(( N > 2 ? N - 1 : 1 ))
param() { python3 -c "import sys, yaml; v = yaml.safe_load(open('$P/params.yaml')); [v := v[k] for k in sys.argv[1:]]; print(*v) if isinstance(v, list) else print(v)" "$@"; }
MODELS=$(param models) INIT=$(param eval init) SEEDS=$(param eval seeds) EPOCHS=$(param index epochs)
TRAIN=() GRASP=(--n-train 600 --n-test 400 --n-shift 200) SEQS=48
if [ "${CLAIMS_GPU_SMOKE:-0}" = 1 ]; then      # toy size: the same commands, minutes on a CPU
  TRAIN=(--trainer.accelerator cpu --trainer.precision 32 --trainer.max_epochs 2 --trainer.limit_train_batches 24
         --trainer.limit_val_batches 1 --trainer.log_every_n_steps 1 --model.size tiny --data.batch_size 2
         --data.num_workers 0)
  GRASP=(--n-train 24 --n-test 16 --n-shift 8) SEQS=3 SEEDS=1 EPOCHS=2
fi
stamp setup

python $P/lm.py expand $C/lm.safetensors --out $C/lm
python -m pipeline decode --root $C/clips --manifests $C/manifests --shards $W/shards --resolution 240 --quality 85 \
  --clips-per-shard 32 --threads 1 --preprocess v2 --crop-seed 0 --workers $WK
python -m pipeline index --manifests $C/manifests --epochs $EPOCHS --seed $(param index seed) \
  --mode $(param index mode) --val-clips $(param index val_clips) --workers $WK
python -m pipeline embed --manifests $C/manifests --language $C/lm --batch-size 64 --threads 1
stamp data
python -m pipeline proxy-grasp --out $W/eval/grasp "${GRASP[@]}" --seed 0 --workers $WK
python -m pipeline proxy-refer --out $W/eval/refer --sequences $SEQS --seed 0 --workers $WK
python $P/lm.py check $C/lm --manifests $C/manifests --refer $W/eval/refer
stamp proxies

for m in $MODELS; do
  python -m train fit --config $P/configs/$m.yaml "${TRAIN[@]}"
  stamp "pretrain $m"
done

evaluate() {   # task, --model spec, out folder, [weights for the plug-in]
  local lang=(); [ "$1" = refer ] && lang=(--language $C/lm)
  CLAIMS_GPU_MODEL=${4:-} python -m eval "$1" --model "$2" --data $W/eval/$1 --out "$3" --profile sample \
    --seeds $SEEDS --workers $SEEDS --cache $W/eval-cache "${lang[@]}"
}
PAR=$(( N / SEEDS > 1 ? N / SEEDS : 1 )) running=0   # evaluations at once, each training its SEEDS heads in parallel
spawn() { "$@" & running=$((running + 1)); if [ $running -ge $PAR ]; then wait -n; running=$((running - 1)); fi; }
drain() { while [ $running -gt 0 ]; do wait -n; running=$((running - 1)); done; }   # set -e: a failed one stops the run
for task in $(param eval tasks); do
  for b in $(param eval baselines $task); do spawn evaluate $task $b $E/baselines/$task/$b; done
  for m in $MODELS; do spawn evaluate $task gpu_featurizer:from_env $E/eval/$task/export/$m $R/$m/export; done
  for m in $INIT; do spawn evaluate $task gpu_featurizer:from_env $E/eval/$task/init/$m $R/$m/init; done
  drain
  stamp "evaluate $task"
done

device=$(python -c "import torch; print(torch.cuda.get_device_name() if torch.cuda.is_available() else 'CPU only')")
python -m experiments.claims --runs $R --results $E/eval --baselines $E/baselines --out $E --init $INIT \
  --calibrations results/calibration --clips $C/clips --refer $W/eval/refer \
  --tasks $(param eval tasks) --probes --batch $(python -c "import yaml; print(yaml.safe_load(open('$P/configs/base.yaml'))['data']['batch_size'])") \
  --header "Made by \`bash experiments/claims-gpu/run.sh\` at commit $(git rev-parse --short HEAD 2>/dev/null || echo unknown) on $device$([ "${CLAIMS_GPU_SMOKE:-0}" = 1 ] && echo ', SMOKE (toy size)')"
stamp report
(IFS=,; echo "{${times[*]}}") | python -c "import json, sys; json.dump(json.load(sys.stdin), open('$E/timings.json', 'w'), indent=1)"

if [ -n "${OUT:-}" ]; then     # what comes back from the device: at most 8 files
  cp $E/report.md $E/claims.json $E/timings.json "$OUT"/
  tar -czf "$OUT"/claims-gpu.tar.gz $E $R/*/metrics.json $R/*/csv/metrics.csv
fi
