"""One run API for both levels: a scenario in, a typed result out; files at the edge.

``run(scenario)`` dispatches on ``scenario.level`` (the 1-D model or the MuJoCo arm) and
returns a :class:`RunResult`: the trace and the metrics on the measured and the true force.
``write_run`` turns it into files in an output folder, each written atomically:

* ``trace.parquet`` — one row per recorded sample (Parquet: typed columns, compressed, read
  by pandas/polars/pyarrow directly; CSV would be several times larger and lose the types);
* ``metrics.json`` — the metrics, run status, health verdict (:mod:`avic.health`), the
  cleaning quality of an arm run (:mod:`avic.coverage`) and wall time;
* ``scenario.toml`` — the resolved scenario (every field), which reruns the same run;
* ``force.png``, ``controller.png`` — force against time, and the controller's internals;
  ``coverage.png`` (arm) — the wiped surface coloured by force and in-tolerance time;
* ``manifest.json`` — written last: the run's identity (key, scenario, controller, level,
  seed, status) and every other file's size and SHA-256 (what ``--resume`` checks).

The folder is staged beside its final place and published with one rename, so it is
visible complete or not at all (docs/robustness.md).
"""

from __future__ import annotations

import contextlib
import functools
import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from avic import __version__
from avic import coverage as C
from avic import health as H
from avic import metrics as M
from avic.controllers import ForceController, build
from avic.core.errors import AvicError
from avic.core.io import (
    MANIFEST,
    ensure_writable_dir,
    fs_error,
    read_input_text,
    read_manifest,
    staged_dir,
    write_json,
    write_manifest,
    write_text,
    write_with,
)
from avic.core.trace import Trace
from avic.core.trace import read_trace_columns as read_trace_columns  # (re-export)
from avic.scenario import Scenario, dumps, oned_config


@dataclass(frozen=True)
class RunResult:
    """What one run produced."""

    scenario: Scenario
    trace: Trace
    metrics_meas: M.Metrics  # on the force the controller saw
    metrics_true: M.Metrics  # on the true contact force
    wall: float  # [s]

    @property
    def status(self) -> str:
        """``ok`` or ``stopped`` (see ``trace.stop_reason``)."""
        return "stopped" if self.trace.stop_reason else "ok"

    @functools.cached_property
    def health(self) -> H.Health:
        """The health verdict of the run (:func:`health_of`)."""
        return health_of(self.scenario, self.trace)

    @functools.cached_property
    def cleaning(self) -> C.Cleaning | None:
        """Cleaning quality of an arm run (None on the 1-D level)."""
        if self.scenario.level != "arm" or self.trace.p_tool is None:
            return None
        return C.cleaning(self.trace, radius=footprint_radius(self.scenario))


def health_of(scn: Scenario, trace: Trace, cfg: H.HealthConfig | None = None) -> H.Health:
    """The health of a run of ``scn``: :func:`avic.health.assess` on the run's level, with a
    reading counted stale only past one sensor period plus one control period (a slow
    sensor's normal hold is not blindness)."""
    cfg = cfg or H.HealthConfig()
    if scn.level == "arm":
        hold = 1.0 / scn.arm.sensor.rate_hz + scn.arm.control_dt
        cfg = cfg.replace(stale_after=max(cfg.stale_after, hold))
    return H.assess(trace, scn.level, cfg)


def footprint_radius(scn: Scenario) -> float:
    """The wiping footprint of the cleaning metrics [m]: half the tool's radius (the
    sphere's pad of contact pressure under a 20 N load is far smaller; half the tool is what a
    compliant pad of that size wipes; docs/metrics.md)."""
    return 0.5 * float(scn.arm.robot.tool_radius)


def run(
    scn: Scenario,
    observer: Any = None,
    *,
    controller: ForceController | None = None,
    check: bool = True,
) -> RunResult:
    """Run a scenario on its level; ``observer`` (a RunObserver) watches it fill.

    Args:
        controller: a controller object to run instead of the one ``scn.controller``
            describes (reset here); its period ``dt`` must be the level's loop period
            (``scn.oned.dt`` or ``scn.arm.control_dt``), or a :class:`ConfigError` says so.
            The result's scenario still names ``scn.controller``.
        check: first refuse what ``avic validate`` refuses (:func:`avic.scenario.preflight`,
            the same path as loading), so that the two never disagree; ``False`` skips it
            (the property test compares the two).
    """
    if check:
        from avic.scenario import preflight

        preflight(scn)
    t0 = time.perf_counter()
    if scn.level == "1d":
        from avic.envs.oned import simulate

        one, ctl_cfg = oned_config(scn)
        trace = simulate(one, controller if controller is not None else build(ctl_cfg))
        if observer is not None:
            _observe_after(observer, scn, trace, one.dt * one.record_every)
    else:
        from avic.envs.arm.run import simulate_arm

        trace = simulate_arm(scn, controller, observer=observer)
    wall = time.perf_counter() - t0
    return RunResult(
        scenario=scn,
        trace=trace,
        metrics_meas=_metrics(trace, trace.f_meas),
        metrics_true=_metrics(trace, trace.f_true),
        wall=wall,
    )


def result_of(scn: Scenario, trace: Trace, wall: float) -> RunResult:
    """The result of a run of ``scn`` whose trace was made elsewhere (the lockstep executor,
    :mod:`avic.batch.lockstep`): the same metrics as :func:`run`'s."""
    return RunResult(scenario=scn, trace=trace, metrics_meas=_metrics(trace, trace.f_meas),
                     metrics_true=_metrics(trace, trace.f_true), wall=wall)  # fmt: skip


def _metrics(trace: Trace, f: np.ndarray) -> M.Metrics:
    if len(trace) < 2:
        nan = math.nan
        return M.Metrics(nan, nan, nan, nan, nan, nan, nan, nan, nan, ())
    return M.compute(trace.t, trace.fd_raw, f, trace.contact, trace.breakpoints, k_e=trace.k_e)


def _observe_after(observer: Any, scn: Scenario, trace: Trace, dt_record: float) -> None:
    from avic.core.config import to_dict
    from avic.envs.observer import RunInfo

    observer.start(RunInfo(name=scn.name, level="1d", model=None, scenario=to_dict(scn),
                           dt_record=dt_record))  # fmt: skip
    observer.update(trace, 0, len(trace))
    observer.finish(trace)


# ----------------------------------------------------------------------------------------
# files


FILE_FLOAT64 = ("t",)
"""Trace columns stored as float64 in ``trace.parquet``; every other float column is stored
as float32 (7 significant digits: 2e-6 N at 20 N, 3e-8 m at 0.5 m), which with the
byte-stream-split encoding and zstd keeps an arm trace at 200 Hz under 1 MB per simulated
minute (0.8 MB against 2.7 MB in float64; docs/performance.md)."""


def write_trace(path: Path, trace: Trace) -> None:
    """Write the trace as Parquet, atomically: time in float64, the other float columns in
    float32, byte-stream-split encoded and zstd-compressed (:data:`FILE_FLOAT64`)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    cols = {}
    split = []
    for k, v in trace.columns().items():
        a = np.asarray(v)
        if a.dtype.kind == "f":
            split.append(k)
            if k not in FILE_FLOAT64:
                a = a.astype(np.float32)
        cols[k] = pa.array(a)
    table = pa.table(cols)
    write_with(path, lambda tmp: pq.write_table(
        table, tmp, compression="zstd", use_dictionary=[k for k in cols if k not in split],
        use_byte_stream_split=split,
    ))  # fmt: skip


def ntd_on(scn: Scenario) -> bool | None:
    """Whether the run's controller smooths f_d with the NTD (``None``: it has no NTD)."""
    ntd = getattr(scn.controller, "ntd", None)
    return None if ntd is None else bool(ntd.enabled)


def metrics_record(res: RunResult) -> dict[str, Any]:
    """What ``metrics.json`` holds."""
    return {
        "scenario": res.scenario.name,
        "controller": res.scenario.controller.KIND,
        "ntd": ntd_on(res.scenario),
        "level": res.scenario.level,
        "seed": res.scenario.seed,
        "status": res.status,
        "stop_reason": res.trace.stop_reason,
        "wall_s": res.wall,
        "samples": len(res.trace),
        "version": __version__,
        "key": res.scenario.key(),
        "health": res.health.as_dict(),
        "cleaning": res.cleaning.as_dict() if res.cleaning is not None else None,
        "metrics_true": res.metrics_true.as_dict(),
        "metrics_meas": res.metrics_meas.as_dict(),
    }


def check_out_dir(out: Path) -> Path:
    """An output folder that exists or can be created (not a file), proven writable."""
    return ensure_writable_dir(out)


RUN_FILES = ("trace.parquet", "scenario.toml", "metrics.json")
"""Files every run folder has (plus ``force.png``/``controller.png`` with plots, and the
``manifest.json`` that vouches for them all, written last)."""


def folder_kind(path: Path) -> str:
    """What ``path`` holds: ``missing``, ``empty``, ``run`` (an avic run folder: a manifest
    of kind run, or the files of one), ``compare``, ``reproduce`` or ``train-anfis`` (the
    folders of those commands: their marker, :data:`FOLDER_MARKERS`), ``file`` or
    ``foreign`` (anything else: not written into without --force)."""
    if not path.exists() and not path.is_symlink():
        return "missing"
    if not path.is_dir():
        return "file"
    try:
        names = {e.name for e in os.scandir(path)}
    except OSError:
        return "foreign"
    if not names:
        return "empty"
    man = read_manifest(path)
    if man is not None and man.get("kind") in ("run", "compare"):
        return str(man["kind"])
    for kind, marker in FOLDER_MARKERS.items():
        if marker in names:
            return kind
    if {"metrics.json", "trace.parquet"} <= names:  # written before manifests existed
        return "run"
    if "report.md" in names:  # reproduce and train-anfis folders from before their markers
        try:
            with open(path / "report.md", encoding="utf-8", errors="replace") as fh:
                head = fh.readline(200).strip()
        except OSError:
            head = ""
        for kind, title in _REPORT_TITLES.items():
            if head == title:
                return kind
    return "foreign"


COMPARE_MARKER = "avic-compare.json"
"""The file that marks a compare folder (written before its first run)."""
FOLDER_MARKERS = {
    "compare": COMPARE_MARKER,
    "reproduce": "avic-reproduce.json",
    "train-anfis": "avic-train-anfis.json",
}
"""The file that marks each kind of avic results folder but a run's (written first)."""
_REPORT_TITLES = {
    "reproduce": "# Reproduction of the seed paper on the 1-D contact model",
    "train-anfis": "# ANFIS for the update rate σ: training report",
}


def run_identity(path: Path) -> dict[str, Any]:
    """The identity of the run in an avic run folder (its manifest or metrics.json), or {}."""
    man = read_manifest(path)
    if man is not None and man.get("kind") == "run":
        return man
    try:
        rec = json.loads(read_input_text(path / "metrics.json", what="metrics file"))
    except (AvicError, ValueError, RecursionError):
        return {}
    return rec if isinstance(rec, dict) else {}


def write_run(res: RunResult, out: Path, plots: bool = True, *, in_place: bool = False,
              progress: Any = None) -> list[Path]:  # fmt: skip
    """Write a run's files to folder ``out``; return their paths (the manifest last).

    By default the files go into a staging sibling of ``out`` that replaces ``out`` with
    one rename (:func:`avic.core.io.staged_dir`): ``out`` is visible complete or not at
    all, an interrupted write leaves the previous folder untouched. ``in_place`` (an
    existing folder that is not ours, written with ``--force``) writes each file
    atomically into ``out`` itself, removes an old manifest first and writes the new one
    last, so a reader that checks the manifest never takes a half-written folder for a run.
    A folder that holds anything but a run is always written in place (its other files
    stay). ``progress(label)`` is called before each stage (writing, plotting).
    """
    if folder_kind(out) in ("foreign", "compare"):
        in_place = True  # never replace a folder that holds anything but a run
    try:
        if in_place:
            ensure_writable_dir(out)
            with contextlib.suppress(FileNotFoundError):
                (out / MANIFEST).unlink()
            names = _write_files(res, out, plots, progress)
        else:  # no fsync per file: the folder is published whole, its manifest checks it
            with staged_dir(out) as stage:
                names = _write_files(res, stage, plots, progress, sync=False)
    except OSError as e:
        raise fs_error(e, out, "cannot write the run") from None
    return [out / n for n in names]


def _write_files(res: RunResult, folder: Path, plots: bool, progress: Any,
                 sync: bool = True) -> list[str]:  # fmt: skip
    """Write trace, scenario, plots, metrics and (last) the manifest into ``folder``
    (``sync``: fsync each text file, :func:`avic.core.io.atomic_open`)."""
    if progress:
        progress("writing the trace")
    write_trace(folder / "trace.parquet", res.trace)
    write_text(folder / "scenario.toml", dumps(res.scenario), sync=sync)
    names = ["trace.parquet", "scenario.toml"]
    if plots:
        if progress:
            progress("plotting")
        from avic.plots import plot_run

        names += [p.name for p in plot_run(res.trace, res.scenario.name, folder,
                                           res.scenario.controller.KIND)]  # fmt: skip
        if res.cleaning is not None and not math.isnan(res.cleaning.path_fraction):
            names.append(C.plot_coverage(res.trace, folder / "coverage.png",
                                         title=res.scenario.name,
                                         radius=footprint_radius(res.scenario)).name)  # fmt: skip
    rec = metrics_record(res)
    write_json(folder / "metrics.json", rec, sync=sync)
    names.append("metrics.json")
    s = res.scenario
    write_manifest(folder, names, sync=sync, kind="run", key=rec["key"], scenario=s.name,
                   controller=s.controller.KIND, level=s.level, seed=s.seed,
                   status=rec["status"], version=__version__)  # fmt: skip
    names.append(MANIFEST)
    return names


def summary(res: RunResult) -> str:
    """A short plain-text table of the main metrics."""
    mt, mm = res.metrics_true, res.metrics_meas
    rows = M.metric_rows(mt, mm)
    s = res.scenario
    ntd = getattr(s.controller, "ntd", None)  # a plug-in controller may have none
    ntd_text = (
        "no NTD"
        if ntd is None
        else f"NTD on (r {ntd.r:g}, h {ntd.h:g})"
        if ntd.enabled
        else "NTD off"
    )
    head = (f"{s.name} · {s.controller.KIND} · {ntd_text} · {s.level} · seed {s.seed} · "
            f"{res.trace.t[-1] if len(res.trace) else 0:.2f} s simulated in {res.wall:.2f} s")  # fmt: skip
    lines = [head, f"{'metric':<24}{'true force':>12}{'measured':>12}"]
    lines += [f"{name:<24}{a:>12.4g}{b:>12.4g}" for name, a, b in rows]
    if res.cleaning is not None:
        c = res.cleaning
        lines.append(f"cleaning: {100 * c.path_fraction:.1f} % of the path and "
                     f"{100 * c.area_fraction:.1f} % of the swept area within ±10 % of f_d")  # fmt: skip
    if res.trace.stop_reason:
        lines.append(f"stopped: {res.trace.stop_reason}")
    lines.append(res.health.line())
    return "\n".join(lines)
