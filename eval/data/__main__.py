"""python -m eval.data grasp --out DIR [--n-train 48 --n-test 16] [--seed 0] [--workers 1]
python -m eval.data refer --out DIR [--sequences 12] [--seed 0] [--workers 1]

Writes an ARC-layout (grasp) or OCID-Ref-layout (refer) proxy dataset; prints its summary as JSON.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m eval.data", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="kind", required=True)
    g = sub.add_parser("grasp", help="cluttered bins in the ARC suction-based-grasping layout")
    g.add_argument("--n-train", type=int, default=48, help="training images (default %(default)s)")
    g.add_argument("--n-test", type=int, default=16, help="test images (default %(default)s)")
    r = sub.add_parser("refer", help="tabletop sequences in the OCID-Ref layout")
    r.add_argument("--sequences", type=int, default=12,
                   help="tabletop sequences, split whole into train/val/test; at least 3 (default %(default)s)")
    for p in (g, r):
        p.add_argument("--out", type=Path, required=True, help="dataset folder to write")
        p.add_argument("--seed", type=int, default=0, help="seed of every scene (default %(default)s)")
        p.add_argument("--workers", type=int, default=1, help="rendering processes (same bytes for any count)")
    a = ap.parse_args(argv)
    if a.kind == "grasp":
        from .grasp import generate
        summary = generate(a.out, n_train=a.n_train, n_test=a.n_test, seed=a.seed, workers=a.workers)
    else:
        from .refer import generate
        summary = generate(a.out, sequences=a.sequences, seed=a.seed, workers=a.workers)
    print(json.dumps(summary, sort_keys=True, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
