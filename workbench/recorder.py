"""Runs streamed to the Rerun viewer (rerun-sdk 0.41): live, or saved to an ``.rrd`` file.

The simulation loops never import this module (nor rerun). A :class:`RerunRecorder` is an
*observer* (:class:`avic.envs.observer.RunObserver`): the loop calls ``start(info)``, then
``update(trace, i0, i1)`` as rows are filled, then ``finish(trace)``, with plain numpy data.
:func:`record_trace` does the three at once for a finished run.

Modes (the CLI form, parsed by :func:`parse_mode`):

* ``spawn``: start a Rerun viewer (the ``rerun`` executable on the PATH) and stream to it;
* ``connect`` / ``connect=ADDR``: stream to a running viewer over gRPC; ``ADDR`` is a Rerun
  URL ``rerun+http://HOST:PORT/proxy`` (also ``rerun://``, ``rerun+https://``) or a bare
  ``HOST:PORT``; the default is ``rerun+http://127.0.0.1:9876/proxy``;
* ``save=FILE``: write an ``.rrd`` file, atomically (to a hidden temporary file in the same
  folder, renamed to ``FILE`` at ``finish``; a run that never finishes leaves no file).

Entity paths (a contract: keep them stable). Timeline ``sim_time`` (a duration, seconds of
simulated time). Time series are ``rr.Scalars``, one sample per trace row:

======================  ==========================================================  ======
path                    value                                                       unit
======================  ==========================================================  ======
/force/fd_raw           desired force, raw ``trace.fd_raw``                         N
/force/fd_smooth        desired force after the NTD, ``trace.fd_smooth``            N
/force/measured         measured normal force ``trace.f_meas``                      N
/force/true             true contact force ``trace.f_true``                         N
/contact                tool touching the surface (0 / 1)                           -
/controller/sigma       update rate σ, ``controller["sigma"]``                      -
/controller/delta_b     damping variation Δb, ``controller["delta_b"]``             N s/m
/controller/delta_k     stiffness variation Δk, ``controller["delta_k"]``           N/m
/controller/integral    PID integral term, ``controller["integral"]``               N s
/controller/e_hat       the command ê, ``trace.e_hat`` **in millimetres**           mm
/joints/q0 ../q6        joint positions ``trace.q[:, i]`` (arm only)                rad
======================  ==========================================================  ======

A controller series missing from ``trace.controller`` is not logged.

3D scene (arm runs with a model only), under ``/world`` (MuJoCo's world frame, z up, metres):

* ``/world/<body>/<geom>``: static ``rr.Mesh3D`` of every *visible* geom (group 0, 1 or 2,
  MuJoCo's default visible groups, and alpha > 0), in body-local coordinates. Mesh geoms
  come from ``mesh_vert``/``mesh_face`` with MuJoCo's normals, height fields are
  triangulated (subsampled to at most ``HFIELD_MAX`` samples per axis), primitives
  (plane, sphere, capsule, ellipsoid, cylinder, box) are tessellated.
* ``/world/<body>``: ``rr.Transform3D`` (translation, quaternion) of the body in the world.
  Bodies driven by the 7 arm joints get one per 3D frame, computed from ``trace.q`` with
  ``mujoco.mj_kinematics`` on a scratch ``MjData`` (other joints stay at ``qpos0``); other
  bodies get one static transform (at ``qpos0``). 3D frames are decimated to at most
  ``frame_rate`` (50 Hz by default), always including the last row.
* ``/world/tool_point``: ``rr.Points3D``, the tool tip ``p_tool`` per 3D frame.
* ``/world/contact_force``: ``rr.Arrows3D`` at ``p_tool``, vector ``f_true · n_est ·
  force_scale`` (the surface's force on the tool, outward), **1 mm per N** by default.
* ``/world/path/reference`` (``p_ref``) and ``/world/path/actual`` (``p_tool``):
  ``rr.LineStrips3D``, a growing strip: the path so far every ``path_period`` (1 s) of
  simulated time (at most ``PATH_MAX_POINTS`` points), and the full-resolution path at the
  last row at ``finish``.

Run information: ``/run/scenario`` (static ``rr.TextDocument``, the scenario as JSON) and
``/run/summary`` (static, written at ``finish``: rows, duration, stop reason, breakpoints).

Default blueprint (:func:`default_blueprint`): arm runs show a 3D view of ``/world`` beside
a column with a time-series view ``Force`` (``/force/**`` and ``/contact``) above tabs
``Controller`` (``/controller/**``) and ``Joints`` (``/joints/**``); 1-D runs show only
``Force`` above ``Controller``.

Cost: time series are sent with ``rr.send_columns`` (one call per entity per flushed chunk,
never one per sample). ``update`` buffers: it sends when ``flush_rows`` rows are pending,
or, in the live modes, when ``live_period`` seconds of wall time have passed since the last
send (the viewer then lags the run by at most that); ``finish`` sends the rest.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import time
import uuid
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, Literal

import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from avic.core.errors import AssetError, ConfigError, OutputError
from avic.core.trace import Trace
from avic.envs.observer import RunInfo
from avic.robot_assets.names import JOINTS
from numpy.typing import NDArray

Array = NDArray[np.float64]

APPLICATION_ID = "avic-sim"
TIMELINE = "sim_time"
DEFAULT_URL = "rerun+http://127.0.0.1:9876/proxy"
URL_SCHEMES = ("rerun://", "rerun+http://", "rerun+https://")

#: Height fields are subsampled to at most this many samples per axis for display.
HFIELD_MAX = 400
#: Intermediate (growing) path strips have at most this many points.
PATH_MAX_POINTS = 1000
#: Half extent [m] used for an infinite MuJoCo plane (size 0).
PLANE_DEFAULT_HALF = 1.0
#: How long ``finish`` waits for a live viewer to take the data [s].
FLUSH_TIMEOUT = 10.0
#: Visible geom groups (MuJoCo's default ``mjvOption.geomgroup``).
VISIBLE_GROUPS = (0, 1, 2)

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
# modes


@dataclass(frozen=True)
class RecorderMode:
    """Where a recording goes.

    Attributes:
        kind: ``"spawn"``, ``"connect"`` or ``"save"``.
        url: the gRPC URL (``connect``), else ``None``.
        path: the ``.rrd`` file (``save``), else ``None``.
    """

    kind: Literal["spawn", "connect", "save"]
    url: str | None = None
    path: Path | None = None

    @property
    def live(self) -> bool:
        """Whether a viewer watches while the run goes on."""
        return self.kind != "save"


def parse_mode(mode: str | RecorderMode) -> RecorderMode:
    """Parse the CLI form ``spawn``, ``connect``, ``connect=ADDR`` or ``save=FILE``.

    Raises:
        ConfigError: an unknown mode or a malformed address.
        OutputError: ``FILE`` is a folder, its folder does not exist or is not writable, or
            it does not end in ``.rrd``.
    """
    if isinstance(mode, RecorderMode):
        return mode
    if not isinstance(mode, str):
        raise ConfigError(f"expected a string, got {type(mode).__name__}", field="rerun")
    kind, sep, arg = mode.strip().partition("=")
    kind = kind.strip().lower()
    arg = arg.strip()
    if kind == "spawn" and not sep:
        return RecorderMode("spawn")
    if kind == "connect":
        return RecorderMode("connect", url=_parse_url(arg) if sep else DEFAULT_URL)
    if kind == "save":
        if not arg:
            raise OutputError("rerun save=FILE: no file given")
        return RecorderMode("save", path=check_save_path(arg))
    raise ConfigError(
        f"unknown mode {mode!r}; use spawn, connect, connect=ADDR or save=FILE.rrd",
        field="rerun",
    )


def _parse_url(addr: str) -> str:
    if not addr:
        raise ConfigError("connect=ADDR: empty address", field="rerun")
    if "://" not in addr:
        host, _, port = addr.rpartition(":")
        if not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise ConfigError(
                f"connect={addr}: expected HOST:PORT or a URL like {DEFAULT_URL}", field="rerun"
            )
        return f"rerun+http://{host}:{port}/proxy"
    if not addr.startswith(URL_SCHEMES):
        raise ConfigError(
            f"connect={addr}: the scheme must be one of {', '.join(URL_SCHEMES)}", field="rerun"
        )
    rest = addr.split("://", 1)[1]
    if "/" not in rest:
        return addr.rstrip("/") + "/proxy"
    if not rest.endswith("/proxy"):
        raise ConfigError(f"connect={addr}: the path must be /proxy", field="rerun")
    return addr


def check_save_path(path: str | os.PathLike[str]) -> Path:
    """Check that ``path`` can take an ``.rrd`` file; return it as a ``Path``.

    Raises:
        OutputError: it is a folder, does not end in ``.rrd``, or its folder is missing,
            not a folder or not writable.
    """
    p = Path(path).expanduser()
    if p.is_dir():
        raise OutputError(f"rerun save={path}: is a folder")
    if p.suffix != ".rrd":
        raise OutputError(f"rerun save={path}: the file must end in .rrd")
    parent = p.parent
    if not parent.exists():
        raise OutputError(f"rerun save={path}: folder {str(parent)!r} does not exist")
    if not parent.is_dir():
        raise OutputError(f"rerun save={path}: {str(parent)!r} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"rerun save={path}: folder {str(parent)!r} is not writable")
    return p


# ----------------------------------------------------------------------------------------
# blueprint


def default_blueprint(level: str, *, world: bool | None = None) -> rrb.Blueprint:
    """The default layout: see the module docstring.

    Args:
        level: ``"1d"`` or ``"arm"``.
        world: whether there is a ``/world`` to show (default: ``level == "arm"``).
    """
    if world is None:
        world = level == "arm"
    force = rrb.TimeSeriesView(name="Force", origin="/", contents=["+ /force/**", "+ /contact"])
    controller = rrb.TimeSeriesView(name="Controller", origin="/controller")
    if level != "arm":
        return rrb.Blueprint(rrb.Vertical(force, controller), collapse_panels=False)
    joints = rrb.TimeSeriesView(name="Joints", origin="/joints")
    column = rrb.Vertical(force, rrb.Tabs(controller, joints), row_shares=[1, 1])
    if not world:
        return rrb.Blueprint(column, collapse_panels=False)
    scene = rrb.Spatial3DView(name="Arm", origin="/world")
    return rrb.Blueprint(rrb.Horizontal(scene, column, column_shares=[3, 2]), collapse_panels=False)


# ----------------------------------------------------------------------------------------
# geometry


@dataclass(frozen=True)
class GeomMesh:
    """A triangle mesh of one geom, in the coordinates of its body.

    Attributes:
        entity: ``/world/<body>/<geom>``.
        body: body id.
        vertices: (v, 3) positions [m]; normals: (v, 3) unit vertex normals.
        triangles: (t, 3) vertex indices (counter-clockwise seen from outside).
        rgba: (4,) colour, 0..255.
        double_sided: render both faces (planes, height fields).
    """

    entity: str
    body: int
    vertices: NDArray[np.float32]
    normals: NDArray[np.float32]
    triangles: NDArray[np.uint32]
    rgba: NDArray[np.uint8]
    double_sided: bool = False


def _quat_mat(q: Array) -> Array:
    """Rotation matrix of a MuJoCo quaternion (w, x, y, z)."""
    res = np.empty(9)
    mujoco.mju_quat2Mat(res, np.asarray(q, dtype=np.float64))
    return res.reshape(3, 3)


def _vertex_normals(v: Array, f: NDArray[np.integer[Any]]) -> Array:
    """Area-weighted vertex normals (zero-area triangles contribute nothing)."""
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    n = np.zeros_like(v)
    for k in range(3):
        np.add.at(n, f[:, k], fn)
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, norm, out=np.zeros_like(n), where=norm > 0)


def _lathe(profile: Array, nseg: int = 24) -> tuple[Array, NDArray[np.int64]]:
    """Surface of revolution about z of ``profile`` (m, 2) = (radius, z), bottom to top."""
    m = profile.shape[0]
    phi = 2.0 * np.pi * np.arange(nseg) / nseg
    rho, z = profile[:, 0:1], profile[:, 1:2]
    v = np.stack(
        (rho * np.cos(phi), rho * np.sin(phi), np.broadcast_to(z, (m, nseg))), axis=-1
    ).reshape(-1, 3)
    j, k = np.meshgrid(np.arange(m - 1), np.arange(nseg), indexing="ij")
    a = j * nseg + k
    b = j * nseg + (k + 1) % nseg
    c = a + nseg
    d = b + nseg
    f = np.concatenate(
        (np.stack((a, b, d), -1).reshape(-1, 3), np.stack((a, d, c), -1).reshape(-1, 3))
    )
    return v, f


def _sphere_profile(r: float, nlat: int = 12, z_lo: float = 0.0, z_hi: float = 0.0) -> Array:
    """Profile of a sphere of radius ``r`` whose lower / upper halves are shifted by
    ``z_lo`` / ``z_hi`` (a capsule when they differ)."""
    th = np.linspace(0.0, np.pi, 2 * nlat + 1)
    lower, upper = th[: nlat + 1], th[nlat:]
    lo = np.stack((r * np.sin(lower), -r * np.cos(lower) + z_lo), -1)
    hi = np.stack((r * np.sin(upper), -r * np.cos(upper) + z_hi), -1)
    return np.concatenate((lo, hi))


def primitive_mesh(kind: int, size: Array) -> tuple[Array, NDArray[np.int64], bool]:
    """Triangle mesh of a MuJoCo primitive in its geom frame: ``(vertices, triangles,
    double_sided)``; ``size`` is MuJoCo's ``geom_size`` [m].

    Raises:
        ValueError: ``kind`` is not a primitive (mesh, height field, SDF).
    """
    G = mujoco.mjtGeom
    if kind == G.mjGEOM_SPHERE:
        v, f = _lathe(_sphere_profile(size[0]))
    elif kind == G.mjGEOM_ELLIPSOID:
        v, f = _lathe(_sphere_profile(1.0))
        v = v * size[:3]
    elif kind == G.mjGEOM_CAPSULE:
        v, f = _lathe(_sphere_profile(size[0], z_lo=-size[1], z_hi=size[1]))
    elif kind == G.mjGEOM_CYLINDER:
        r, h = size[0], size[1]
        prof = np.array([[0, -h], [r, -h], [r, -h], [r, h], [r, h], [0, h]], dtype=np.float64)
        v, f = _lathe(prof, nseg=32)
    elif kind == G.mjGEOM_BOX:
        v, f = _box(np.asarray(size[:3], dtype=np.float64))
    elif kind == G.mjGEOM_PLANE:
        hx = size[0] if size[0] > 0 else PLANE_DEFAULT_HALF
        hy = size[1] if size[1] > 0 else PLANE_DEFAULT_HALF
        v = np.array([[-hx, -hy, 0], [hx, -hy, 0], [hx, hy, 0], [-hx, hy, 0]], dtype=np.float64)
        return v, np.array([[0, 1, 2], [0, 2, 3]]), True
    else:
        raise ValueError(f"geom type {kind} is not a primitive")
    return v, f, False


def _box(h: Array) -> tuple[Array, NDArray[np.int64]]:
    """A box of half sizes ``h``: 4 vertices per face, so that normals stay flat."""
    corners = np.array(
        [[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1],
         [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]], dtype=np.float64
    )  # fmt: skip
    faces = np.array(
        [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [2, 3, 7, 6], [1, 2, 6, 5], [3, 0, 4, 7]]
    )  # counter-clockwise seen from outside: -z, +z, -y, +y, +x, -x
    v = (corners * h)[faces.ravel()]
    base = 4 * np.arange(6)[:, None]
    f = np.concatenate((base + np.array([0, 1, 2]), base + np.array([0, 2, 3])))
    return v, f


def hfield_mesh(
    model: mujoco.MjModel, hid: int, max_samples: int = HFIELD_MAX
) -> tuple[Array, NDArray[np.int64]]:
    """Top surface of height field ``hid`` in its geom frame, subsampled to at most
    ``max_samples`` per axis (the last row and column are always kept) [m]."""
    nrow, ncol = int(model.hfield_nrow[hid]), int(model.hfield_ncol[hid])
    sx, sy, sz, _ = model.hfield_size[hid]
    adr = int(model.hfield_adr[hid])
    data = model.hfield_data[adr : adr + nrow * ncol].reshape(nrow, ncol)
    rows = _subsample(nrow, max_samples)
    cols = _subsample(ncol, max_samples)
    z = data[np.ix_(rows, cols)] * sz
    x = -sx + 2.0 * sx * cols / max(ncol - 1, 1)
    y = -sy + 2.0 * sy * rows / max(nrow - 1, 1)
    X, Y = np.meshgrid(x, y)  # row r of the data is at y = -sy + 2 sy r / (nrow - 1)
    v = np.stack((X, Y, z), -1).reshape(-1, 3)
    nr, nc = len(rows), len(cols)
    r, c = np.meshgrid(np.arange(nr - 1), np.arange(nc - 1), indexing="ij")
    a = r * nc + c
    f = np.concatenate(
        (np.stack((a, a + 1, a + nc + 1), -1).reshape(-1, 3),
         np.stack((a, a + nc + 1, a + nc), -1).reshape(-1, 3))
    )  # fmt: skip
    return v, f


def _subsample(n: int, m: int) -> NDArray[np.int64]:
    step = max(1, math.ceil((n - 1) / max(m - 1, 1)))
    idx = np.arange(0, n, step)
    return idx if idx[-1] == n - 1 else np.append(idx, n - 1)


def _mesh_geom(model: mujoco.MjModel, mid: int) -> tuple[Array, Array, NDArray[np.int64]]:
    """Mesh ``mid`` in its geom frame with MuJoCo's normals, one vertex per face corner."""
    vadr, fadr, fnum = model.mesh_vertadr[mid], model.mesh_faceadr[mid], model.mesh_facenum[mid]
    faces = model.mesh_face[fadr : fadr + fnum]
    v = model.mesh_vert[vadr + faces].reshape(-1, 3).astype(np.float64)
    if model.mesh_normalnum[mid] > 0:
        nadr = model.mesh_normaladr[mid]
        n = model.mesh_normal[nadr + model.mesh_facenormal[fadr : fadr + fnum]].reshape(-1, 3)
        n = n.astype(np.float64)
    else:
        n = None
    f = np.arange(3 * fnum, dtype=np.int64).reshape(-1, 3)
    if n is None:
        n = _vertex_normals(v, f)
    return v, n, f


def _geom_rgba(model: mujoco.MjModel, g: int) -> NDArray[np.uint8]:
    mat = model.geom_matid[g]
    rgba = model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[g]
    return np.clip(np.round(np.asarray(rgba) * 255.0), 0, 255).astype(np.uint8)


def _name(model: mujoco.MjModel, obj: mujoco.mjtObj, i: int, prefix: str) -> str:
    name = mujoco.mj_id2name(model, obj, i)
    return rr.escape_entity_path_part(name if name else f"{prefix}{i}")


def body_entity(model: mujoco.MjModel, body: int) -> str:
    """Entity path ``/world/<body name>`` of a body."""
    return f"/world/{_name(model, mujoco.mjtObj.mjOBJ_BODY, body, 'body')}"


def visible_geoms(model: mujoco.MjModel) -> list[int]:
    """Ids of the geoms a MuJoCo viewer shows by default: group 0-2, alpha > 0, no SDF."""
    out = []
    for g in range(model.ngeom):
        if int(model.geom_group[g]) not in VISIBLE_GROUPS:
            continue
        if _geom_rgba(model, g)[3] == 0:
            continue
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_SDF:
            continue
        out.append(g)
    return out


def world_meshes(model: mujoco.MjModel, *, hfield_max: int = HFIELD_MAX) -> list[GeomMesh]:
    """Triangle meshes of every visible geom (see :func:`visible_geoms`), body-local."""
    G = mujoco.mjtGeom
    out: list[GeomMesh] = []
    for g in visible_geoms(model):
        kind = int(model.geom_type[g])
        double = False
        if kind == G.mjGEOM_MESH:
            v, n, f = _mesh_geom(model, int(model.geom_dataid[g]))
        elif kind == G.mjGEOM_HFIELD:
            v, f = hfield_mesh(model, int(model.geom_dataid[g]), hfield_max)
            n = _vertex_normals(v, f)
            double = True
        else:
            v, f, double = primitive_mesh(kind, model.geom_size[g])
            n = _vertex_normals(v, f)
        R = _quat_mat(model.geom_quat[g])
        v = v @ R.T + model.geom_pos[g]
        n = n @ R.T
        body = int(model.geom_bodyid[g])
        entity = f"{body_entity(model, body)}/{_name(model, mujoco.mjtObj.mjOBJ_GEOM, g, 'geom')}"
        out.append(
            GeomMesh(
                entity=entity,
                body=body,
                vertices=v.astype(np.float32),
                normals=n.astype(np.float32),
                triangles=f.astype(np.uint32),
                rgba=_geom_rgba(model, g),
                double_sided=double,
            )
        )
    return out


class ArmKinematics:
    """World poses of the model's bodies for joint positions of the 7 arm joints.

    Args:
        model: the compiled scene; must have the joints :data:`avic.robot_assets.names.JOINTS`.

    Raises:
        AssetError: a joint is missing or is not a hinge or slide joint.
    """

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        adr, driven_joints = [], []
        for name in JOINTS:
            j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
            if j < 0:
                raise AssetError(f"the model has no joint {name!r}")
            if int(model.jnt_type[j]) not in (
                int(mujoco.mjtJoint.mjJNT_HINGE),
                int(mujoco.mjtJoint.mjJNT_SLIDE),
            ):
                raise AssetError(f"joint {name!r} is not a 1-DoF joint")
            adr.append(int(model.jnt_qposadr[j]))
            driven_joints.append(j)
        self.qpos_adr = np.asarray(adr, dtype=np.int64)
        driven = np.zeros(model.nbody, dtype=bool)
        driven[model.jnt_bodyid[driven_joints]] = True
        for b in range(1, model.nbody):  # parents come before children in MuJoCo
            driven[b] |= driven[model.body_parentid[b]]
        #: Ids of the bodies that move with the arm joints.
        self.moving = np.flatnonzero(driven)
        #: Ids of the other bodies (the world body excluded).
        self.static = np.flatnonzero(~driven)[1:]
        self.data.qpos[:] = model.qpos0
        mujoco.mj_kinematics(model, self.data)
        #: Poses at ``qpos0``: (nbody, 3) positions [m], (nbody, 4) quaternions (w, x, y, z).
        self.xpos0 = self.data.xpos.copy()
        self.xquat0 = self.data.xquat.copy()

    def poses(self, q: Array) -> tuple[Array, Array]:
        """Positions (f, b, 3) [m] and quaternions (f, b, 4) **(x, y, z, w)** of the moving
        bodies for joint positions ``q`` (f, 7) [rad]."""
        m, d = self.model, self.data
        q = np.asarray(q, dtype=np.float64)
        pos = np.empty((q.shape[0], self.moving.size, 3))
        quat = np.empty((q.shape[0], self.moving.size, 4))
        d.qpos[:] = m.qpos0
        for i in range(q.shape[0]):
            d.qpos[self.qpos_adr] = q[i]
            mujoco.mj_kinematics(m, d)
            pos[i] = d.xpos[self.moving]
            quat[i] = d.xquat[self.moving]
        return pos, quat[..., [1, 2, 3, 0]]


# ----------------------------------------------------------------------------------------
# the recorder


def _f64(a: Any) -> Array:
    return np.asarray(a, dtype=np.float64)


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
        self._kin: ArmKinematics | None = None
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
        self._kin = ArmKinematics(info.model) if info.model is not None else None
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
                out.append((path, lambda a, b, arr=arr: _f64(arr[a:b])))
            elif key == "e_hat_mm":
                out.append((path, lambda a, b: _f64(trace.e_hat[a:b]) * 1e3))
            else:
                arr = getattr(trace, key)
                out.append((path, lambda a, b, arr=arr: _f64(arr[a:b])))
        if trace.q is not None:
            q = trace.q
            for i in range(q.shape[1]):
                out.append((f"/joints/q{i}", lambda a, b, i=i: _f64(q[a:b, i])))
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
    level = "arm" if trace.q is not None else "1d"
    info = RunInfo(
        name=name, level=level, model=model, scenario=dict(scenario or {}), dt_record=dt_record
    )
    with RerunRecorder(mode, **options) as recorder:
        recorder.start(info)
        recorder.update(trace, 0, len(trace))
        recorder.finish(trace)
        return recorder.path
