"""Reading Rerun recordings back in tests (shared by several test modules)."""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Mapping
from pathlib import Path
from typing import Any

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


def wait_for_rows(
    path: Path, want: Mapping[str, int], *, timeout: float = 60.0, every: float = 0.2
) -> dict[str, int]:
    """Poll a recording that a live receiver is still writing until its temporal rows per
    entity path are exactly ``want``'s counts, or ``timeout`` [s] has passed (every
    ``every`` [s]). Returns the rows last read: empty if the file never appeared or never
    parsed, so that the caller's assertions fail when nothing arrived."""
    deadline = time.monotonic() + timeout
    rows: dict[str, int] = {}
    while True:
        if path.exists():
            try:
                rows = dict(read_rows(path)[0])
            except Exception:  # the receiver is still writing (a partial chunk)
                rows = {}
            if all(rows.get(k) == n for k, n in want.items()):
                return rows
        if time.monotonic() >= deadline:
            return rows
        time.sleep(every)


def stream_in_chunks(rec: Any, info: Any, trace: Any, n: int, chunk: int = 20) -> dict[str, int]:
    """Stream ``n`` trace rows through a recorder (``start``, ``update`` every ``chunk``
    rows, ``finish``), as a run does; returns the temporal rows a receiver must then hold
    (written out here, not read from the recorder): every force sample, and the tool and
    the seven links once per 4 rows plus the final frame (the arm's 50 Hz at 200 Hz)."""
    rec.start(info)
    for i0 in range(0, n, chunk):
        rec.update(trace, i0, i0 + chunk)
    rec.finish(trace)
    n_frames = len(range(0, n, 4)) + 1
    links = {f"/world/panda_link{i}": n_frames for i in range(1, 8)}
    return {"/force/measured": n, "/world/tool": n_frames, **links}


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
