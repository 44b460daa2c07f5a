"""The exceptions that `python -m pipeline` maps to exit codes, kept apart from the stages that raise
them so that the CLI imports only the code of the stage it runs (`pipeline.ingest` and `pipeline.layout`
re-export them).
"""
from __future__ import annotations


class StrictError(Exception):
    """--strict was given and some clips were rejected."""


class LayoutError(Exception):
    """The dataset root cannot be read as either Sth-Sth layout (a usage error, not a reject)."""
