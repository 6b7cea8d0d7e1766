"""One job: run it, write its files under ``OUT/runs/``, and turn its record into a row."""

from __future__ import annotations

import json
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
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
    return _run_and_write(job, out_root, plots)[0]


def _run_and_write(job: Job, out_root: Path, plots: bool) -> tuple[dict[str, Any], list[Path]]:
    """(row, the files written in their order, the manifest last; none if it failed)."""
    from avic import runner

    run_dir = run_dir_of(job, out_root)
    t0 = time.perf_counter()
    try:
        res = runner.run(job.scenario, check=False)  # checked when the suite was made
        paths = runner.write_run(res, run_dir, plots=plots)
        return row_from_record(runner.metrics_record(res), _rel(run_dir, out_root)), paths
    except Exception as e:
        return failed_row(job, e, time.perf_counter() - t0), []


@dataclass(frozen=True)
class JobOutput:
    """What a worker that cannot see the output folder returns for a job: its row and its
    run folder's files (name inside the folder, bytes), in the order written, the manifest
    last (none for a failed job). :func:`store_job_output` writes them on the driver."""

    row: dict[str, Any]
    files: tuple[tuple[str, bytes], ...]


def run_job_detached(job: Job, plots: bool = False) -> JobOutput:
    """:func:`run_job` into a private temporary folder of this process, returned as bytes
    (the folder is removed): the same files, byte for byte, as ``run_job`` writes."""
    import tempfile

    with tempfile.TemporaryDirectory(prefix="avic-job-") as tmp:
        root = Path(tmp)
        row, paths = _run_and_write(job, root, plots)
        run_dir = run_dir_of(job, root)
        try:
            files = tuple((p.relative_to(run_dir).as_posix(), p.read_bytes()) for p in paths)
        except OSError as e:
            return JobOutput(failed_row(job, e, row.get("wall_s", math.nan)), ())
    return JobOutput(row, files)


def store_job_output(job: Job, out_root: Path, output: JobOutput) -> dict[str, Any]:
    """Write a :class:`JobOutput` into the job's run folder under ``out_root`` (staged: the
    folder appears complete or not at all, as ``runner.write_run`` writes it) and return
    its row; a write that fails makes the row a failed one."""
    from avic.core.io import fs_error, staged_dir

    if not output.files:
        return output.row
    run_dir = run_dir_of(job, out_root)
    try:
        try:
            with staged_dir(run_dir) as stage:
                for name, data in output.files:
                    dest = stage / name
                    dest.parent.mkdir(parents=True, exist_ok=True)
                    dest.write_bytes(data)
        except OSError as e:
            raise fs_error(e, run_dir, "cannot write the run") from None
    except Exception as e:
        return failed_row(job, e, output.row.get("wall_s", math.nan))
    return output.row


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
    """The row of a job whose complete run is on disk, else None (see :func:`verify_run`)."""
    row, _ = verify_run(job, out_root)
    return row


def verify_run(job: Job, out_root: Path) -> tuple[dict[str, Any] | None, str]:
    """(row, "") if the job's run folder holds this job's complete, untouched run, else
    (None, why not).

    Checked: the manifest (written last) lists every file with the size and SHA-256 it
    has; the manifest's and ``metrics.json``'s scenario key, scenario, controller, level,
    seed and status equal the job's (the status one of ok/stopped); the version is this
    one; the trace opens as Parquet with as many rows as the record says.
    """
    from avic.core.io import read_input_text, read_manifest, verify_manifest

    run_dir = run_dir_of(job, out_root)
    if not run_dir.exists():
        return None, "not run yet"
    why = verify_manifest(run_dir)
    if why:
        return None, why
    man = read_manifest(run_dir) or {}
    try:
        rec = json.loads(read_input_text(run_dir / "metrics.json", what="metrics file"))
    except Exception as e:
        return None, f"metrics.json unreadable ({' '.join(str(e).split())[:80]})"
    if not isinstance(rec, dict):
        return None, "metrics.json is not a record"
    s = job.scenario
    want = {"key": job.key, "scenario": s.name, "controller": s.controller.KIND,
            "level": s.level, "seed": s.seed, "version": __version__}  # fmt: skip
    for name, value in want.items():
        for src, data in (("manifest", man), ("metrics.json", rec)):
            if data.get(name) != value:
                return None, f"{src} {name} is {data.get(name)!r}, the job's is {value!r}"
    if rec.get("status") not in ("ok", "stopped") or man.get("status") != rec.get("status"):
        return None, f"status {rec.get('status')!r} is not a finished run's"
    try:
        import pyarrow.parquet as pq

        n_rows = pq.read_metadata(run_dir / "trace.parquet").num_rows
    except Exception as e:
        return None, f"trace.parquet unreadable ({' '.join(str(e).split())[:80]})"
    if n_rows != rec.get("samples"):
        return None, f"trace.parquet has {n_rows} rows, metrics.json says {rec.get('samples')}"
    try:
        return row_from_record(rec, _rel(run_dir, out_root)), ""
    except (KeyError, TypeError, ValueError, AttributeError) as e:
        return None, f"metrics.json incomplete ({type(e).__name__}: {e})"
