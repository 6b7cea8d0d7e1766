"""The Rerun recorder (avic.recorder): recordings are saved and read back with rerun's own
RRD reader (``rerun.chunk.RrdReader``); no viewer is spawned."""

from __future__ import annotations

import socket
import warnings
from pathlib import Path

import mujoco
import numpy as np
import pyarrow as pa
import pytest
import rerun as rr
from avic import robot_assets
from avic.core.errors import AvicError, ConfigError, OutputError
from avic.core.trace import Trace
from avic.envs.observer import RunInfo, RunObserver
from avic.recorder import (
    DEFAULT_URL,
    BodyPoses,
    RerunRecorder,
    hfield_mesh,
    parse_mode,
    record_trace,
    world_meshes,
)
from rerun.chunk import RrdReader
from rrd import read_rows

HOME_Q = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
CTL_FIELDS = ("fd_smooth", "fd_dot", "delta_f", "sigma", "gamma_b", "gamma_k", "delta_b",
              "delta_k", "integral", "u")  # fmt: skip
DT = 0.005  # [s], 200 Hz


def make_trace(n: int, *, arm: bool, dt: float = DT) -> Trace:
    """A synthetic trace of ``n`` rows; the arm version moves smoothly around home."""
    t = np.arange(n) * dt
    w = 2.0 * np.pi * 0.5
    fd = 10.0 + 0.0 * t
    f = 10.0 + 2.0 * np.sin(w * t)
    ctl = {k: np.cos(w * t + i) for i, k in enumerate(CTL_FIELDS)}
    arm_fields = {}
    if arm:
        q = HOME_Q + 0.1 * np.sin(w * t[:, None] + np.arange(7))
        p = np.stack((0.3 + 0.05 * np.sin(w * t), 0.05 * np.cos(w * t), 0.475 + 0.0 * t), 1)
        arm_fields = {
            "q": q,
            "p_tool": p,
            "p_ref": p + np.array([0.0, 0.0, -0.001]),
            "n_est": np.tile([0.0, 0.0, 1.0], (n, 1)),
            "f_sensor": np.zeros((n, 3)),
        }
    return Trace(t=t, fd_raw=fd, fd_smooth=fd, f_meas=f, f_true=f, x=1e-3 * f, x_e=0.0 * t,
                 x_ref=0.0 * t, e_hat=1e-3 * f, k_e=1e4 + 0.0 * t, contact=f > 9.0,
                 controller=ctl, **arm_fields)  # fmt: skip


def column(path: Path, entity: str, name: str) -> np.ndarray:
    """A temporal column's first instance per row, over all chunks, sorted by sim_time."""
    times, values = [], []
    for chunk in RrdReader(path).stream():
        if chunk.entity_path != entity or chunk.is_static:
            continue
        rb = chunk.to_record_batch()
        times.append(rb.column("sim_time").cast(pa.int64()).to_numpy())  # [ns]
        col = rb.column(name)
        if pa.types.is_duration(col.type):
            values.append(col.cast(pa.int64()).to_numpy().astype(np.float64))
        else:
            v = np.asarray(col.to_pylist(), dtype=np.float64)
            values.append(v.reshape(len(v), -1)[:, 0])  # one instance per row
    t = np.concatenate(times)
    v = np.concatenate(values)
    return v[np.argsort(t, kind="stable")]


@pytest.fixture(scope="module")
def arm_model() -> mujoco.MjModel:
    model, _ = robot_assets.compile_scene()
    return model


def _quat_xyzw_mat(q: np.ndarray) -> np.ndarray:
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])  # fmt: skip


# ----------------------------------------------------------------------------------------
# modes and paths


def test_parse_mode_forms(tmp_path: Path) -> None:
    assert parse_mode("spawn").kind == "spawn"
    assert parse_mode("connect").url == DEFAULT_URL
    assert parse_mode("connect=rerun+http://10.0.0.2:9000/proxy").url == (
        "rerun+http://10.0.0.2:9000/proxy"
    )
    assert parse_mode("connect=localhost:9877").url == "rerun+http://localhost:9877/proxy"
    m = parse_mode(f"save={tmp_path / 'a.rrd'}")
    assert m.kind == "save"
    assert m.path == tmp_path / "a.rrd"
    assert not m.live


@pytest.mark.parametrize("mode", ["", "view", "spawn=1", "connect=", "connect=http://x:1/proxy",
                                  "connect=rerun+http://x:1/other", "connect=host:notaport"])  # fmt: skip
def test_bad_mode_is_config_error(mode: str) -> None:
    with pytest.raises(ConfigError):
        parse_mode(mode)


def test_bad_save_path_is_output_error(tmp_path: Path) -> None:
    (tmp_path / "dir.rrd").mkdir()
    (tmp_path / "file").write_text("x")
    bad = [
        tmp_path / "missing" / "run.rrd",  # parent missing
        tmp_path / "dir.rrd",  # a folder
        tmp_path,  # a folder
        tmp_path / "file" / "run.rrd",  # parent is a file
        tmp_path / "run.txt",  # not .rrd
    ]
    for p in bad:
        with pytest.raises(OutputError):
            RerunRecorder(f"save={p}")
        assert issubclass(OutputError, AvicError)
    with pytest.raises(OutputError):
        parse_mode("save=")
    with pytest.raises(OutputError):
        record_trace(make_trace(10, arm=False), None, f"save={bad[0]}")


# ----------------------------------------------------------------------------------------
# 1-D


def test_1d_recording_reads_back(tmp_path: Path) -> None:
    trace = make_trace(1234, arm=False)
    out = record_trace(trace, None, f"save={tmp_path / 'oned.rrd'}", "oned")
    assert out == tmp_path / "oned.rrd"
    assert out.is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["oned.rrd"]  # no temp file left
    reader = RrdReader(out)
    assert len(reader.recordings()) == 1
    assert len(reader.blueprints()) == 1
    rows, static = read_rows(out)
    expected = {"/force/fd_raw", "/force/fd_smooth", "/force/measured", "/force/true",
                "/force_error/measured", "/force_error/true", "/sigma/value",
                "/command/e_hat", "/integral/value"}  # fmt: skip
    assert set(rows) == expected | {"/contact"}
    assert all(rows[p] == len(trace) for p in expected)
    assert not any(p.startswith(("/world", "/joints")) for p in set(rows) | static)
    assert {"/run/scenario", "/run/summary", "/run/info"} <= static
    np.testing.assert_allclose(column(out, "/force/measured", "Scalars:scalars"), trace.f_meas)
    np.testing.assert_allclose(column(out, "/command/e_hat", "Scalars:scalars"), 1e3 * trace.e_hat)
    np.testing.assert_allclose(
        column(out, "/force_error/true", "Scalars:scalars"), trace.fd_raw - trace.f_true
    )
    # the contact flag as state changes: one row per change (and the first row)
    changes = 1 + int(np.count_nonzero(np.diff(trace.contact.astype(int))))
    assert rows["/contact"] == changes
    t_ns = column(out, "/force/measured", "sim_time")
    np.testing.assert_array_equal(t_ns, np.round(trace.t * 1e9))  # rounded, not truncated


def test_missing_controller_fields_are_skipped(tmp_path: Path) -> None:
    trace = make_trace(50, arm=False)
    trace = Trace(**{**trace.__dict__, "controller": {"sigma": trace.controller["sigma"]}})
    out = record_trace(trace, None, f"save={tmp_path / 'c.rrd'}")
    rows, _ = read_rows(out)
    assert "/sigma/value" in rows
    assert "/command/e_hat" in rows  # from trace.e_hat, always there
    assert not any(p.startswith(("/integral", "/adaptive")) for p in rows)


# ----------------------------------------------------------------------------------------
# arm


def test_arm_recording_has_world(tmp_path: Path, arm_model: mujoco.MjModel) -> None:
    trace = make_trace(1000, arm=True)  # 5 s
    out = record_trace(trace, arm_model, f"save={tmp_path / 'arm.rrd'}", "arm")
    rows, static = read_rows(out)
    assert rows["/force/measured"] == len(trace)
    assert all(rows[f"/joints/q{i}"] == len(trace) for i in range(7))
    n_frames = len(range(0, len(trace), 4)) + 1  # 50 Hz of a 200 Hz trace, plus the last row
    for link in range(1, 8):
        assert rows[f"/world/panda_link{link}"] == n_frames
    assert rows["/world/tool"] == n_frames
    assert rows["/world/contact/point"] == n_frames
    assert rows["/world/contact_force"] == n_frames
    assert rows["/world/force/tangential"] == n_frames
    assert rows["/world/path/actual"] == 4 + 1  # every 1 s, plus the full path at the end
    assert "/world/panda_link0" in static  # fixed base: one static transform
    meshes = {p for p in static if p.count("/") == 3}
    assert "/world/panda_link3/panda_link3_visual" in meshes
    assert "/world/tool/tool_sphere_visual" in meshes
    assert not any("collision" in p for p in meshes)  # group 3 is hidden
    strips = [
        c.to_record_batch().column("LineStrips3D:strips").to_pylist()
        for c in RrdReader(out).stream()
        if c.entity_path == "/world/path/actual" and not c.is_static
    ]
    assert max(len(s[0]) for chunk in strips for s in chunk) == len(trace)


def test_geometry_and_transforms_match_mujoco(arm_model: mujoco.MjModel) -> None:
    """Body-local meshes placed by the logged (x, y, z, w) body poses land where MuJoCo puts
    the geoms."""
    kin = BodyPoses(arm_model)
    q = HOME_Q + 0.3
    pos, quat = kin.poses(q[None])
    data = mujoco.MjData(arm_model)
    data.qpos[kin.qpos_adr] = q
    mujoco.mj_kinematics(arm_model, data)
    moving = {int(b): k for k, b in enumerate(kin.moving)}
    meshes = world_meshes(arm_model)
    assert meshes
    for m in meshes:
        g = mujoco.mj_name2id(arm_model, mujoco.mjtObj.mjOBJ_GEOM, m.entity.rsplit("/", 1)[1])
        assert arm_model.geom_group[g] == 2
        if m.body in moving:
            k = moving[m.body]
            R, p = _quat_xyzw_mat(quat[0, k]), pos[0, k]
        else:
            R, p = data.xmat[m.body].reshape(3, 3), data.xpos[m.body]
        world = m.vertices.astype(np.float64) @ R.T + p
        G = data.geom_xmat[g].reshape(3, 3)
        ref = (world - data.geom_xpos[g]) @ G  # back in the geom frame
        lo, hi = ref.min(0), ref.max(0)
        c, h = arm_model.geom_aabb[g, :3], arm_model.geom_aabb[g, 3:]
        np.testing.assert_allclose((lo + hi) / 2, c, atol=2e-4, err_msg=m.entity)
        np.testing.assert_allclose((hi - lo) / 2, h, atol=2e-4, err_msg=m.entity)
        assert m.triangles.max() < len(m.vertices)
        np.testing.assert_allclose(np.linalg.norm(m.normals, axis=1), 1.0, atol=1e-5)
    tool = kin.moving.tolist().index(mujoco.mj_name2id(arm_model, mujoco.mjtObj.mjOBJ_BODY, "tool"))
    np.testing.assert_allclose(pos[0, tool], data.xpos[kin.moving[tool]], atol=1e-12)


def test_primitives_and_hfield_meshes() -> None:
    spec = mujoco.MjSpec()
    spec.add_hfield(name="hf", nrow=5, ncol=7, size=[0.3, 0.2, 0.05, 0.01],
                    userdata=np.linspace(0, 1, 35).tolist())  # fmt: skip
    wb = spec.worldbody
    G = mujoco.mjtGeom
    wb.add_geom(name="sphere", type=G.mjGEOM_SPHERE, size=[0.1, 0, 0])
    wb.add_geom(name="capsule", type=G.mjGEOM_CAPSULE, size=[0.05, 0.2, 0])
    wb.add_geom(name="cylinder", type=G.mjGEOM_CYLINDER, size=[0.05, 0.1, 0])
    wb.add_geom(name="box", type=G.mjGEOM_BOX, size=[0.1, 0.2, 0.3])
    wb.add_geom(name="ellipsoid", type=G.mjGEOM_ELLIPSOID, size=[0.1, 0.2, 0.3])
    wb.add_geom(name="plane", type=G.mjGEOM_PLANE, size=[0.5, 0.4, 0.1])
    wb.add_geom(name="hidden", type=G.mjGEOM_BOX, size=[0.1, 0.1, 0.1], group=3)
    wb.add_geom(name="transparent", type=G.mjGEOM_BOX, size=[0.1, 0.1, 0.1], rgba=[1, 1, 1, 0])
    wb.add_geom(name="terrain", type=G.mjGEOM_HFIELD, hfieldname="hf")
    model = spec.compile()
    meshes = {m.entity.rsplit("/", 1)[1]: m for m in world_meshes(model)}
    assert set(meshes) == {"sphere", "capsule", "cylinder", "box", "ellipsoid", "plane", "terrain"}
    half = {"sphere": [0.1] * 3, "capsule": [0.05, 0.05, 0.25], "cylinder": [0.05, 0.05, 0.1],
            "box": [0.1, 0.2, 0.3], "ellipsoid": [0.1, 0.2, 0.3], "plane": [0.5, 0.4, 0.0]}  # fmt: skip
    for name, h in half.items():
        v = meshes[name].vertices
        np.testing.assert_allclose((v.max(0) - v.min(0)) / 2, h, atol=1e-6, err_msg=name)
        if name != "plane":  # closed and convex: normals point away from the centre
            assert np.all(np.sum(meshes[name].normals * v, axis=1) > 0), name
    hv = meshes["terrain"].vertices
    np.testing.assert_allclose(hv.min(0), [-0.3, -0.2, 0.0], atol=1e-6)
    np.testing.assert_allclose(hv.max(0), [0.3, 0.2, 0.05], atol=1e-6)
    v, f = hfield_mesh(model, 0)
    assert v.shape == (35, 3)
    assert f.shape == (2 * 4 * 6, 3)
    np.testing.assert_allclose(v[:7, 1], -0.2)  # row 0 of the data is at y = -size[1]
    np.testing.assert_allclose(v[6, 2], 6 / 34 * 0.05, rtol=1e-6)
    v2, _ = hfield_mesh(model, 0, max_samples=3)  # subsampled, last row/col kept
    assert v2.shape == (3 * 3, 3)
    np.testing.assert_allclose(v2.max(0)[:2], [0.3, 0.2])


# ----------------------------------------------------------------------------------------
# the observer path


def _observe(trace_full: Trace, n_valid: int, model: mujoco.MjModel | None, out: Path,
             *, chunk: int = 20, **options: object) -> None:  # fmt: skip
    """Drive a recorder like a loop: start, update in chunks of a preallocated trace whose
    rows >= i1 are garbage, finish with the (possibly truncated) final trace."""
    garbage = {k: v.copy() for k, v in trace_full.__dict__.items() if isinstance(v, np.ndarray)}
    for arr in garbage.values():
        arr[n_valid:] = np.nan if arr.dtype.kind == "f" else 0
    filling = Trace(**{**trace_full.__dict__, **garbage})
    rec = RerunRecorder(f"save={out}", **options)  # type: ignore[arg-type]
    assert isinstance(rec, RunObserver)
    level = "arm" if trace_full.q is not None else "1d"
    rec.start(RunInfo(name="obs", level=level, model=model, scenario={"k": 1}, dt_record=DT))
    assert not out.exists()  # written to a temporary file until finish
    for i0 in range(0, n_valid, chunk):
        rec.update(filling, i0, min(i0 + chunk, n_valid))
    final = Trace(**{k: (v[:n_valid] if isinstance(v, np.ndarray) else v)
                     for k, v in filling.__dict__.items() if k != "controller"},
                  controller={k: v[:n_valid] for k, v in filling.controller.items()})  # fmt: skip
    rec.finish(final)


@pytest.mark.parametrize("flush_rows", [4000, 20])
def test_observer_matches_record_trace(
    tmp_path: Path, arm_model: mujoco.MjModel, flush_rows: int
) -> None:
    trace = make_trace(600, arm=True)
    record_trace(trace, arm_model, f"save={tmp_path / 'once.rrd'}")
    _observe(trace, len(trace), arm_model, tmp_path / "obs.rrd", flush_rows=flush_rows)
    once, _ = read_rows(tmp_path / "once.rrd")
    obs, _ = read_rows(tmp_path / "obs.rrd")
    assert obs["/force/measured"] == once["/force/measured"] == len(trace)
    assert obs == once
    np.testing.assert_allclose(
        column(tmp_path / "obs.rrd", "/force/measured", "Scalars:scalars"), trace.f_meas
    )


def test_observer_truncated_run(tmp_path: Path, arm_model: mujoco.MjModel) -> None:
    """A run stopped early: only the valid rows are recorded, no NaN garbage."""
    trace = make_trace(800, arm=True)
    _observe(trace, 437, arm_model, tmp_path / "short.rrd", chunk=20)
    rows, _ = read_rows(tmp_path / "short.rrd")
    assert rows["/force/measured"] == 437
    assert np.all(np.isfinite(column(tmp_path / "short.rrd", "/force/measured", "Scalars:scalars")))


def test_unfinished_recording_leaves_no_file(tmp_path: Path) -> None:
    out = tmp_path / "never.rrd"
    with RerunRecorder(f"save={out}") as rec:
        rec.start(RunInfo(name="x", level="1d", model=None, scenario={}, dt_record=DT))
        rec.update(make_trace(100, arm=False), 0, 100)
    assert list(tmp_path.iterdir()) == []


def test_misuse() -> None:
    rec = RerunRecorder("spawn", check=False)  # nothing is spawned before start()
    with pytest.raises(RuntimeError):
        rec.update(make_trace(3, arm=False), 0, 3)
    with pytest.raises(ConfigError):
        record_trace(make_trace(3, arm=False), mujoco.MjModel.from_xml_string("<mujoco/>"),
                     "spawn", check=False)  # fmt: skip


def test_connect_to_a_local_grpc_server() -> None:
    """``connect=HOST:PORT`` streams to a gRPC proxy (here an in-process one, no viewer)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = rr.RecordingStream("avic-test-proxy")
    server.serve_grpc(grpc_port=port)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # finish warns if the data could not be delivered
            rec = RerunRecorder(f"connect=127.0.0.1:{port}")
            trace = make_trace(200, arm=False)
            rec.start(RunInfo(name="live", level="1d", model=None, scenario={}, dt_record=DT))
            for i0 in range(0, 200, 20):
                rec.update(trace, i0, i0 + 20)
            rec.finish(trace)
    finally:
        server.disconnect()
