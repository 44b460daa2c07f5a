"""Progress of long stages (pipeline/progress.py): periodic lines with rate and time left off a
terminal, a bar on one, a summary at the end, the items passed through unchanged."""
import io
import re

from pipeline.progress import progress


def test_off_a_terminal_a_line_every_ten_seconds_with_rate_and_eta_then_a_summary():
    out, ticks = io.StringIO(), iter(range(0, 1000, 3))         # each item takes 3 s
    items = progress(range(100), 100, "decode", "shard", stream=out, tty=False, clock=lambda: next(ticks))
    assert list(items) == list(range(100))
    lines = out.getvalue().splitlines()
    assert len(lines) == len(range(4, 100, 4)) + 1           # a line per 4 items (12 s >= 10 s), then the summary
    assert re.fullmatch(r"decode: 4/100 shards \(4 %\), 0.3 shard/s, 4:48 left", lines[0])
    assert lines[1].startswith("decode: 8/100 shards (8 %)")
    assert re.fullmatch(r"decode: 100 shards in \d+:\d\d \([\d.]+ shard/s\)", lines[-1])


def test_a_fast_loop_prints_only_its_summary_off_a_terminal():
    out = io.StringIO()
    list(progress(range(1000), 1000, "features", "batch", stream=out, tty=False))
    assert re.fullmatch(r"features: 1000 batches in \d+:\d\d \([\d.]+ batch/s\)\n", out.getvalue())


def test_on_a_terminal_a_tqdm_bar(monkeypatch):
    out = io.StringIO()
    assert list(progress(iter("abc"), 3, "embed", "batch", stream=out, tty=True)) == ["a", "b", "c"]
    text = out.getvalue()
    assert "embed: 100%" in text and "3/3" in text
    assert re.search(r"^embed: 3 batches in \d+:\d\d", text.replace("\r", "\n"), re.M)


def test_stage_progress_goes_to_stderr_not_to_outputs(built, tmp_path, capfd):
    from pipeline.index import build_index
    _, m, _ = built
    build_index(m, epochs=3, seed=5)
    err = capfd.readouterr().err
    assert re.search(r"^index: 3 epochs in \d+:\d\d", err, re.M)
