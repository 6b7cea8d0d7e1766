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


def blueprint_views(path: Path) -> dict[str, tuple[str, str]]:
    """The default blueprint's views: origin -> (view class, display name)."""
    reader = RrdReader(path)
    out: dict[str, tuple[str, str]] = {}
    for store in reader.blueprints():
        for chunk in reader.stream(store=store):
            rb = chunk.to_record_batch()
            if "ViewBlueprint:space_origin" not in rb.schema.names:
                continue
            origin = rb.column("ViewBlueprint:space_origin").to_pylist()[-1][0]
            cls = rb.column("ViewBlueprint:class_identifier").to_pylist()[-1][0]
            name = rb.column("ViewBlueprint:display_name").to_pylist()[-1][0]
            out[origin] = (cls, name)
    return out


def blueprint_value(path: Path, entity: str, column: str) -> object:
    """The last value of one column of one blueprint entity (e.g. the time panel's timeline)."""
    reader = RrdReader(path)
    for store in reader.blueprints():
        for chunk in reader.stream(store=store):
            rb = chunk.to_record_batch()
            if chunk.entity_path == entity and column in rb.schema.names:
                return rb.column(column).to_pylist()[-1][0]
    return None
