"""Decode-stage throughput vs `ffmpeg -benchmark` decode-only, and decode peak memory vs clip length.

    python benchmarks/decode_throughput.py [--clips N] [--repeats R] [--data DIR]

Prints one JSON object. Both sides run on the same 240p VP9 clips on one core: the stage with one
worker process and one decoder thread, end to end (open, decode, colour conversion, crop, JPEG
encode, tar + sidecar writes, merge); ffmpeg with `-threads 1` decoding to the null muxer, once as
one process over all clips (concat demuxer: opening each file is timed, as in the stage) and once
per clip (ffmpeg's own timing, which leaves out opening the file). Medians over interleaved repeats,
by wall clock and by CPU time, and the ratios stage / ffmpeg. Then the stage's peak RSS on one clip
and on the same clip looped to 10x its length, each in a fresh process.

ffmpeg is the system's (Debian: `apt-get install ffmpeg`); without it the script says so and exits 2.
"""
from __future__ import annotations

import argparse
import json
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def find_ffmpeg() -> str | None:
    """The ffmpeg to compare with; None (and a message) when there is none: this script installs nothing."""
    path = shutil.which("ffmpeg")
    if path is None:
        print("skipped: ffmpeg is not installed, and this benchmark compares against it; install it "
              "(Debian: apt-get install ffmpeg) and run it again", file=sys.stderr)
    return path


def sample_root(data: Path | None, n: int, work: Path) -> Path:
    if data is not None:
        return data
    default = REPO / "data" / "sample"
    if (default / "something-something-v2-train.json").is_file():
        return default
    from pipeline.sample import generate
    generate(work / "sample", clips=n, seed=0, workers=2)
    return work / "sample"


def ffmpeg_bench(ffmpeg: str, args: list[str]) -> tuple[float, float]:
    """(rtime, utime + stime) in seconds from `ffmpeg -benchmark` decoding to the null muxer."""
    p = subprocess.run([ffmpeg, "-hide_banner", "-nostdin", "-benchmark", "-threads", "1", *args,
                        "-f", "null", "-"], capture_output=True, text=True, check=True)
    t = {k: float(v) for k, v in re.findall(r"(utime|stime|rtime)=([\d.]+)s", p.stderr)}
    return t["rtime"], t["utime"] + t["stime"]


def ffmpeg_concat(ffmpeg: str, clips: list[Path], work: Path) -> tuple[float, float]:
    """All clips through one ffmpeg process (concat demuxer): opening and probing each file is
    inside the timed region, as it is for the stage."""
    listing = work / "clips.txt"
    listing.write_text("".join(f"file '{c}'\n" for c in clips))
    return ffmpeg_bench(ffmpeg, ["-f", "concat", "-safe", "0", "-i", str(listing)])


def ffmpeg_per_clip(ffmpeg: str, clips: list[Path]) -> tuple[float, float]:
    """One process per clip, summing ffmpeg's own timings (these exclude opening the input)."""
    r = [ffmpeg_bench(ffmpeg, ["-i", str(c)]) for c in clips]
    return sum(x for x, _ in r), sum(y for _, y in r)


def stage_seconds(root: Path, manifests: Path, out: Path) -> tuple[float, float]:
    """(wall, CPU) seconds of the decode stage with one worker and one decoder thread."""
    from pipeline.decode import DecodeConfig, decode
    shutil.rmtree(out, ignore_errors=True)
    t, c = time.perf_counter(), time.process_time()
    decode(root, manifests, out, DecodeConfig(clips_per_shard=64, threads=1), workers=1)
    return time.perf_counter() - t, time.process_time() - c


def loop_clip(src: Path, dst: Path, times: int) -> int:
    """Re-encode `src` played `times` times in a row (real content, 10x the length)."""
    import av
    with av.open(str(src)) as c:
        frames = [f.to_ndarray(format="rgb24") for f in c.decode(video=0)]
        rate = c.streams.video[0].average_rate
    with av.open(str(dst), "w", format="webm") as out:
        s = out.add_stream("libvpx-vp9", rate=rate)
        s.height, s.width = frames[0].shape[:2]
        s.pix_fmt, s.options = "yuv420p", {"deadline": "realtime", "cpu-used": "8", "threads": "1"}
        for _ in range(times):
            for f in frames:
                out.mux(s.encode(av.VideoFrame.from_ndarray(f, format="rgb24")))
        out.mux(s.encode())
    return len(frames) * times


PEAK = """
import json, resource, sys, threading, time
from pathlib import Path
sys.path.insert(0, {repo!r})
from pipeline.decode import DecodeConfig, decode

def rss_kb():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize() // 1024

root, work = Path(sys.argv[1]), Path(sys.argv[2])
before, peak, done = rss_kb(), [0], threading.Event()
def sample():
    while not done.is_set():
        peak[0] = max(peak[0], rss_kb())
        time.sleep(0.002)
t = threading.Thread(target=sample); t.start()
decode(root, work / "m", work / "s", DecodeConfig(clips_per_shard=1))
done.set(); t.join()
print(json.dumps({{"before_kb": before, "peak_kb": max(peak[0], rss_kb())}}))
"""


def peak_memory(clip: Path, n_frames: int, work: Path, label: str) -> dict:
    """Peak RSS of a fresh process that runs the decode stage on one clip (ingest ran elsewhere)."""
    from pipeline.ingest import ingest
    root = work / label
    vids = root / "20bn-something-something-v2"
    vids.mkdir(parents=True)
    shutil.copy(clip, vids / "1.webm")
    entry = {"id": "1", "label": "Opening a drawer", "template": "Opening [something]", "placeholders": ["a drawer"]}
    (root / "something-something-v2-train.json").write_text(json.dumps([entry]))
    (root / "something-something-v2-validation.json").write_text("[]")
    ingest(root, work / f"{label}-out" / "m")
    p = subprocess.run([sys.executable, "-c", PEAK.format(repo=str(REPO)), str(root), str(work / f"{label}-out")],
                       capture_output=True, text=True, check=True)
    r = json.loads(p.stdout.strip().splitlines()[-1])
    return {"frames": n_frames, "peak_rss_during_decode_mb": round(r["peak_kb"] / 1024, 1),
            "rss_before_decode_mb": round(r["before_kb"] / 1024, 1),
            "decode_growth_mb": round((r["peak_kb"] - r["before_kb"]) / 1024, 1)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clips", type=int, default=48, help="clips to time (taken from the sample data)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--data", type=Path, default=None, help="a Sth-Sth root (default: data/sample)")
    a = ap.parse_args()
    ffmpeg = find_ffmpeg()
    if ffmpeg is None:
        return 2
    from pipeline.ingest import ingest
    import pyarrow.parquet as pq
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        root = sample_root(a.data, a.clips, work)
        ingest(root, work / "all")
        clips = pq.read_table(work / "all" / "clips.parquet").slice(0, a.clips)
        (work / "m").mkdir()
        pq.write_table(clips, work / "m" / "clips.parquet")
        paths = [root / p for p in clips.column("path").to_pylist()]
        n_frames = sum(clips.column("n_frames").to_pylist())
        stage, concat, per_clip = [], [], []
        for _ in range(a.repeats):        # interleaved, so drift on the shared machine hits all three
            stage.append(stage_seconds(root, work / "m", work / "shards"))
            concat.append(ffmpeg_concat(ffmpeg, paths, work))
            per_clip.append(ffmpeg_per_clip(ffmpeg, paths))
        rate = {name: {"wall": round(n_frames / statistics.median(x for x, _ in runs), 1),
                       "cpu": round(n_frames / statistics.median(y for _, y in runs), 1)}
                for name, runs in (("stage", stage), ("ffmpeg_concat", concat), ("ffmpeg_per_clip", per_clip))}
        first = paths[0]
        n0 = clips.column("n_frames")[0].as_py()
        long = work / "long.webm"
        n_long = loop_clip(first, long, 10)
        mem = {"clip": peak_memory(first, n0, work, "short"), "clip_10x": peak_memory(long, n_long, work, "long")}
    mem["ratio_10x_vs_1x"] = round(mem["clip_10x"]["peak_rss_during_decode_mb"]
                                   / mem["clip"]["peak_rss_during_decode_mb"], 3)
    widths = sorted(set(clips.column("width").to_pylist()))
    print(json.dumps({
        "benchmark": "decode_throughput",
        "clips": clips.num_rows, "frames": n_frames, "source": f"{clips.column('codec')[0]} "
        f"{widths}x{clips.column('height')[0]} from {root}", "repeats": a.repeats,
        "frames_per_s_per_core": rate,
        "ratio_stage_over_ffmpeg_concat": {k: round(rate["stage"][k] / rate["ffmpeg_concat"][k], 3)
                                           for k in ("wall", "cpu")},
        "ratio_stage_over_ffmpeg_per_clip": {k: round(rate["stage"][k] / rate["ffmpeg_per_clip"][k], 3)
                                             for k in ("wall", "cpu")},
        "target_ratio": 0.5,
        "notes": "per core = one process, one decoder thread; wall = frames / median wall seconds, cpu = "
                 "frames / median user+sys seconds. ffmpeg_concat opens and probes every clip inside its timed "
                 "region like the stage does; ffmpeg_per_clip sums ffmpeg's own rtime, which excludes opening.",
        "ffmpeg": subprocess.run([ffmpeg, "-version"], capture_output=True, text=True).stdout.split("\n")[0],
        "peak_memory": mem,
    }, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
