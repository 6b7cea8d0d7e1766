"""Triangle meshes of a MuJoCo model's visible geoms, for the viewer (primitives,
meshes and height fields).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
import rerun as rr
from numpy.typing import NDArray

Array = NDArray[np.float64]
#: Height fields are subsampled to at most this many samples per axis for display.
HFIELD_MAX = 400
#: Half extent [m] used for an infinite MuJoCo plane (size 0).
PLANE_DEFAULT_HALF = 1.0
#: Visible geom groups (MuJoCo's default ``mjvOption.geomgroup``).
VISIBLE_GROUPS = (0, 1, 2)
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
