import os
import sys
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
if int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1")) > 1:     # one torch thread per worker (and per stage
    os.environ.setdefault("OMP_NUM_THREADS", "1")                  # the tiny pipeline starts): workers fill the cores
os.environ.setdefault("HF_HUB_OFFLINE", "1")
sys.path.insert(0, str(Path(__file__).parent))

from synth import make_dataset  # noqa: E402


def pytest_addoption(parser):
    parser.addoption("--all", action="store_true", help="also run the tests marked `slow`: what CI runs")


FIRST = ("test_dvc.py",)   # the tiny pipeline, minutes on one worker: started first, the others share the rest


def pytest_collection_modifyitems(config, items):
    """The default tier: every test not marked `slow`; `--all`: every test. The files in FIRST come first,
    so pytest-xdist (`--dist loadfile` hands files out in this order) starts the longest one at once."""
    items.sort(key=lambda item: item.path.name not in FIRST)      # stable: the rest keep their order
    if config.getoption("--all"):
        return
    slow = [item for item in items if item.get_closest_marker("slow")]
    if slow:
        config.hook.pytest_deselected(items=slow)
        items[:] = [item for item in items if not item.get_closest_marker("slow")]


@pytest.fixture(scope="session")
def dataset(tmp_path_factory) -> Path:
    """A small clean 20BN-layout dataset shared by read-only tests (do not modify it)."""
    root = tmp_path_factory.mktemp("sthsth")
    make_dataset(root, n_train=10, n_val=3, n_test=2)
    return root


@pytest.fixture(scope="session")
def built(dataset, tmp_path_factory):
    """ingest + decode + index + tokenize of `dataset`, run once: (root, manifests, shards)."""
    from pipeline.decode import DecodeConfig, decode
    from pipeline.index import build_index
    from pipeline.ingest import ingest
    from pipeline.tokenize import tokenize

    out = tmp_path_factory.mktemp("built")
    m, s = out / "manifests", out / "shards"
    ingest(dataset, m)
    decode(dataset, m, s, DecodeConfig(clips_per_shard=4))
    build_index(m, epochs=3, seed=5)
    tokenize(m)
    return dataset, m, s


def tree_bytes(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}
