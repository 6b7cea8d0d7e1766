"""The run observer that streams or saves a run to Rerun, and :func:`record_trace` for a
finished trace.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import socket
import threading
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
from avic.recorder import context, task
from avic.recorder.blueprint import default_blueprint
from avic.recorder.meshes import Array, body_entity, world_meshes
from avic.recorder.modes import (
    APPLICATION_ID,
    FLUSH_TIMEOUT,
    SERVE_GRPC_PORT,
    SERVE_WEB_PORT,
    TIMELINE,
    RecorderMode,
    check_mode_here,
    check_save_path,
    free_port,
    parse_mode,
    viewer_executable,
    web_viewer_url,
)
from avic.recorder.poses import BodyPoses
from avic.recorder.signals import (
    SignalView,
    contact_changes,
    controller_params,
    signal_views,
)
from numpy.typing import NDArray

#: Intermediate (growing) path strips have at most this many points.
PATH_MAX_POINTS = 1000
#: The coverage map is updated every this many seconds of simulated time [s].
COVERAGE_PERIOD = 0.25
#: Line widths [UI points]: planned path, actual path, gauge lines.
PLANNED_WIDTH = 1.5
ACTUAL_WIDTH = 2.5
#: Colours (RGB).
C_PLANNED = (90, 90, 90)
C_ACTUAL = (20, 110, 230)
C_NORMAL = (220, 30, 30)
C_DESIRED = (20, 20, 20)
C_TANGENTIAL = (255, 150, 0)
C_CONTACT = (255, 210, 0)
C_FREE = (150, 150, 150)

Say = Callable[[str], None]


# ----------------------------------------------------------------------------------------
# the recorder


def _f64(a: Any) -> Array:
    return np.asarray(a, dtype=np.float64)


def _times(t: Any) -> rr.TimeColumn:
    """The ``sim_time`` column of times ``t`` [s], rounded to whole nanoseconds (rerun
    truncates float seconds: 1.025 s would become 1.024999999 s)."""
    ns = np.round(_f64(t) * 1e9).astype(np.int64)
    return rr.TimeColumn(TIMELINE, duration=ns.astype("timedelta64[ns]"))


def _ui(points: float) -> float:
    """A radius in UI points (Rerun stores them as negative radii): the same width at any
    zoom."""
    return -abs(float(points))


def _warn(msg: str) -> None:
    warnings.warn(msg, RuntimeWarning, stacklevel=3)


def _size(n: int) -> str:
    return f"{n / 1e6:.1f} MB" if n >= 1_000_000 else f"{max(1.0, n / 1e3):.0f} kB"


class RerunRecorder:
    """Stream a run to Rerun; a :class:`avic.envs.observer.RunObserver`.

    Args:
        mode: ``spawn``, ``connect[=ADDR]``, ``serve[=PORT]`` or ``save=FILE.rrd`` (see
            :func:`parse_mode`), or a parsed :class:`RecorderMode`. Checked here, before the
            run: a bad path, ``spawn`` without a display and ``connect`` with no viewer
            listening fail with one line (:class:`OutputError`) within 2 s.
        frame_rate: at most this many 3D frames per second of simulated time [Hz].
        force_scale: length of the force arrows per newton [m/N].
        path_period: the growing path strip is logged every this many seconds [s].
        flush_rows: ``update`` sends as soon as this many rows are pending.
        live_period: in the live modes, ``update`` also sends when this many seconds of wall
            time have passed since the last send [s].
        application_id: Rerun application id (blueprints are stored per application).
        say: where one-line messages for the user go (the ``serve`` URL, the file written);
            default: nowhere.
        warn: where one-line warnings go (a live viewer that did not take the data);
            default: ``warnings.warn`` (``RuntimeWarning``).
        check: run the checks of :func:`avic.recorder.modes.check_mode_here`.

    Raises:
        ConfigError, OutputError: see :func:`parse_mode` and ``check``.
    """

    def __init__(
        self,
        mode: str | RecorderMode,
        *,
        frame_rate: float = 50.0,
        force_scale: float = task.FORCE_SCALE,
        path_period: float = 1.0,
        flush_rows: int = 4000,
        live_period: float = 0.1,
        application_id: str = APPLICATION_ID,
        say: Say | None = None,
        warn: Say | None = None,
        check: bool = True,
    ) -> None:
        self.mode = parse_mode(mode)
        if not frame_rate > 0:
            raise ConfigError(f"must be > 0 Hz, got {frame_rate!r}", field="frame_rate")
        if not path_period > 0:
            raise ConfigError(f"must be > 0 s, got {path_period!r}", field="path_period")
        if flush_rows < 1:
            raise ConfigError(f"must be >= 1, got {flush_rows!r}", field="flush_rows")
        if not force_scale > 0:
            raise ConfigError(f"must be > 0 m/N, got {force_scale!r}", field="force_scale")
        if check:
            check_mode_here(self.mode)
        self.frame_rate = float(frame_rate)
        self.force_scale = float(force_scale)
        self.path_period = float(path_period)
        self.flush_rows = int(flush_rows)
        self.live_period = float(live_period)
        self.application_id = application_id
        self._say: Say = say if say is not None else (lambda _msg: None)
        self._warn: Say = warn if warn is not None else _warn
        self.info: RunInfo | None = None
        #: The web viewer's address (``serve`` mode, after ``start``).
        self.viewer_url: str | None = None
        #: The gRPC stream's address (``serve`` mode, after ``start``).
        self.grpc_url: str | None = None
        self._rec: rr.RecordingStream | None = None
        self._serving: rr.RecordingStream | None = None
        self._tmp: Path | None = None
        self._kin: BodyPoses | None = None
        self._views: list[SignalView] | None = None
        self._camera: task.Camera | None = None
        self._probe: task.SurfaceProbe | None = None
        self._coverage: task.CoverageGrid | None = None
        self._cov_rows = 0  # rows [0, _cov_rows) are in the coverage map
        self._cov_stride = 1
        self._cov_logged = 0  # the last row the coverage map was logged at
        self._radius = task.DEFAULT_TOOL_RADIUS
        self._toward = np.array([1.0, 0.0, 0.0])  # the gauge's side without a camera
        self._planned = False
        self._sent = 0  # rows [0, _sent) are sent
        self._valid = 0  # rows [0, _valid) are valid
        self._last_send = 0.0
        self._frame_stride = 1
        self._path_stride = 1
        self._finished = False

    # -- RunObserver ---------------------------------------------------------------------

    def start(self, info: RunInfo) -> None:
        """Open the sink, send the static geometry, the planned path and the scenario text
        (the blueprint follows with the first rows, when the trace's fields are known).

        Raises:
            OutputError: the temporary file cannot be created (save mode), the viewer cannot
                be spawned, the ports cannot be served.
            AssetError: the model lacks the arm joints.
            RuntimeError: called twice.
        """
        if self._rec is not None or self._finished:
            raise RuntimeError("RerunRecorder.start called twice")
        self.info = info
        self._kin = BodyPoses(info.model) if info.model is not None else None
        self._frame_stride = max(1, math.ceil(1.0 / (self.frame_rate * info.dt_record) - 1e-9))
        self._path_stride = max(1, round(self.path_period / info.dt_record))
        self._cov_stride = max(1, round(COVERAGE_PERIOD / info.dt_record))
        scenario = dict(info.scenario)
        rec = rr.RecordingStream(
            self.application_id,
            recording_id=context.recording_id(info.name, scenario, info.level,
                                              uuid.uuid4().hex[:8]),
        )  # fmt: skip
        mode = self.mode
        try:
            if mode.kind == "save":
                if mode.path is None:
                    raise RuntimeError("save mode without a path")
                self._tmp = self._make_tmp(check_save_path(mode.path))
                rec.save(self._tmp)
            elif mode.kind == "spawn":
                rr.sinks.spawn(recording=rec, executable_path=viewer_executable(),
                               hide_welcome_screen=True)  # fmt: skip
            elif mode.kind == "serve":
                self._serve(rec)
            else:
                rec.connect_grpc(mode.url)
        except (RuntimeError, OSError, ValueError) as e:
            self._discard_tmp()
            raise OutputError(f"rerun {mode.kind}: {e}") from e
        rec.set_log_time_enabled(False)  # sim_time only: no wall-clock "latency" in viewers
        rec.set_log_tick_enabled(False)
        self._rec = rec
        rec.send_recording_name(context.recording_name(info.name, scenario, info.level))
        self._log_static(info)
        self._last_send = time.monotonic()

    def update(self, trace: Trace, i0: int, i1: int) -> None:
        """Note that rows ``[i0, i1)`` are valid; send the pending rows if enough are waiting
        (``flush_rows``) or, live, if ``live_period`` has passed."""
        self._require_started()
        self._ensure_blueprint(trace)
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
        """Send the remaining rows, the final paths, the coverage map, the metrics; close
        the sink (save: rename the temporary file to ``FILE`` and say its size; serve: keep
        the server up until :meth:`close`)."""
        rec = self._require_started()
        self._ensure_blueprint(trace)
        n = len(trace)
        self._valid = n
        if self._sent < n:
            self._send(trace, self._sent, n, last=True)
        elif n > 0 and self._kin is not None and trace.q is not None:
            self._send_world(trace, n - 1, n, last=True)
        if n > 0 and self._kin is not None:
            self._send_paths(trace, np.array([n - 1]), full=True)
            if not self._planned and trace.p_ref is not None:
                self._log_planned(
                    _f64(trace.p_ref), _f64(trace.n_est) if trace.n_est is not None else None
                )
            self._send_coverage(trace, n, force=True)
        self._log_info(trace)
        self._finished = True
        if self.mode.kind == "serve":
            self._flush_live(rec)
            self._serving = rec
            self._rec = None
            return
        self._rec = None
        if self.mode.live:
            self._flush_live(rec)
        else:
            try:
                rec.flush(timeout_sec=1e38)
            except RuntimeError as e:  # rerun's report of a sink that cannot be written
                rec.disconnect()
                self._discard_tmp()
                raise OutputError(f"rerun save={self.mode.path}: {e}") from e
        rec.disconnect()
        if self._tmp is not None and self.mode.path is not None:
            try:
                os.replace(self._tmp, self.mode.path)
            except OSError as e:
                self._discard_tmp()
                raise OutputError(f"rerun save={self.mode.path}: {e}") from e
            self._tmp = None
            size = self.mode.path.stat().st_size
            self._say(f"rerun: wrote {self.mode.path} ({_size(size)}); open it with "
                      f"`rerun {self.mode.path}`")  # fmt: skip

    # -- lifetime ------------------------------------------------------------------------

    def close(self) -> None:
        """Close the sink: abandon an unfinished recording (deleting the temporary file), or
        stop serving."""
        for r in (self._rec, self._serving):
            if r is not None:
                with contextlib.suppress(Exception):
                    r.disconnect()
        self._rec = None
        self._serving = None
        self._discard_tmp()

    def serve_until_interrupted(self, stop: threading.Event | None = None) -> None:
        """``serve`` mode: keep the web viewer and the gRPC server up until Ctrl-C (SIGINT),
        SIGTERM or ``stop`` is set; then close. Does nothing in the other modes."""
        if self.mode.kind != "serve" or self._serving is None:
            return
        ev = stop if stop is not None else threading.Event()
        main = threading.current_thread() is threading.main_thread()
        old: dict[signal.Signals, Any] = {}
        if main:  # SIGINT explicitly: a shell starts background jobs with SIGINT ignored
            for sig in (signal.SIGINT, signal.SIGTERM):
                old[sig] = signal.getsignal(sig)
                signal.signal(sig, lambda *_: ev.set())
        self._say(f"rerun: serving {self.viewer_url} until Ctrl-C")
        try:
            while not ev.wait(0.2):
                pass
        except KeyboardInterrupt:
            pass
        finally:
            for sig, h in old.items():
                signal.signal(sig, h)
            self.close()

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

    @property
    def views(self) -> list[SignalView]:
        """The time-series views of the blueprint (after the first ``update``)."""
        return list(self._views or [])

    # -- internals -----------------------------------------------------------------------

    def _require_started(self) -> rr.RecordingStream:
        if self._rec is None:
            raise RuntimeError("RerunRecorder: call start() first (and only once finish())")
        return self._rec

    def _serve(self, rec: rr.RecordingStream) -> None:
        """Serve the stream over gRPC and Rerun's web viewer from this process."""
        grpc_port = free_port(SERVE_GRPC_PORT)
        web_port = self.mode.port or free_port(SERVE_WEB_PORT)
        if self.mode.port:
            with socket.socket() as s:
                try:
                    s.bind(("", web_port))
                except OSError as e:
                    raise OutputError(
                        f"rerun serve={web_port}: port in use ({e.strerror})"
                    ) from None
        self.grpc_url = rec.serve_grpc(grpc_port=grpc_port)
        rr.serve_web_viewer(web_port=web_port, open_browser=False, connect_to=self.grpc_url)
        self.viewer_url = web_viewer_url("127.0.0.1", web_port, self.grpc_url)
        host = socket.gethostname()
        remote = web_viewer_url(host, web_port, self.grpc_url.replace("127.0.0.1", host))
        self._say(
            f"rerun: open {self.viewer_url} in a browser (from another machine: "
            f"{remote}, or tunnel ports {web_port} and {grpc_port} with ssh -L)"
        )

    def _flush_live(self, rec: rr.RecordingStream) -> None:
        try:
            rec.flush(timeout_sec=FLUSH_TIMEOUT)
        except RuntimeError as e:
            self._warn(f"rerun {self.mode.kind}: the viewer did not take the data within "
                       f"{FLUSH_TIMEOUT:g} s ({e})")  # fmt: skip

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

    def _ensure_blueprint(self, trace: Trace) -> None:
        """Build the views from the trace's fields and send the blueprint, once."""
        if self._views is not None:
            return
        info = self.info
        assert info is not None
        rec = self._require_started()
        params = controller_params(info.scenario, info.level)
        self._params_note = params.note if params is not None else ""
        self._views = signal_views(trace, info.scenario, info.level, params)
        for v in self._views:
            for s in v.series:
                rec.log(s.entity, rr.SeriesLines(names=s.name, colors=[s.color],
                                                 widths=[s.width]), static=True)  # fmt: skip
        duration = info.scenario.get("duration")
        blueprint = default_blueprint(
            info.level,
            world=self._kin is not None,
            views=self._views,
            camera=self._camera,
            duration=float(duration) if isinstance(duration, int | float) else None,
        )
        rec.send_blueprint(blueprint, make_active=True, make_default=True)

    def _log_static(self, info: RunInfo) -> None:
        rec = self._require_started()
        text = json.dumps(
            {"name": info.name, "level": info.level, "dt_record": info.dt_record,
             "scenario": info.scenario}, indent=2, default=str
        )  # fmt: skip
        rec.log(
            "/run/scenario",
            rr.TextDocument(f"```json\n{text}\n```", media_type="text/markdown"),
            static=True,
        )
        rec.log(
            "/run/info",
            rr.TextDocument(context.scenario_text(info.name, info.scenario, info.level),
                            media_type="text/markdown"),
            static=True,
        )  # fmt: skip
        rec.log("/contact", rr.StateConfiguration(values=["contact", "free"],
                colors=[(44, 160, 44), (214, 39, 40)]), static=True)  # fmt: skip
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
        rec.log("/world/contact/point", rr.Points3D.from_fields(radii=[_ui(5.0)]), static=True)
        rec.log("/world/contact/leader", rr.LineStrips3D.from_fields(radii=[_ui(1.0)],
                colors=[C_CONTACT]), static=True)  # fmt: skip
        rec.log("/world/contact_force", rr.Arrows3D.from_fields(radii=[_ui(3.0)],
                colors=[C_NORMAL], show_labels=True), static=True)  # fmt: skip
        rec.log("/world/force/desired", rr.LineStrips3D.from_fields(radii=[_ui(2.0)],
                colors=[C_DESIRED]), static=True)  # fmt: skip
        rec.log("/world/force/tangential", rr.Arrows3D.from_fields(radii=[_ui(2.5)],
                colors=[C_TANGENTIAL]), static=True)  # fmt: skip
        rec.log("/world/path/planned", rr.LineStrips3D.from_fields(radii=[_ui(PLANNED_WIDTH)],
                colors=[C_PLANNED]), static=True)  # fmt: skip
        rec.log("/world/path/actual", rr.LineStrips3D.from_fields(radii=[_ui(ACTUAL_WIDTH)],
                colors=[C_ACTUAL]), static=True)  # fmt: skip
        self._radius = task.tool_radius(model)
        self._probe = task.SurfaceProbe(model, kin.moving)
        xy = task.planned_xy(info.scenario)
        if xy is None:
            return
        xy = xy[: task.PLAN_SAMPLES]  # the path in time order, as far as the run goes
        z = self._probe.heights(xy)
        ok = np.isfinite(z)
        if ok.sum() < 2:
            return
        pts = np.column_stack((xy[ok], z[ok]))
        self._camera = task.frame_area(pts, self._radius + task.COVERAGE_MARGIN)
        self._toward = task.side_direction(self._camera)
        self._log_planned(pts + np.array([0.0, 0.0, task.PATH_LIFT]), None, lift=False)
        self._coverage = task.CoverageGrid.over(
            self._probe, xy[ok], self._radius + task.COVERAGE_MARGIN
        )

    def _log_planned(self, pts: Array, n: Array | None, *, lift: bool = True) -> None:
        rec = self._require_started()
        ok = np.all(np.isfinite(pts), axis=1)
        p = pts[ok]
        if lift:
            nn = n[ok] if n is not None else np.tile([0.0, 0.0, 1.0], (len(p), 1))
            p = p + task.PATH_LIFT * task.unit_rows(nn)
        if len(p) < 2:
            return
        rec.log("/world/path/planned", rr.LineStrips3D([p.astype(np.float32)]), static=True)
        self._planned = True

    def _send(self, trace: Trace, a: int, b: int, *, last: bool = False) -> None:
        """Send rows [a, b) of every series and the 3D frames among them."""
        rec = self._require_started()
        times = _times(trace.t[a:b])
        for v in self._views or []:
            for s in v.series:
                rec.send_columns(s.entity, indexes=[times],
                                 columns=rr.Scalars.columns(scalars=s.get(trace, a, b)))  # fmt: skip
        prev = np.asarray(trace.contact[a - 1 : b] if a > 0 else trace.contact[a:b])
        idx, states = contact_changes(prev, first=a == 0)
        if idx.size:
            rows = idx + (a - 1 if a > 0 else a)
            rec.send_columns("/contact", indexes=[_times(trace.t[rows])],
                             columns=rr.StateChange.columns(state=states))  # fmt: skip
        if self._kin is not None and trace.q is not None:
            self._send_world(trace, a, b, last=last)
            self._send_coverage(trace, b, force=last)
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
            if trace.p_tool is not None and trace.n_est is not None:
                self._send_gauge(trace, rows, times)
        ps = self._path_stride
        keys = np.arange(max(1, -(-a // ps)) * ps, b, ps)
        if keys.size:
            self._send_paths(trace, keys, full=False)

    def _send_gauge(self, trace: Trace, rows: NDArray[np.int64], times: rr.TimeColumn) -> None:
        rec = self._require_started()
        assert trace.p_tool is not None
        assert trace.n_est is not None
        f_vec = getattr(trace, "f_contact", None)
        if f_vec is None:
            f_vec = trace.f_sensor
        g = task.gauge(
            p_tool=_f64(trace.p_tool[rows]),
            n=_f64(trace.n_est[rows]),
            f_true=_f64(trace.f_true[rows]),
            f_desired=_f64(trace.fd_raw[rows]),
            penetration=_f64(trace.x[rows]) - _f64(trace.x_e[rows]),
            radius=self._radius,
            toward=self._toward,
            f_vec=_f64(f_vec[rows]) if f_vec is not None else None,
            scale=self.force_scale,
        )
        touching = np.asarray(trace.contact[rows], dtype=bool)
        colors = np.where(touching[:, None], np.array(C_CONTACT), np.array(C_FREE)).astype(np.uint8)
        labels = [f"{f:.1f} N" for f in _f64(trace.f_true[rows])]
        rec.send_columns("/world/contact/point", indexes=[times],
                         columns=rr.Points3D.columns(positions=g.contact, colors=colors))  # fmt: skip
        leader = np.stack((g.contact, g.foot), axis=1).astype(np.float32)
        rec.send_columns("/world/contact/leader", indexes=[times],
                         columns=rr.LineStrips3D.columns(strips=list(leader)))  # fmt: skip
        rec.send_columns("/world/contact_force", indexes=[times],
                         columns=rr.Arrows3D.columns(origins=g.foot, vectors=g.normal,
                                                     labels=labels))  # fmt: skip
        tick = np.stack((g.desired - g.tick, g.desired + g.tick), axis=1).astype(np.float32)
        rec.send_columns("/world/force/desired", indexes=[times],
                         columns=rr.LineStrips3D.columns(strips=list(tick)))  # fmt: skip
        rec.send_columns("/world/force/tangential", indexes=[times],
                         columns=rr.Arrows3D.columns(origins=g.foot, vectors=g.tangential))  # fmt: skip

    def _send_paths(self, trace: Trace, keys: NDArray[np.int64], *, full: bool) -> None:
        """Log the actual path (the tool tip lifted by ``PATH_LIFT`` along the normal) up to
        each row of ``keys`` (decimated unless ``full``) at its time."""
        rec = self._require_started()
        if trace.p_tool is None:
            return
        times = _times(trace.t[keys])
        p_all, n_all = trace.p_tool, trace.n_est
        strips = []
        for k in keys:
            m = int(k) + 1
            step = 1 if full else max(self._frame_stride, math.ceil(m / PATH_MAX_POINTS))
            idx = np.arange(0, m, step)
            if idx[-1] != m - 1:
                idx = np.append(idx, m - 1)
            pts = _f64(p_all[idx])
            if n_all is not None:
                pts = pts + task.PATH_LIFT * task.unit_rows(_f64(n_all[idx]))
            strips.append(pts[np.all(np.isfinite(pts), axis=1)].astype(np.float32))
        rec.send_columns("/world/path/actual", indexes=[times],
                         columns=rr.LineStrips3D.columns(strips=strips))  # fmt: skip

    def _send_coverage(self, trace: Trace, b: int, *, force: bool) -> None:
        """Add rows up to ``b`` to the coverage map; log it at each multiple of the coverage
        period passed (and at ``b`` when ``force``)."""
        cov = self._coverage
        if cov is None or trace.p_tool is None:
            return
        rec = self._require_started()
        st = self._cov_stride
        fs = self._frame_stride
        stamps = []
        a = self._cov_rows
        for k in range((a // st + 1) * st, b + 1, st):
            stamps.append(k)
        if force and (not stamps or stamps[-1] != b):
            stamps.append(b)
        stamps = [k for k in stamps if k > self._cov_logged]
        for k in stamps:
            rows = np.arange(self._cov_rows, k, fs)
            if rows.size:
                touching = np.asarray(trace.contact[rows], dtype=bool)
                r = rows[touching]
                if r.size:
                    dt = np.full(r.size, fs * (self.info.dt_record if self.info else 1.0))
                    radius = np.full(r.size, task.footprint_radius(self._radius))
                    cov.add(_f64(trace.p_tool[r])[:, :2], radius, _f64(trace.f_true[r]),
                            _f64(trace.fd_raw[r]), dt)  # fmt: skip
                self._cov_rows = int(rows[-1]) + fs
            self._cov_logged = k
            verts, tri, colors = cov.mesh()
            if not tri.size:
                continue
            t_k = float(trace.t[min(k, len(trace.t)) - 1])
            rec.set_time(TIMELINE, duration=np.timedelta64(round(t_k * 1e9), "ns"))
            rec.log("/world/coverage", rr.Mesh3D(
                vertex_positions=verts, triangle_indices=tri, vertex_colors=colors,
                vertex_normals=np.tile(np.array([0.0, 0.0, 1.0], dtype=np.float32), (len(verts), 1))))  # fmt: skip
        rec.reset_time()

    def _log_info(self, trace: Trace) -> None:
        rec = self._require_started()
        info = self.info
        assert info is not None
        head, _, body = context.scenario_text(info.name, info.scenario, info.level).partition(
            "\n\n"
        )
        lines = [head]  # the result first: it is what the view is read for at the end
        lines += context.metrics_lines(trace, health=_health(trace, info.scenario, info.level))
        lines += ["", "### Scenario", body]
        if self._kin is not None:
            lines += ["", "### 3D", f"paths drawn {task.PATH_LIFT * 1e3:g} mm above the tool "
                      f"tip along the normal; force arrows {self.force_scale * 1e3:g} mm/N "
                      "beside the tool (black tick: desired force; orange: tangential); "
                      "coverage: force received / desired under the tool's footprint, blue −"
                      f"{task.COVERAGE_RANGE:.0%}, green on target, red +{task.COVERAGE_RANGE:.0%}"]  # fmt: skip
        if getattr(self, "_params_note", ""):
            lines.append(f"\n{self._params_note}")
        rec.log("/run/info", rr.TextDocument("\n".join(lines), media_type="text/markdown"),
                static=True)  # fmt: skip
        n = len(trace)
        t_end = float(trace.t[-1]) if n else 0.0
        summary = [
            f"rows: {n}",
            f"duration: {t_end:.6g} s",
            f"stop reason: {trace.stop_reason or '(completed)'}",
            f"breakpoints [s]: {', '.join(f'{b:g}' for b in trace.breakpoints) or '-'}",
        ]
        rec.log("/run/summary", rr.TextDocument("\n".join(summary)), static=True)


def _health(trace: Trace, scenario: Mapping[str, Any], level: Level) -> str | None:
    """The health verdict of the run (:func:`avic.health.assess`; a reading is stale only past
    one sensor period plus one control period, as ``avic.runner.health_of`` counts it)."""
    if len(trace) < 2:
        return None
    from avic import health as H

    try:
        cfg = H.HealthConfig()
        arm = scenario.get("arm")
        if level == "arm" and isinstance(arm, Mapping):
            hold = 1.0 / float(arm["sensor"]["rate_hz"]) + float(arm["control_dt"])
            cfg = cfg.replace(stale_after=max(cfg.stale_after, hold))
        return H.assess(trace, level, cfg).line().removeprefix("health: ")
    except Exception as e:  # the verdict is context, never a reason to lose a recording
        return f"(no verdict: {type(e).__name__}: {e})"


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
        scenario: plain data shown under ``/run/scenario`` (and the planned path, the
            camera, the σ bound and the adaptive terms' scale come from it).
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
