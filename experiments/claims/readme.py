"""The README's Claims table, made from `results/claims/claims.json` (never typed): `python -m
experiments.claims.readme [--claims FILE] [--readme FILE]` rewrites the block between the markers
in place; tests/test_claims.py checks that the committed README and JSON agree."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

BEGIN = "<!-- claims-table: made from results/claims/claims.json by `python -m experiments.claims.readme` -->"
END = "<!-- /claims-table -->"


def block(claims: list[dict]) -> str:
    from .effects import VERDICTS
    from .report import claims_table
    counts = ", ".join(f"{sum(c['verdict'] == v for c in claims)} {v}" for v in VERDICTS)
    return "\n".join([BEGIN, f"{len(claims)} claims: {counts}.", "", *claims_table(claims), END])


def current(readme: str) -> str:
    """The README's block between the markers, markers included."""
    start, end = readme.find(BEGIN), readme.find(END)
    if start < 0 or end < start:
        raise ValueError(f"the README has no claims table between {BEGIN!r} and {END!r}")
    return readme[start:end + len(END)]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m experiments.claims.readme", description=__doc__.split("\n\n")[0])
    ap.add_argument("--claims", type=Path, default=Path("results/claims/claims.json"))
    ap.add_argument("--readme", type=Path, default=Path("README.md"))
    a = ap.parse_args(argv)
    try:
        text = a.readme.read_text()
        new = text.replace(current(text), block(json.loads(a.claims.read_text())))
    except (OSError, ValueError, KeyError, json.JSONDecodeError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if new != text:
        from pipeline.io import atomic_output
        with atomic_output(a.readme) as tmp:
            tmp.write_text(new)
    return 0


if __name__ == "__main__":
    sys.exit(main())
