"""One job: run it, write its files under ``OUT/runs/``, and turn its record into a row."""

from __future__ import annotations

import json
import math
import time
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from avic import __version__
from avic.batch.suite import Job

if TYPE_CHECKING:  # the heavy modules are imported where they are used: `avic --help` stays fast
    pass


STATUSES = ("ok", "stopped", "failed")
# ----------------------------------------------------------------------------------------
# one job


def run_dir_of(job: Job, out_root: Path) -> Path:
    """Where a job's files go."""
    return out_root / "runs" / job.dirname


def run_job(job: Job, out_root: Path, plots: bool = False) -> dict[str, Any]:
    """Run a job, write its files (``runner.write_run``) and return its results row.

    Never raises for a failing run: an exception becomes a row with status ``failed`` and
    ``error`` = ``"Type: message"`` (one line). ``plots`` adds the per-run PNGs.
    """
    from avic import runner

    run_dir = run_dir_of(job, out_root)
    t0 = time.perf_counter()
    try:
        res = runner.run(job.scenario)
        runner.write_run(res, run_dir, plots=plots)
        return row_from_record(runner.metrics_record(res), _rel(run_dir, out_root))
    except Exception as e:
        return failed_row(job, e, time.perf_counter() - t0)


def _rel(path: Path, root: Path) -> str:
    return path.relative_to(root).as_posix()


def failed_row(job: Job, err: BaseException, wall: float = math.nan) -> dict[str, Any]:
    """The row of a job that raised ``err``."""
    s = job.scenario
    msg = " ".join(f"{type(err).__name__}: {err}".split())
    return {"scenario": s.name, "controller": s.controller.KIND,
            "ntd": getattr(getattr(s.controller, "ntd", None), "enabled", None), "level": s.level,
            "seed": s.seed, "status": "failed", "error": msg, "stop_reason": "",
            "samples": 0, "wall_s": wall, "key": job.key, "run_dir": ""}  # fmt: skip


def row_from_record(rec: Mapping[str, Any], run_dir: str) -> dict[str, Any]:
    """A results row from a ``metrics.json`` record (fresh or read back: the same row)."""
    row: dict[str, Any] = {
        "scenario": rec["scenario"],
        "controller": rec["controller"],
        "ntd": rec.get("ntd", ""),  # older runs on disk: unknown
        "level": rec["level"],
        "seed": rec["seed"],
        "status": rec["status"],
        "error": "",
        "stop_reason": rec.get("stop_reason") or "",
    }
    health = rec.get("health") or {}
    row["health"] = health.get("verdict", "")
    row["health_checks"] = ",".join(k for k, v in (health.get("figures") or {}).items()
                                    if v.get("suspect"))  # fmt: skip
    row["health_reasons"] = "; ".join(health.get("reasons", ()))
    for k, v in (health.get("figures") or {}).items():
        row[f"health_{k}"] = math.nan if v.get("value") is None else float(v["value"])
    for k, v in (rec.get("cleaning") or {}).items():
        row[f"cleaning_{k}"] = math.nan if v is None else float(v)
    for prefix in ("true", "meas"):
        for k, v in rec[f"metrics_{prefix}"].items():
            row[f"{prefix}_{k}"] = math.nan if v is None else float(v)
    row.update(samples=rec["samples"], wall_s=rec["wall_s"], key=rec["key"], run_dir=run_dir)
    return row


def finished_row(job: Job, out_root: Path) -> dict[str, Any] | None:
    """The row of a job whose complete run is on disk (same key and version), else None."""
    run_dir = run_dir_of(job, out_root)
    try:
        rec = json.loads((run_dir / "metrics.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(rec, dict) or rec.get("key") != job.key or rec.get("version") != __version__:
        return None
    if not (run_dir / "trace.parquet").exists():
        return None
    try:
        return row_from_record(rec, _rel(run_dir, out_root))
    except (KeyError, TypeError, ValueError, AttributeError):
        return None
