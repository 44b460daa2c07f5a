"""SQL over the manifests with DuckDB: views `clips`, `rejects`, `frames`, `epochs`, `validation`,
`captions`, each present when the stage that writes it has run."""
from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import duckdb

from .manifest import captions_path, clips_path, decode_rejects_path, frames_path, index_dir, rejects_path

FORMATS = ("table", "csv", "json")


def connect(manifests: Path) -> duckdb.DuckDBPyConnection:
    m = Path(manifests)
    if not m.is_dir():
        raise FileNotFoundError(f"manifests folder {m} does not exist: run ingest first")
    con = duckdb.connect()
    sources = {"clips": [clips_path(m)], "frames": [frames_path(m)], "captions": [captions_path(m)],
               "rejects": [rejects_path(m), decode_rejects_path(m)],
               "validation": [index_dir(m) / "validation.parquet"]}
    for view, paths in sources.items():
        present = [str(p) for p in paths if p.is_file()]
        if present:
            con.execute(f"CREATE VIEW {view} AS SELECT * FROM read_parquet({present!r}, union_by_name=true)")
    if any(index_dir(m).glob("epoch-*.parquet")):
        con.execute(f"CREATE VIEW epochs AS SELECT * FROM read_parquet('{index_dir(m)}/epoch-*.parquet')")
    return con


def _first_line(e: Exception) -> str:
    return str(e).strip().splitlines()[0]


def query(manifests: Path, sql: str) -> tuple[list[str], list[tuple]]:
    con = connect(manifests)
    try:
        cur = con.execute(sql)
    except duckdb.CatalogException as e:
        views = sorted(r[0] for r in con.execute("SELECT view_name FROM duckdb_views() WHERE NOT internal").fetchall())
        raise ValueError(f"{_first_line(e)}; available views: {', '.join(views) or 'none (run the stages first)'}") from None
    except duckdb.Error as e:                        # syntax, types, ...: DuckDB's first line says what and where
        raise ValueError(f"query {sql!r}: {_first_line(e)}") from None
    cols = [d[0] for d in cur.description] if cur.description else []
    return cols, cur.fetchall()


def render(cols: list[str], rows: list[tuple], fmt: str = "table") -> str:
    if fmt == "json":
        return json.dumps([dict(zip(cols, r)) for r in rows], default=str, indent=1)
    if fmt == "csv":
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(cols)
        w.writerows(rows)
        return buf.getvalue().rstrip("\n")
    if fmt != "table":
        raise ValueError(f"unknown format {fmt!r}; choose from {FORMATS}")
    cells = [[str(c) for c in cols]] + [["NULL" if v is None else str(v) for v in r] for r in rows]
    widths = [max(len(row[i]) for row in cells) for i in range(len(cols))]
    line = lambda row: " | ".join(v.ljust(w) for v, w in zip(row, widths)).rstrip()  # noqa: E731
    out = [line(cells[0]), "-+-".join("-" * w for w in widths)] + [line(r) for r in cells[1:]]
    return "\n".join(out + [f"({len(rows)} row{'s' if len(rows) != 1 else ''})"])
