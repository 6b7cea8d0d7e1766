"""The results table: ``results.csv``, one row per run."""

from __future__ import annotations

import csv
import dataclasses
import functools
import io
import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from avic.core.io import write_text

if TYPE_CHECKING:  # the heavy modules are imported where they are used: `avic --help` stays fast
    pass


RESULTS_CSV = "results.csv"
SUMMARY_MD = "summary.md"
ID_COLUMNS = ("scenario", "controller", "ntd", "level", "seed", "status", "error", "stop_reason")
TAIL_COLUMNS = ("samples", "wall_s", "key", "run_dir")
# ----------------------------------------------------------------------------------------
# results table


@functools.cache
def _metric_fields() -> tuple[list[str], list[str]]:
    from avic import metrics as M

    run = [f.name for f in dataclasses.fields(M.Metrics) if f.name != "segments"]
    return run, [f.name for f in dataclasses.fields(M.SegmentMetrics)]


def _metric_order(name: str) -> tuple[int, int, int, str]:
    run_fields, seg_fields = _metric_fields()
    prefix, _, rest = name.partition("_")
    p = ("true", "meas").index(prefix)
    m = re.fullmatch(r"seg(\d+)_(.+)", rest)
    if m:
        f = m.group(2)
        return p, 1 + int(m.group(1)), seg_fields.index(f) if f in seg_fields else 99, f
    return p, 0, run_fields.index(rest) if rest in run_fields else 99, rest


def _health_order(name: str) -> tuple[int, str]:
    from avic.health import CHECKS

    rest = name.removeprefix("health_")
    fixed = ("health", "health_checks", "health_reasons")
    if name in fixed:
        return fixed.index(name), ""
    return 3 + (CHECKS.index(rest) if rest in CHECKS else len(CHECKS)), rest


def table_columns(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """Identity, status, health (verdict, reasons, figures), cleaning quality, every metric
    (true_ then meas_, run then per segment), tail."""
    fixed = set(ID_COLUMNS) | set(TAIL_COLUMNS)
    keys = list(dict.fromkeys(k for r in rows for k in r if k not in fixed))
    health = sorted((k for k in keys if k == "health" or k.startswith("health_")),
                    key=_health_order)  # fmt: skip
    clean = [k for k in keys if k.startswith("cleaning_")]
    metrics = {k for k in keys if k not in health and k not in clean}
    return [*ID_COLUMNS, *health, *clean, *sorted(metrics, key=_metric_order), *TAIL_COLUMNS]


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return "" if math.isnan(v) else repr(v)
    return str(v)


def results_csv(rows: Sequence[Mapping[str, Any]]) -> str:
    """The rows as CSV text (NaN and missing cells empty; floats at full precision)."""
    cols = table_columns(rows)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in rows:
        w.writerow([_cell(r.get(c)) for c in cols])
    return buf.getvalue()


def write_results_csv(path: Path, rows: Sequence[Mapping[str, Any]]) -> None:
    """Write the table atomically."""
    write_text(path, results_csv(rows))


def read_results_csv(path: Path) -> list[dict[str, str]]:
    """The table as string cells."""
    with open(path, encoding="utf-8", newline="") as f:
        return list(csv.DictReader(f))
