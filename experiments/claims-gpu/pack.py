"""Build `.claims-gpu/`, everything the GPU run needs that the repository does not hold, within the
device's 64 MiB carry limit (tracked files included):

    clips/         a subset of the claims set in the 20BN layout (params.yaml `clips`, spread over its listing)
    manifests/     ingest and tokenize of that subset, made here (DuckDB and PyAV stay behind)
    lm.safetensors the frozen language model, packed (experiments/claims-gpu/lm.py)
    wheels/        the packages the GPU image lacks (params.yaml `wheels`; `--wheels DIR` or `--download`)
    gl/            the EGL loader packages MuJoCo renders through there (`--gl`, via apt-get download)

    python experiments/claims-gpu/pack.py [--from data/claims/clips] [--refer data/eval/refer]
        [--out .claims-gpu] [--clips N] [--download | --wheels DIR] [--gl]

It prints the sizes as JSON and exits 2 when the whole would not travel.
"""
from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from pathlib import Path

import yaml

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
LIMIT = 64 * 2**20
SPLITS = ("train", "validation")
PREFIX = "something-something-v2"


class PackError(Exception):
    pass


def subset(source: Path, out: Path, n: int) -> dict[str, int]:
    """Every k-th clip of each split's listing (k from the total), so tasks and cameras stay mixed;
    labels JSON copied, split JSONs filtered, videos copied."""
    lists = {}
    for split in SPLITS:
        f = source / f"{PREFIX}-{split}.json"
        if not f.is_file():
            raise PackError(f"{f}: missing (make the claims set first: dvc repro experiments/claims/dvc.yaml:claims-sample)")
        lists[split] = json.loads(f.read_text())
    total = sum(map(len, lists.values()))
    if not 0 < n <= total:
        raise PackError(f"--clips {n}: the claims set at {source} has {total} clips")
    if out.exists():
        shutil.rmtree(out)
    (out / "20bn-something-something-v2").mkdir(parents=True)
    shutil.copyfile(source / f"{PREFIX}-labels.json", out / f"{PREFIX}-labels.json")
    counts = {}
    for split, items in lists.items():
        keep = [items[int(i * total / n)] for i in range(round(n * len(items) / total))]
        (out / f"{PREFIX}-{split}.json").write_text(json.dumps(keep, indent=1, ensure_ascii=False) + "\n")
        for item in keep:
            shutil.copyfile(source / "20bn-something-something-v2" / f"{item['id']}.webm",
                            out / "20bn-something-something-v2" / f"{item['id']}.webm")
        counts[split] = len(keep)
    return counts


def _run(*args: str) -> None:
    r = subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True)
    if r.returncode:
        raise PackError(f"`python {' '.join(args)}` failed: {(r.stderr or r.stdout).strip().splitlines()[-1:]}")


def manifests(clips: Path, out: Path) -> None:
    """The claims experiment's ingest and tokenize commands (experiments/claims/dvc.yaml), on the subset."""
    if out.exists():
        shutil.rmtree(out)
    _run("-m", "pipeline", "ingest", "--root", str(clips), "--manifests", str(out), "--splits", ",".join(SPLITS),
         "--min-frames", "5")
    _run("-m", "pipeline", "tokenize", "--manifests", str(out), "--tokenizer", "bundled", "--max-length", "20")


def wheels(names: list[str], out: Path, source: Path | None, download: bool) -> None:
    out.mkdir(parents=True, exist_ok=True)
    if source is not None:
        for name in names:
            stem = name.split("==")[0].replace("-", "_").lower()
            found = [w for w in source.glob("*.whl") if w.name.lower().startswith(stem + "-")]
            if not found:
                raise PackError(f"--wheels {source}: no wheel of {name}")
            shutil.copyfile(found[0], out / found[0].name)
    elif download:
        r = subprocess.run([sys.executable, "-m", "pip", "download", "-q", "--no-deps", "--only-binary=:all:",
                            "--python-version", "3.12", "--implementation", "cp",
                            *[a for p in ("manylinux_2_28_x86_64", "manylinux_2_17_x86_64", "manylinux2014_x86_64",
                                          "manylinux1_x86_64") for a in ("--platform", p)],
                            "-d", str(out), *names], capture_output=True, text=True)
        if r.returncode:
            raise PackError(f"pip download failed: {r.stderr.strip().splitlines()[-1:]}")


def gl(debs: list[str], out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    lists = out.parent / ".apt-lists"
    (lists / "partial").mkdir(parents=True, exist_ok=True)
    o = ["-oAPT::Architecture=amd64", "-oAPT::Architectures=amd64", f"-oDir::State::Lists={lists}"]
    for args in (["update"], ["download", *debs]):
        r = subprocess.run(["apt-get", *o, *args], cwd=out, capture_output=True, text=True)
        if r.returncode:
            raise PackError(f"apt-get {args[0]} failed: {r.stderr.strip().splitlines()[-1:]}")
    shutil.rmtree(lists)


def size(path: Path) -> int:
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file()) if path.is_dir() else path.stat().st_size


def tracked_bytes() -> int:
    names = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, text=True).stdout.split("\0")
    return sum((ROOT / n).stat().st_size for n in names if n and (ROOT / n).is_file())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="experiments/claims-gpu/pack.py", description=__doc__.split("\n\n")[0])
    ap.add_argument("--params", type=Path, default=HERE / "params.yaml")
    ap.add_argument("--from", dest="source", type=Path, default=Path("data/claims/clips"))
    ap.add_argument("--refer", type=Path, default=Path("data/eval/refer"))
    ap.add_argument("--out", type=Path, default=Path(".claims-gpu"))
    ap.add_argument("--clips", type=int, help="clips to take (default: params.yaml's)")
    src = ap.add_mutually_exclusive_group()
    src.add_argument("--wheels", type=Path, help="take the wheels from this folder")
    src.add_argument("--download", action="store_true", help="pip download the wheels (PyPI)")
    ap.add_argument("--gl", action="store_true", help="apt-get download the EGL loaders")
    a = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    try:
        params = yaml.safe_load(a.params.read_text())
        out = a.out
        counts = subset(a.source, out / "clips", a.clips or params["clips"])
        manifests(out / "clips", out / "manifests")
        from importlib.util import module_from_spec, spec_from_file_location
        spec = spec_from_file_location("claims_gpu_lm", HERE / "lm.py")
        lm = module_from_spec(spec)
        spec.loader.exec_module(lm)
        lm.pack(out / "manifests", a.refer, out / "lm.safetensors")
        wheels(params["wheels"], out / "wheels", a.wheels, a.download)
        if a.gl:
            gl(params["gl_debs"], out / "gl")
    except (PackError, OSError, KeyError, ValueError, yaml.YAMLError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    parts, tracked = {p.name: size(p) for p in sorted(out.iterdir())}, tracked_bytes()
    total = sum(parts.values()) + tracked
    print(json.dumps({"clips": counts, "bytes": parts, "tracked": tracked, "total": total,
                      "limit": LIMIT}, indent=1))
    if total > LIMIT:
        print(f"error: {out} and the tracked files come to {total / 2**20:.1f} MiB, over the device's "
              f"{LIMIT // 2**20} MiB: take fewer --clips", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
