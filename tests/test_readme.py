"""The README is a front door: short, its links resolve, and its tables are the committed results."""
from __future__ import annotations

import re
from pathlib import Path

from experiments import readme

ROOT = Path(__file__).resolve().parents[1]


def test_the_readme_s_and_docs_tables_are_the_committed_results(monkeypatch):
    monkeypatch.chdir(ROOT)
    held = {page: readme.held(page.read_text()) for page in readme.pages()}
    assert set(held[Path("README.md")]) == {"results-table", "claims-table"}
    assert {name for names in held.values() for name in names} == set(readme.BLOCKS)   # every block is on a page
    for page, names in held.items():
        for name in names:
            assert readme.current(page.read_text(), name) == readme.block(name), \
                f"{page}: run `python -m experiments.readme`"


def test_the_readme_is_short_and_every_relative_link_resolves():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 200
    for page in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", page.read_text()):
            if not target.startswith(("http://", "https://", "mailto:")):
                assert (page.parent / target).exists(), f"{page.name} links to {target}, which does not exist"


def test_rewrite_replaces_only_the_blocks(tmp_path):
    doc = tmp_path / "README.md"
    parts = [f"{readme.marker(n)[0]}\nold\n{readme.marker(n)[1]}" for n in readme.BLOCKS]
    doc.write_text("# x\n\n" + "\n\nmiddle\n\n".join(parts) + "\n\nafter\n")
    assert readme.main(["--readme", str(doc)]) == 0
    text = doc.read_text()
    assert all(readme.current(text, n) == readme.block(n) for n in readme.BLOCKS)
    assert text.startswith("# x\n\n") and "\n\nmiddle\n\n" in text and text.endswith("\n\nafter\n")
    doc.write_text("no table\n")
    assert readme.main(["--readme", str(doc)]) == 2
