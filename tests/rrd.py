"""Reading Rerun recordings back in tests (shared by several test modules)."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

from rerun.chunk import RrdReader


def read_rows(path: Path) -> tuple[Counter[str], set[str]]:
    """Temporal rows per entity path, and the entity paths with static data."""
    rows: Counter[str] = Counter()
    static: set[str] = set()
    for chunk in RrdReader(path).stream():
        if chunk.is_static:
            static.add(chunk.entity_path)
        else:
            rows[chunk.entity_path] += chunk.num_rows
    return rows, static
