"""The wiping task in 3D: where the tool should go and went, where it touches, how hard it
pushes, what it has wiped so far, and a camera that frames it.

* Paths are drawn :data:`PATH_LIFT` above the recorded points along the surface normal: the
  tool tip sits ~2 mm *inside* the surface (the contact's compliance), so unlifted lines lie
  under the surface mesh.
* The force is drawn as a gauge beside the tool (the tool's sphere would hide an arrow at
  the contact point): an arrow from the surface :data:`GAUGE_GAP` outside the sphere, along
  the normal (to the right of the tool as the camera sees it), :data:`FORCE_SCALE` long per
  newton, a tick at the desired force, and the
  tangential force from the same foot. A dot marks the contact point, joined to the foot.
* The coverage map: a grid patch draped on the surface over the planned path; each vertex
  accumulates, while it lies in the tool's footprint (half the tool radius, as the cleaning
  metrics of :mod:`avic.coverage`) and the tool is in contact, the time, the true normal
  force and the desired force; it is coloured by the ratio of the two (blue below, green at,
  red above the desired force, ±:data:`COVERAGE_RANGE`) and drawn once touched.

Pure numpy and MuJoCo (ray casts on the model at rest); no Rerun here.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np
from avic.coverage import BAND
from avic.robot_assets.names import GEOM_TOOL
from numpy.typing import NDArray

Array = NDArray[np.float64]

#: Paths and the contact dot are drawn this far above the recorded points, along n [m].
PATH_LIFT = 0.005
#: Length of the force arrows per newton [m/N]: 60 mm at 20 N, above the 40 mm tool sphere.
FORCE_SCALE = 3e-3
#: The gauge's foot is this far outside the tool sphere [m].
GAUGE_GAP = 0.008
#: Grid spacing of the coverage patch [m].
COVERAGE_STEP = 0.002
#: The patch extends this far beyond the planned path and the tool [m].
COVERAGE_MARGIN = 0.01
#: The patch floats this far above the surface (no z-fighting with its mesh) [m].
COVERAGE_LIFT = 0.0008
#: Colour range of the coverage map: received / desired force in 1 ± this (twice the
#: cleaning metrics' tolerance band, :data:`avic.coverage.BAND`: the band is the greenish
#: middle half of the scale).
COVERAGE_RANGE = 2.0 * BAND
#: Tool radius when the model has no tool sphere [m].
DEFAULT_TOOL_RADIUS = 0.02
#: Camera: the direction from the wiped area to the eye: from the side of the arm's reach
#: (the arm enters from the left of the image, not in front of the path) and above.
EYE_DIRECTION = np.array([0.35, -1.0, 0.75])
#: Camera distance per half extent of the area (with a 50° field of view: ~2/3 of the view).
EYE_DISTANCE = 1.8


def tool_radius(model: mujoco.MjModel | None) -> float:
    """Radius of the tool sphere [m] (geom :data:`GEOM_TOOL`), else the default."""
    if model is not None:
        g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, GEOM_TOOL)
        if g >= 0:
            return float(model.geom_size[g][0])
    return DEFAULT_TOOL_RADIUS


def unit_rows(v: Array) -> Array:
    """Rows of ``v`` (k, 3) scaled to unit length (zero rows stay zero)."""
    n = np.linalg.norm(v, axis=1, keepdims=True)
    return np.divide(v, n, out=np.zeros_like(v), where=n > 0)


# ----------------------------------------------------------------------------------------
# the surface under a point


class SurfaceProbe:
    """Heights of the scene's static geometry (the surface) below points, by ray casts on
    the model at rest (``qpos0``), ignoring the geoms of the bodies in ``moving``."""

    def __init__(self, model: mujoco.MjModel, moving: NDArray[np.integer[Any]]) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, self.data)
        self._skip = np.zeros(model.nbody, dtype=bool)
        self._skip[np.asarray(moving, dtype=np.int64)] = True

    def heights(self, xy: Array, z_top: float = 3.0) -> Array:
        """z (k,) [m] of the first static geom below each point ``xy`` (k, 2) casting from
        ``z_top`` down; NaN where there is none."""
        m, d = self.model, self.data
        gid = np.zeros(1, dtype=np.int32)
        down = np.array([0.0, 0.0, -1.0])
        out = np.full(len(xy), np.nan)
        for i, (x, y) in enumerate(np.asarray(xy, dtype=np.float64)):
            z = z_top
            for _ in range(8):  # step past arm geoms hit on the way down
                dist = mujoco.mj_ray(m, d, np.array([x, y, z]), down, None, 1, -1, gid)
                if dist < 0:
                    break
                z -= dist
                if not self._skip[m.geom_bodyid[gid[0]]]:
                    out[i] = z
                    break
                z -= 1e-6
        return out


#: Samples of the planned path over the run's duration.
PLAN_SAMPLES = 400


def planned_xy(scenario: Mapping[str, Any], n: int = PLAN_SAMPLES) -> Array | None:
    """The planned wiping path in the world's xy [m] from the scenario's ``path`` and
    ``arm.surface_center``: ``n`` samples over the run's duration (the part the run
    reaches), then the path's vertices; ``None`` if they cannot be read."""
    try:
        from avic.core.config import from_dict
        from avic.geometry.path import PathConfig

        path = from_dict(PathConfig, dict(scenario["path"]))
        center = np.asarray(scenario["arm"]["surface_center"], dtype=np.float64)[:2]
        duration = float(scenario["duration"])
        t = np.linspace(0.0, duration, n)
        xy = np.asarray(path.xy(t), dtype=np.float64) + center
        vtx = np.asarray(path.vertices(), dtype=np.float64) + center
        return np.concatenate((xy, vtx)) if xy.size else vtx
    except Exception:  # a newer path kind or a scenario without a path: no plan drawn
        return None


# ----------------------------------------------------------------------------------------
# camera


@dataclass(frozen=True)
class Camera:
    """Eye position and look target [m] (world frame, z up)."""

    eye: Array
    target: Array


def side_direction(camera: Camera) -> Array:
    """A horizontal unit vector across the line of sight, pointing right in the image (the
    force gauge stands there, beside the tool, not in front of it)."""
    d = camera.eye - camera.target
    side = np.cross(np.array([0.0, 0.0, 1.0]), d)
    n = float(np.linalg.norm(side))
    return side / n if n > 0 else np.array([1.0, 0.0, 0.0])


def frame_area(points: Array, radius: float, fov_y: float = math.radians(50.0)) -> Camera:
    """A camera that shows the points (k, 3) [m] with ``radius`` [m] of margin, looking
    from :data:`EYE_DIRECTION`."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    target = 0.5 * (lo + hi)
    half = 0.5 * float(np.linalg.norm(hi[:2] - lo[:2])) + radius
    dist = max(0.25, EYE_DISTANCE * half / math.tan(0.5 * fov_y))
    d = EYE_DIRECTION / np.linalg.norm(EYE_DIRECTION)
    return Camera(eye=target + dist * d, target=target)


# ----------------------------------------------------------------------------------------
# the force gauge


@dataclass(frozen=True)
class Gauge:
    """Rows of the force gauge, all (k, 3) [m] world frame.

    Attributes:
        contact: the contact dot (the tool tip lifted by :data:`PATH_LIFT`).
        foot: the arrows' common start, beside the tool on the surface.
        normal: the normal force arrow, ``f_true · n · scale``.
        desired: the desired-force tick's centre, ``foot + f_d · n · scale``.
        tick: half the tick, along the surface.
        tangential: the tangential force arrow (zeros without a force vector).
    """

    contact: Array
    foot: Array
    normal: Array
    desired: Array
    tick: Array
    tangential: Array


def gauge(
    p_tool: Array,
    n: Array,
    f_true: Array,
    f_desired: Array,
    penetration: Array,
    radius: float,
    toward: Array,
    f_vec: Array | None = None,
    scale: float = FORCE_SCALE,
) -> Gauge:
    """The force gauge for tool tips ``p_tool`` (k, 3) [m], normals ``n`` (k, 3), true and
    desired normal forces (k,) [N], tip penetrations (k,) [m] (positive into the surface),
    the tool radius [m], the unit direction ``toward`` (3,) the foot is placed in (projected
    on the surface; :func:`side_direction`), and optionally the contact force vectors (k, 3) [N] on the tool or on
    the sensor (the sign is chosen so the normal part points out of the surface)."""
    n = unit_rows(np.asarray(n, dtype=np.float64))
    surf = p_tool + np.clip(penetration, 0.0, None)[:, None] * n  # the surface under the tip
    u = toward[None, :] - (n @ toward)[:, None] * n
    u = unit_rows(u)
    foot = surf + (radius + GAUGE_GAP) * u + 0.5 * PATH_LIFT * n
    normal = np.clip(f_true, 0.0, None)[:, None] * n * scale
    desired = foot + np.asarray(f_desired, dtype=np.float64)[:, None] * n * scale
    tick = 0.3 * radius * u
    tang = np.zeros_like(n)
    if f_vec is not None:
        f = np.asarray(f_vec, dtype=np.float64)
        fn = np.einsum("ij,ij->i", f, n)
        f = np.where((fn < 0)[:, None], -f, f)  # the force on the tool, outward
        fn = np.abs(fn)
        tang = (f - fn[:, None] * n) * scale
    return Gauge(contact=p_tool + PATH_LIFT * n, foot=foot, normal=normal, desired=desired,
                 tick=tick, tangential=tang)  # fmt: skip


# ----------------------------------------------------------------------------------------
# coverage


def footprint_radius(radius: float) -> float:
    """The wiping footprint [m]: half the tool's radius, the footprint of the cleaning metrics
    (:mod:`avic.coverage`, ``avic.runner.footprint_radius``)."""
    return 0.5 * radius


@dataclass
class CoverageGrid:
    """The coverage patch: a regular grid in the world's xy over the wiped area, draped on
    the surface, accumulating per vertex the time under the tool [s], the true normal force
    and the desired force integrated over that time [N s].

    Attributes:
        x0, y0: the first vertex [m]; step: spacing [m]; nx, ny: vertices per axis.
        vertices: (ny * nx, 3) [m], row-major in y; ``valid``: (ny * nx,) a surface below.
    """

    x0: float
    y0: float
    step: float
    nx: int
    ny: int
    vertices: Array
    valid: NDArray[np.bool_]
    dwell: Array = field(init=False)
    force: Array = field(init=False)
    desired: Array = field(init=False)

    def __post_init__(self) -> None:
        k = self.nx * self.ny
        self.dwell = np.zeros(k)
        self.force = np.zeros(k)
        self.desired = np.zeros(k)

    @classmethod
    def over(
        cls, probe: SurfaceProbe, xy: Array, margin: float, step: float = COVERAGE_STEP
    ) -> CoverageGrid:
        """A grid covering the points ``xy`` (k, 2) plus ``margin`` [m] (at most 400 vertices
        per axis: the step grows for large areas)."""
        lo = xy.min(axis=0) - margin
        hi = xy.max(axis=0) + margin
        step = max(step, float(np.max(hi - lo)) / 399.0)
        nx = math.ceil((hi[0] - lo[0]) / step) + 1
        ny = math.ceil((hi[1] - lo[1]) / step) + 1
        X, Y = np.meshgrid(lo[0] + step * np.arange(nx), lo[1] + step * np.arange(ny))
        pts = np.column_stack((X.ravel(), Y.ravel()))
        z = probe.heights(pts)
        valid = np.isfinite(z)
        v = np.column_stack((pts, np.where(valid, z, 0.0) + COVERAGE_LIFT))
        return cls(x0=float(lo[0]), y0=float(lo[1]), step=step, nx=nx, ny=ny, vertices=v,
                   valid=valid)  # fmt: skip

    def add(self, c_xy: Array, r: Array, f: Array, f_d: Array, dt: Array) -> None:
        """Accumulate rows: footprint centres ``c_xy`` (k, 2) [m], radii ``r`` (k,) [m],
        true and desired normal forces (k,) [N], weights ``dt`` (k,) [s]."""
        s = self.step
        for (cx, cy), ri, fi, fdi, w in zip(c_xy, r, f, f_d, dt, strict=True):
            if not (math.isfinite(cx) and math.isfinite(cy) and math.isfinite(fi)):
                continue
            i0 = max(0, math.floor((cx - ri - self.x0) / s))
            i1 = min(self.nx - 1, math.ceil((cx + ri - self.x0) / s))
            j0 = max(0, math.floor((cy - ri - self.y0) / s))
            j1 = min(self.ny - 1, math.ceil((cy + ri - self.y0) / s))
            if i1 < i0 or j1 < j0:
                continue
            ii, jj = np.meshgrid(np.arange(i0, i1 + 1), np.arange(j0, j1 + 1))
            dx = self.x0 + s * ii - cx
            dy = self.y0 + s * jj - cy
            inside = dx * dx + dy * dy <= ri * ri
            idx = (jj * self.nx + ii)[inside]
            self.dwell[idx] += w
            self.force[idx] += fi * w
            self.desired[idx] += fdi * w

    def ratio(self) -> Array:
        """Received / desired force per vertex (NaN where never touched)."""
        out = np.full(self.dwell.size, np.nan)
        ok = (self.dwell > 0) & (self.desired > 0)
        out[ok] = self.force[ok] / self.desired[ok]
        return out

    def triangles(self) -> NDArray[np.uint32]:
        """Triangles (t, 3) whose three vertices have been touched (and have a surface)."""
        touched = (self.dwell > 0) & self.valid
        nx = self.nx
        r, c = np.meshgrid(np.arange(self.ny - 1), np.arange(nx - 1), indexing="ij")
        a = (r * nx + c).ravel()
        quads = np.stack((a, a + 1, a + nx + 1, a + nx), axis=1)
        t1 = quads[:, [0, 1, 2]]
        t2 = quads[:, [0, 2, 3]]
        tri = np.concatenate((t1, t2))
        keep = touched[tri].all(axis=1)
        return tri[keep].astype(np.uint32)

    def mesh(self) -> tuple[NDArray[np.float32], NDArray[np.uint32], NDArray[np.uint8]]:
        """The touched part: vertices (v, 3) [m], triangles (t, 3) into them, RGBA (v, 4)."""
        tri = self.triangles()
        used, inverse = np.unique(tri.ravel(), return_inverse=True)
        return (
            self.vertices[used].astype(np.float32),
            inverse.reshape(-1, 3).astype(np.uint32),
            self.colors()[used],
        )

    def colors(self) -> NDArray[np.uint8]:
        """RGBA (k, 4) per vertex from :func:`ratio_colors`."""
        return ratio_colors(self.ratio())


def ratio_colors(ratio: Array, span: float = COVERAGE_RANGE) -> NDArray[np.uint8]:
    """Blue (ratio ≤ 1 − span) through green (1) to red (≥ 1 + span); grey for NaN."""
    blue = np.array([40.0, 90.0, 230.0])
    green = np.array([40.0, 190.0, 70.0])
    red = np.array([225.0, 40.0, 40.0])
    s = np.clip((np.nan_to_num(ratio, nan=1.0) - 1.0) / span, -1.0, 1.0)[:, None]
    rgb = np.where(s < 0, green + (green - blue) * s, green + (red - green) * s)
    rgb = np.where(np.isnan(ratio)[:, None], 160.0, rgb)
    out = np.empty((len(ratio), 4), dtype=np.uint8)
    out[:, :3] = np.clip(np.round(rgb), 0, 255)
    out[:, 3] = 255
    return out
