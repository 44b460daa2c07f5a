"""Demo files cannot run code (eval/control/demos/unpickle.py), and convert to arrays-only .npz."""
import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from eval.control.demos import load_demos, read_npz, write_npz
from eval.cli import main as eval_main


def main(argv):
    return eval_main(["convert-demos", *argv[1:]])

REPO = Path(__file__).resolve().parents[1]


class Payload:
    """Unpickling this runs os.system: what a hostile demo file would do."""

    def __init__(self, target):
        self.target = target

    def __reduce__(self):
        return os.system, (f"touch {self.target}",)


def good_path(T=5, res=8, seed=0) -> dict:
    g = np.random.default_rng(seed)
    return {"observations": g.random((T, 39)), "actions": g.random((T, 4)), "rewards": g.random(T),
            "images": g.integers(0, 255, (T, res, res, 3), dtype=np.uint8),
            "init_state": {"seed": 7, "qpos": g.random(3)}, "env_infos": {"success": np.zeros(T, bool)}}


def test_a_pickle_whose_payload_writes_a_file_is_refused_and_the_file_never_appears(tmp_path):
    target = tmp_path / "pwned"
    demo = tmp_path / "evil.pickle"
    demo.write_bytes(pickle.dumps([good_path(), Payload(target)]))
    with pytest.raises(ValueError, match=r"evil.pickle: forbidden global (posix|os)\.system"):
        load_demos(demo)
    assert not target.exists()
    code = main(["convert", str(demo), str(tmp_path / "out.npz")])     # the CLI: one line, exit 2
    assert code == 2 and not target.exists() and not (tmp_path / "out.npz").exists()


def test_the_cli_error_is_one_line_exit_2(tmp_path):
    target = tmp_path / "pwned"
    demo = tmp_path / "evil.pickle"
    demo.write_bytes(pickle.dumps(Payload(target)))
    p = subprocess.run([sys.executable, "-m", "eval", "convert-demos", str(demo), str(tmp_path / "o.npz")],
                       cwd=REPO, capture_output=True, text=True)
    assert p.returncode == 2 and p.stderr.startswith("error: ") and len(p.stderr.strip().splitlines()) == 1
    assert "forbidden global" in p.stderr and not target.exists()


def test_r3m_shaped_pickles_still_load_and_convert_to_an_equal_npz(tmp_path):
    paths = [good_path(seed=0), good_path(seed=1)]
    demo = tmp_path / "task.pickle"
    for protocol in (2, 4, 5):
        demo.write_bytes(pickle.dumps(paths, protocol=protocol))
        got = load_demos(demo)
        assert np.array_equal(got[1]["images"], paths[1]["images"]) and got[0]["init_state"]["seed"] == 7
    assert main(["convert", str(demo), str(tmp_path / "task.npz")]) == 0
    back = load_demos(tmp_path / "task.npz")
    assert len(back) == 2 and back[0]["init_state"]["seed"] == 7
    for a, b in zip(back, paths):
        for key in ("observations", "actions", "rewards", "images"):
            assert np.array_equal(a[key], b[key]) and a[key].dtype == b[key].dtype
        assert np.array_equal(a["env_infos"]["success"], b["env_infos"]["success"])
    with np.load(tmp_path / "task.npz", allow_pickle=False) as z:                 # arrays only
        assert "path0001/env_infos/success" in z.files


def test_npz_write_read_roundtrip_refuses_objects(tmp_path):
    write_npz([good_path()], tmp_path / "a.npz")
    assert read_npz(tmp_path / "a.npz")[0]["rewards"].shape == (5,)
    with pytest.raises(ValueError, match="does not convert"):
        write_npz([{**good_path(), "extra": [object()]}], tmp_path / "b.npz")
