"""The run observer that streams or saves a run to Rerun, and :func:`record_trace` for a
finished trace.
"""

from __future__ import annotations

import contextlib
import functools
import json
import math
import os
import time
import uuid
import warnings
from collections.abc import Callable, Mapping
from pathlib import Path
from types import TracebackType
from typing import Any

import mujoco
import numpy as np
import rerun as rr
from avic.core.errors import ConfigError, OutputError
from avic.core.trace import Trace
from avic.envs.observer import Level, RunInfo
from avic.recorder.blueprint import default_blueprint
from avic.recorder.meshes import Array, body_entity, world_meshes
from avic.recorder.modes import (
    APPLICATION_ID,
    FLUSH_TIMEOUT,
    TIMELINE,
    RecorderMode,
    check_save_path,
    parse_mode,
)
from avic.recorder.poses import BodyPoses
from numpy.typing import NDArray

#: Intermediate (growing) path strips have at most this many points.
PATH_MAX_POINTS = 1000

#: (entity path, series name, colour, what to take from the trace).
_SERIES: tuple[tuple[str, str, tuple[int, int, int], str], ...] = (
    ("/force/fd_raw", "f_d raw [N]", (150, 150, 150), "fd_raw"),
    ("/force/fd_smooth", "f_d smooth [N]", (20, 20, 20), "fd_smooth"),
    ("/force/measured", "f measured [N]", (31, 119, 180), "f_meas"),
    ("/force/true", "f true [N]", (255, 127, 14), "f_true"),
    ("/contact", "contact [0/1]", (44, 160, 44), "contact"),
    ("/controller/sigma", "σ [-]", (214, 39, 40), "ctl:sigma"),
    ("/controller/delta_b", "Δb [N s/m]", (148, 103, 189), "ctl:delta_b"),
    ("/controller/delta_k", "Δk [N/m]", (140, 86, 75), "ctl:delta_k"),
    ("/controller/integral", "integral [N s]", (227, 119, 194), "ctl:integral"),
    ("/controller/e_hat", "ê [mm]", (23, 190, 207), "e_hat_mm"),
)
_JOINT_COLORS = (
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
)


# ----------------------------------------------------------------------------------------
# the recorder


def _f64(a: Any) -> Array:
    return np.asarray(a, dtype=np.float64)


def _slice(arr: Any, a: int, b: int, scale: float = 1.0) -> Array:
    """Rows ``[a, b)`` of ``arr`` as float64, times ``scale``."""
    out = _f64(arr[a:b])
    return out * scale if scale != 1.0 else out


def _times(t: Any) -> rr.TimeColumn:
    """The ``sim_time`` column of times ``t`` [s], rounded to whole nanoseconds (rerun
    truncates float seconds: 1.025 s would become 1.024999999 s)."""
    ns = np.round(_f64(t) * 1e9).astype(np.int64)
    return rr.TimeColumn(TIMELINE, duration=ns.astype("timedelta64[ns]"))


class RerunRecorder:
    """Stream a run to Rerun; a :class:`avic.envs.observer.RunObserver`.

    Args:
        mode: ``spawn``, ``connect``, ``connect=ADDR`` or ``save=FILE.rrd`` (see
            :func:`parse_mode`), or a parsed :class:`RecorderMode`. Checked here, so that a bad
            path fails before the run.
        frame_rate: at most this many 3D frames per second of simulated time [Hz].
        force_scale: length of the contact-force arrow per newton [m/N].
        path_period: the growing path strips are logged every this many seconds [s].
        flush_rows: ``update`` sends as soon as this many rows are pending.
        live_period: in the live modes, ``update`` also sends when this many seconds of wall
            time have passed since the last send [s].
        application_id: Rerun application id (blueprints are stored per application).

    Raises:
        ConfigError, OutputError: see :func:`parse_mode`.
    """

    def __init__(
        self,
        mode: str | RecorderMode,
        *,
        frame_rate: float = 50.0,
        force_scale: float = 1e-3,
        path_period: float = 1.0,
        flush_rows: int = 4000,
        live_period: float = 0.1,
        application_id: str = APPLICATION_ID,
    ) -> None:
        self.mode = parse_mode(mode)
        if not frame_rate > 0:
            raise ConfigError(f"must be > 0 Hz, got {frame_rate!r}", field="frame_rate")
        if not path_period > 0:
            raise ConfigError(f"must be > 0 s, got {path_period!r}", field="path_period")
        if flush_rows < 1:
            raise ConfigError(f"must be >= 1, got {flush_rows!r}", field="flush_rows")
        self.frame_rate = float(frame_rate)
        self.force_scale = float(force_scale)
        self.path_period = float(path_period)
        self.flush_rows = int(flush_rows)
        self.live_period = float(live_period)
        self.application_id = application_id
        self.info: RunInfo | None = None
        self._rec: rr.RecordingStream | None = None
        self._tmp: Path | None = None
        self._kin: BodyPoses | None = None
        self._sent = 0  # rows [0, _sent) are sent
        self._valid = 0  # rows [0, _valid) are valid
        self._last_send = 0.0
        self._frame_stride = 1
        self._path_stride = 1
        self._finished = False

    # -- RunObserver ---------------------------------------------------------------------

    def start(self, info: RunInfo) -> None:
        """Open the sink, send the blueprint, the static geometry and the series styles.

        Raises:
            OutputError: the temporary file cannot be created (save mode).
            AssetError: the model lacks the arm joints.
            RuntimeError: called twice.
        """
        if self._rec is not None or self._finished:
            raise RuntimeError("RerunRecorder.start called twice")
        self.info = info
        self._kin = BodyPoses(info.model) if info.model is not None else None
        self._frame_stride = max(1, math.ceil(1.0 / (self.frame_rate * info.dt_record) - 1e-9))
        self._path_stride = max(1, round(self.path_period / info.dt_record))
        blueprint = default_blueprint(info.level, world=self._kin is not None)
        rec = rr.RecordingStream(
            self.application_id, recording_id=f"{info.name}-{uuid.uuid4().hex[:12]}"
        )
        mode = self.mode
        try:
            if mode.kind == "save":
                if mode.path is None:
                    raise RuntimeError("save mode without a path")
                self._tmp = self._make_tmp(check_save_path(mode.path))
                rec.save(self._tmp, default_blueprint=blueprint)
            elif mode.kind == "spawn":
                rec.spawn(default_blueprint=blueprint)
            else:
                rec.connect_grpc(mode.url, default_blueprint=blueprint)
        except (RuntimeError, OSError, ValueError) as e:
            self._discard_tmp()
            raise OutputError(f"rerun {mode.kind}: {e}") from e
        self._rec = rec
        rec.send_recording_name(info.name)
        self._log_static(info)
        self._last_send = time.monotonic()

    def update(self, trace: Trace, i0: int, i1: int) -> None:
        """Note that rows ``[i0, i1)`` are valid; send the pending rows if enough are waiting
        (``flush_rows``) or, live, if ``live_period`` has passed."""
        self._require_started()
        self._valid = max(self._valid, int(i1))
        pending = self._valid - self._sent
        if pending <= 0:
            return
        due = pending >= self.flush_rows or (
            self.mode.live and time.monotonic() - self._last_send >= self.live_period
        )
        if due:
            self._send(trace, self._sent, self._valid)

    def finish(self, trace: Trace) -> None:
        """Send the remaining rows, the final paths and the summary; close the sink (save:
        rename the temporary file to ``FILE``)."""
        rec = self._require_started()
        n = len(trace)
        self._valid = n
        if self._sent < n:
            self._send(trace, self._sent, n, last=True)
        elif n > 0 and self._kin is not None and trace.q is not None:
            self._send_world(trace, n - 1, n, last=True)
        if n > 0 and self._kin is not None:
            self._send_paths(trace, np.array([n - 1]), full=True)
        self._log_summary(trace)
        self._rec = None
        self._finished = True
        try:
            rec.flush(timeout_sec=FLUSH_TIMEOUT if self.mode.live else 1e38)
        except RuntimeError as e:  # rerun's report of a sink that cannot be written
            if not self.mode.live:
                rec.disconnect()
                self._discard_tmp()
                raise OutputError(f"rerun save={self.mode.path}: {e}") from e
            warnings.warn(f"rerun {self.mode.kind}: {e}", RuntimeWarning, stacklevel=2)
        rec.disconnect()
        if self._tmp is not None and self.mode.path is not None:
            try:
                os.replace(self._tmp, self.mode.path)
            except OSError as e:
                self._discard_tmp()
                raise OutputError(f"rerun save={self.mode.path}: {e}") from e
            self._tmp = None

    # -- lifetime ------------------------------------------------------------------------

    def close(self) -> None:
        """Abandon an unfinished recording: close the sink and delete the temporary file.
        Does nothing after :meth:`finish`."""
        if self._rec is not None:
            with contextlib.suppress(Exception):
                self._rec.disconnect()
            self._rec = None
        self._discard_tmp()

    def __enter__(self) -> RerunRecorder:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    @property
    def path(self) -> Path | None:
        """The ``.rrd`` file (save mode), else ``None``."""
        return self.mode.path

    # -- internals -----------------------------------------------------------------------

    def _require_started(self) -> rr.RecordingStream:
        if self._rec is None:
            raise RuntimeError("RerunRecorder: call start() first (and only once finish())")
        return self._rec

    @staticmethod
    def _make_tmp(path: Path) -> Path:
        """A fresh hidden sibling of ``path`` (not created: rerun creates it with the usual
        permissions)."""
        return path.with_name(f".{path.name}.{uuid.uuid4().hex[:12]}.tmp")

    def _discard_tmp(self) -> None:
        if self._tmp is not None:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self._tmp)
            self._tmp = None

    def _log_static(self, info: RunInfo) -> None:
        rec = self._require_started()
        for path, name, color, _ in _SERIES:
            rec.log(path, rr.SeriesLines(names=name, colors=[color]), static=True)
        if info.level == "arm":
            for i, color in enumerate(_JOINT_COLORS):
                rec.log(
                    f"/joints/q{i}",
                    rr.SeriesLines(names=f"q{i} [rad]", colors=[color]),
                    static=True,
                )
        text = json.dumps(
            {"name": info.name, "level": info.level, "dt_record": info.dt_record,
             "scenario": info.scenario}, indent=2, default=str
        )  # fmt: skip
        rec.log(
            "/run/scenario",
            rr.TextDocument(f"```json\n{text}\n```", media_type="text/markdown"),
            static=True,
        )
        if self._kin is None:
            return
        kin, model = self._kin, self._kin.model
        rec.log("/world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        for b in kin.static:
            rec.log(
                body_entity(model, int(b)),
                rr.Transform3D(
                    translation=kin.xpos0[b],
                    quaternion=rr.Quaternion(xyzw=kin.xquat0[b, [1, 2, 3, 0]]),
                ),
                static=True,
            )
        double = rr.components.MeshFaceRendering.DoubleSided
        for m in world_meshes(model):
            rec.log(
                m.entity,
                rr.Mesh3D(
                    vertex_positions=m.vertices,
                    vertex_normals=m.normals,
                    triangle_indices=m.triangles,
                    albedo_factor=m.rgba,
                    face_rendering=double if m.double_sided else None,
                ),
                static=True,
            )
        rec.log(
            "/world/tool_point",
            rr.Points3D.from_fields(radii=[0.004], colors=[(255, 200, 0)]),
            static=True,
        )
        rec.log(
            "/world/contact_force",
            rr.Arrows3D.from_fields(radii=[0.002], colors=[(220, 30, 30)]),
            static=True,
        )
        rec.log("/world/path/reference", rr.LineStrips3D.from_fields(radii=[0.0008],
                colors=[(120, 120, 120)]), static=True)  # fmt: skip
        rec.log("/world/path/actual", rr.LineStrips3D.from_fields(radii=[0.0012],
                colors=[(31, 119, 180)]), static=True)  # fmt: skip

    def _series(self, trace: Trace) -> list[tuple[str, Callable[[int, int], Array]]]:
        out: list[tuple[str, Callable[[int, int], Array]]] = []
        for path, _, _, key in _SERIES:
            if key.startswith("ctl:"):
                name = key[4:]
                if name not in trace.controller:
                    continue
                arr = trace.controller[name]
                out.append((path, functools.partial(_slice, arr)))
            elif key == "e_hat_mm":
                out.append((path, functools.partial(_slice, trace.e_hat, scale=1e3)))
            else:
                arr = getattr(trace, key)
                out.append((path, functools.partial(_slice, arr)))
        if trace.q is not None:
            q = trace.q
            for i in range(q.shape[1]):
                out.append((f"/joints/q{i}", functools.partial(_slice, q[:, i])))
        return out

    def _send(self, trace: Trace, a: int, b: int, *, last: bool = False) -> None:
        """Send rows [a, b) of every series and the 3D frames among them."""
        rec = self._require_started()
        times = _times(trace.t[a:b])
        for path, get in self._series(trace):
            rec.send_columns(path, indexes=[times], columns=rr.Scalars.columns(scalars=get(a, b)))
        if self._kin is not None and trace.q is not None:
            self._send_world(trace, a, b, last=last)
        self._sent = b
        self._last_send = time.monotonic()

    def _send_world(self, trace: Trace, a: int, b: int, *, last: bool) -> None:
        rec = self._require_started()
        kin = self._kin
        assert kin is not None
        assert trace.q is not None
        s = self._frame_stride
        rows = np.arange(-(-a // s) * s, b, s)
        if last and (rows.size == 0 or rows[-1] != b - 1):
            rows = np.append(rows, b - 1)
        if rows.size:
            q = _f64(trace.q[rows])
            rows = rows[np.all(np.isfinite(q), axis=1)]
        if rows.size:
            times = _times(trace.t[rows])
            pos, quat = kin.poses(trace.q[rows])
            for k, body in enumerate(kin.moving):
                rec.send_columns(
                    body_entity(kin.model, int(body)),
                    indexes=[times],
                    columns=rr.Transform3D.columns(translation=pos[:, k], quaternion=quat[:, k]),
                )
            if trace.p_tool is not None:
                p = _f64(trace.p_tool[rows])
                rec.send_columns(
                    "/world/tool_point", indexes=[times], columns=rr.Points3D.columns(positions=p)
                )
                if trace.n_est is not None:
                    vec = (
                        _f64(trace.n_est[rows])
                        * (_f64(trace.f_true[rows]) * self.force_scale)[:, None]
                    )
                    rec.send_columns(
                        "/world/contact_force",
                        indexes=[times],
                        columns=rr.Arrows3D.columns(origins=p, vectors=vec),
                    )
        ps = self._path_stride
        keys = np.arange(max(1, -(-a // ps)) * ps, b, ps)
        if keys.size:
            self._send_paths(trace, keys, full=False)

    def _send_paths(self, trace: Trace, keys: NDArray[np.int64], *, full: bool) -> None:
        """Log the paths up to each row of ``keys`` (decimated unless ``full``) at its time."""
        rec = self._require_started()
        times = _times(trace.t[keys])
        for path, arr in (
            ("/world/path/reference", trace.p_ref),
            ("/world/path/actual", trace.p_tool),
        ):
            if arr is None:
                continue
            strips = []
            for k in keys:
                n = int(k) + 1
                step = 1 if full else max(self._frame_stride, math.ceil(n / PATH_MAX_POINTS))
                idx = np.arange(0, n, step)
                if idx[-1] != n - 1:
                    idx = np.append(idx, n - 1)
                pts = _f64(arr[idx])
                strips.append(pts[np.all(np.isfinite(pts), axis=1)].astype(np.float32))
            rec.send_columns(path, indexes=[times], columns=rr.LineStrips3D.columns(strips=strips))

    def _log_summary(self, trace: Trace) -> None:
        rec = self._require_started()
        n = len(trace)
        t_end = float(trace.t[-1]) if n else 0.0
        lines = [
            f"rows: {n}",
            f"duration: {t_end:.6g} s",
            f"stop reason: {trace.stop_reason or '(completed)'}",
            f"breakpoints [s]: {', '.join(f'{b:g}' for b in trace.breakpoints) or '-'}",
        ]
        rec.log("/run/summary", rr.TextDocument("\n".join(lines)), static=True)


def record_trace(
    trace: Trace,
    model: mujoco.MjModel | None,
    mode: str | RecorderMode,
    name: str = "run",
    *,
    scenario: Mapping[str, Any] | None = None,
    dt_record: float | None = None,
    **options: Any,
) -> Path | None:
    """Record a finished run in one go (start, one update, finish).

    Args:
        trace: the run.
        model: the arm scene's ``MjModel`` (3D scene), or ``None`` (time series only).
        mode: see :func:`parse_mode`.
        name: the recording's name.
        scenario: plain data shown under ``/run/scenario``.
        dt_record: time between rows [s]; default: the median step of ``trace.t``.
        options: keyword arguments of :class:`RerunRecorder`.

    Returns:
        The ``.rrd`` file in save mode, else ``None``.

    Raises:
        ConfigError: a model was given for a trace without joint positions.
    """
    if model is not None and trace.q is None:
        raise ConfigError("a trace without joint positions (1-D) cannot be shown on a model")
    if dt_record is None:
        dt = np.diff(_f64(trace.t))
        dt = dt[np.isfinite(dt) & (dt > 0)]
        dt_record = float(np.median(dt)) if dt.size else 1.0
    level: Level = "arm" if trace.q is not None else "1d"
    info = RunInfo(
        name=name, level=level, model=model, scenario=dict(scenario or {}), dt_record=dt_record
    )
    with RerunRecorder(mode, **options) as recorder:
        recorder.start(info)
        recorder.update(trace, 0, len(trace))
        recorder.finish(trace)
        return recorder.path
