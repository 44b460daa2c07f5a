"""Progress of long stages (pipeline/progress.py): periodic lines with rate and time left off a
terminal, a bar on one, a summary at the end, the items passed through unchanged."""
import io
import re

from pipeline.progress import progress


def test_off_a_terminal_a_line_every_tenth_with_rate_and_eta_then_a_summary():
    out = io.StringIO()
    assert list(progress(range(100), 100, "decode", "shard", stream=out, tty=False)) == list(range(100))
    lines = out.getvalue().splitlines()
    assert len(lines) == 10                                  # 10 %, ..., 90 %, then the summary
    assert re.fullmatch(r"decode: 10/100 shards \(10 %\), [\d.]+ shard/s, \d+:\d\d left", lines[0])
    assert lines[8].startswith("decode: 90/100 shards (90 %)")
    assert re.fullmatch(r"decode: 100 shards in \d+:\d\d \([\d.]+ shard/s\)", lines[-1])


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
