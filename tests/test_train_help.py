"""`python -m train fit --help`: every --model.* and --data.* option has a description (from the
docstrings LightningCLI reads), and the ones with a fixed set of values list their choices."""
import re
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_every_model_and_data_option_is_described():
    out = subprocess.run([sys.executable, "-m", "train", "fit", "--help"], cwd=REPO, capture_output=True,
                         text=True, env={"HF_HUB_OFFLINE": "1", "PATH": "/usr/bin:/bin"}, timeout=300).stdout
    options = re.split(r"\n  (?=--)", out.split("\noptions:", 1)[-1])
    described, bare = [], []
    for block in options:
        name = block.split()[0]
        if not re.match(r"--(model|data)\.\w+$", name):
            continue
        text = " ".join(block.split()[1:])
        text = re.sub(r"^[A-Z_]+|\{[^}]*\}", "", text).strip()          # the metavar / choices
        (bare if text.startswith("(type:") or not text else described).append(name)
    assert len(described) > 40 and not bare, f"options without a description: {bare}"
    assert "--model.optimizer {adamw,adam}" in out and "--data.frame_rule" in out
