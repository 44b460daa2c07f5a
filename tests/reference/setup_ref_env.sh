#!/usr/bin/env bash
# Create (idempotently) a separate virtualenv holding the authors' reference package
# voltron-robotics==1.1.0, used ONLY as a test / benchmark baseline (never imported by our code).
#
#   bash tests/reference/setup_ref_env.sh VENV_DIR        # e.g. .venv-ref
#
# Recipe = a from-scratch install of the 1.1.0 wheel that works offline on Python 3.11, trimmed to
# what `import voltron` and the construction of VCond/VDual/VGen/VMVP/VR3M need (no gdown / wandb /
# data-pipeline extras):
#   1. torch==2.13.0 FIRST (the local CPU wheel in /opt/wheels); a constraints file then pins it so no
#      later step can pull a CUDA torch;
#   2. voltron-robotics==1.1.0 and torchvision==0.28.0 with --no-deps (the declared pins
#      hydra-core 1.1.1 / omegaconf 2.1.2 do not import on Python 3.11; PyPI torchvision is CUDA-linked,
#      tests/reference/refshim.py works around its missing ops);
#   3. numpy pillow einops transformers==4.57.6, hydra-core==1.3.2 omegaconf==2.3.0, and gdown: not for
#      downloading (there is no network to Google Drive here) but because voltron/models/materialize.py
#      imports it at module level, so `import voltron` fails without it. The data-pipeline extras of
#      the full install (h5py, pandas, rich, av, hurry.filesize, jsonlines) are NOT imported by
#      `import voltron` or by the model classes and are left out.
# A stamp file VENV_DIR/.ref-env-ok (holding the recipe hash) makes a second run a no-op.
set -euo pipefail

if [[ $# -ne 1 ]]; then
    echo "usage: $0 VENV_DIR" >&2
    exit 2
fi
VENV="$1"
PY="${PYTHON:-python3}"

RECIPE='v1 torch==2.13.0 | voltron-robotics==1.1.0 torchvision==0.28.0 (no-deps) | numpy pillow einops transformers==4.57.6 | hydra-core==1.3.2 omegaconf==2.3.0 | EXTRA'
EXTRA_PKGS=(gdown)
RECIPE="${RECIPE/EXTRA/${EXTRA_PKGS[*]}}"
HASH="$(printf '%s' "$RECIPE" | sha256sum | cut -c1-16)"
STAMP="$VENV/.ref-env-ok"

if [[ -f "$STAMP" ]] && [[ "$(cat "$STAMP")" == "$HASH" ]] && [[ -x "$VENV/bin/python" ]]; then
    echo "ref env $VENV is up to date (stamp $HASH); nothing to do"
    exit 0
fi

start=$(date +%s)
export PIP_DISABLE_PIP_VERSION_CHECK=1
[[ -x "$VENV/bin/python" ]] || "$PY" -m venv "$VENV"
# Keep the venv out of `git status` without touching the repo's .gitignore (Python >= 3.13 venv does the same).
[[ -f "$VENV/.gitignore" ]] || printf '# created by setup_ref_env.sh\n*\n' > "$VENV/.gitignore"
VPY="$VENV/bin/python"
# pip prints one "Location ... is ignored" warning per local index miss, and (expectedly) complains
# that voltron-robotics' declared deps are unmet / differ: both are filtered from the log.
pip_install() {
    "$VPY" -m pip install --quiet "$@" 2> >(grep -v -e "is ignored: it is neither" -e "voltron-robotics 1.1.0 requires" \
        -e "dependency resolver does not currently" >&2 || true)
}
PIP=(pip_install)

# 1. torch first, from the local CPU wheel (pip's find-links on this machine).
"${PIP[@]}" "torch==2.13.0"
TORCH_V="$("$VPY" -W ignore -c 'import torch; print(torch.__version__)')"
case "$TORCH_V" in
    2.13.0*) ;;
    *) echo "unexpected torch $TORCH_V in $VENV" >&2; exit 1 ;;
esac
CONSTRAINTS="$VENV/ref-constraints.txt"
printf 'torch==%s\n' "$TORCH_V" > "$CONSTRAINTS"
# pip's command-line -c replaces the machine-wide constraint list, so keep the machine's one too.
CFLAGS=(-c "$CONSTRAINTS")
[[ -f /etc/xdg/pip/constraints.txt ]] && CFLAGS+=(-c /etc/xdg/pip/constraints.txt)

# 2. the reference package and torchvision, without their declared dependencies.
"${PIP[@]}" "${CFLAGS[@]}" --no-deps "voltron-robotics==1.1.0"
"${PIP[@]}" "${CFLAGS[@]}" --no-deps "torchvision==0.28.0"

# 3. what import + model construction need.
"${PIP[@]}" "${CFLAGS[@]}" numpy pillow einops "transformers==4.57.6"
"${PIP[@]}" "${CFLAGS[@]}" "hydra-core==1.3.2" "omegaconf==2.3.0"
"${PIP[@]}" "${CFLAGS[@]}" "${EXTRA_PKGS[@]}"

# Check: torch untouched, and voltron imports through the shim.
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
PYTHONPATH="$HERE${PYTHONPATH:+:$PYTHONPATH}" "$VPY" - <<'PYEOF'
import refshim  # noqa: F401  (must precede voltron/torchvision)
import torch, transformers, voltron
from voltron import models as vm
assert torch.__version__.startswith("2.13.0"), torch.__version__
assert transformers.__version__ == "4.57.6", transformers.__version__
for name in ("VCond", "VDual", "VGen", "VMVP", "VR3M"):
    assert hasattr(vm, name), name
print("voltron import ok: torch", torch.__version__, "transformers", transformers.__version__)
PYEOF

printf '%s' "$HASH" > "$STAMP"
echo "ref env ready at $VENV in $(( $(date +%s) - start )) s"
