"""Wiping paths in the surface's xy plane, and the 1-D profile a path sees on a surface.

A path is a polyline traversed from ``wipe_start`` on (before that the tool stays at the
start point: the approach). ``line`` is one pass of ``length`` along ``heading``; ``raster``
is a zigzag of passes of ``length``, ``pitch`` apart, covering ``width`` across; ``hold``
stays at the start.

Time law (``time_law``):

* ``smooth`` (default): every segment of the polyline (a line's one pass, each pass and
  each cross move of a raster) starts and ends at rest. The speed rises from 0 to the
  cruise ``speed`` v along a cubic smoothstep, v(τ) = v (3τ² − 2τ³), τ = t/T over the ramp
  time T = max(1.5 v / accel, sqrt(6 v / jerk)), cruises, and falls back the same way: the
  acceleration is continuous, at most ``accel`` (1.5 v/T), the jerk at most ``jerk``
  (6 v/T²). A segment shorter than v T is run with the lower peak speed L/T. A segment of
  length L takes L/v + T.
* ``constant``: the speed jumps to v at ``wipe_start`` and to 0 at the end of the path
  (the paper's 1-D profiles, which are functions of time from t = 0 at a constant rate: the
  paper scenarios use it, so their 1-D profiles and tables are unchanged).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, Literal

import numpy as np
from avic.core.config import Config, param
from avic.core.errors import ConfigError
from avic.geometry.surfaces import SurfaceKind, make_surface


@dataclass(frozen=True, kw_only=True)
class PathConfig(Config):
    """Where the tool wipes, relative to the surface centre."""

    kind: Literal["line", "raster", "hold"] = param(
        "line", choices=("line", "raster", "hold"), doc="path shape"
    )
    speed: float = param(0.05, lo=0.0, hi=1.0, unit="m/s", doc="wiping (cruise) speed")
    length: float = param(0.2, lo=0.0, hi=5.0, unit="m", doc="length of a pass")
    width: float = param(0.08, lo=0.0, hi=5.0, unit="m", doc="raster: extent across the passes")
    pitch: float = param(0.02, lo=0.001, hi=5.0, unit="m", doc="raster: spacing of the passes")
    heading: float = param(0.0, lo=-360.0, hi=360.0, unit="deg", doc="azimuth of the first pass")
    start: tuple[float, float] = param(
        (-0.1, 0.0), lo=-5.0, hi=5.0, unit="m", doc="start point, xy from the surface centre"
    )
    wipe_start: float = param(0.5, lo=0.0, hi=600.0, unit="s", doc="time the tool starts moving")
    time_law: Literal["smooth", "constant"] = param(
        "smooth",
        choices=("smooth", "constant"),
        doc="smooth: every segment starts and ends at rest (smoothstep speed ramps bounded by "
        "accel and jerk; raster corners too); constant: the speed jumps (the paper's 1-D "
        "profiles)",
    )
    accel: float = param(
        0.25, lo=0.001, hi=100.0, unit="m/s²", doc="smooth time law: peak acceleration"
    )
    jerk: float = param(2.5, lo=0.001, hi=1e4, unit="m/s³", doc="smooth time law: peak jerk")

    def check(self) -> None:
        if self.kind == "raster" and self.width < self.pitch and self.width > 0.0:
            raise ConfigError(
                f"raster width {self.width:g} m is less than one pitch ({self.pitch:g} m)",
                field="width",
            )

    def vertices(self) -> np.ndarray:
        """Polyline vertices (m, 2) [m] relative to the surface centre."""
        h = math.radians(self.heading)
        u = np.array([math.cos(h), math.sin(h)])  # along the passes
        v = np.array([-u[1], u[0]])  # across, to the left
        p0 = np.asarray(self.start, dtype=float)
        if self.kind == "hold" or self.length == 0.0:
            return p0[None, :]
        if self.kind == "line":
            return np.stack([p0, p0 + self.length * u])
        n_pass = math.floor(self.width / self.pitch + 1e-9) + 1
        pts = []
        for i in range(n_pass):
            a = p0 + i * self.pitch * v
            b = a + self.length * u
            pts += [a, b] if i % 2 == 0 else [b, a]
        return np.asarray(pts)

    def total_length(self) -> float:
        """Length of the whole path [m]."""
        vtx = self.vertices()
        return float(np.sum(np.linalg.norm(np.diff(vtx, axis=0), axis=1)))

    def ramp_time(self) -> float:
        """Ramp time T [s] of the smooth time law at the cruise speed (0 when not moving)."""
        v = self.speed
        if v <= 0.0:
            return 0.0
        return max(1.5 * v / self.accel, math.sqrt(6.0 * v / self.jerk))

    def duration(self) -> float:
        """Time [s] from ``wipe_start`` to the end of the path (inf if it never moves)."""
        total = self.total_length()
        if total == 0.0:
            return 0.0
        if self.speed <= 0.0:
            return math.inf
        if self.time_law == "constant":
            return total / self.speed
        vtx = self.vertices()
        seg = np.linalg.norm(np.diff(vtx, axis=0), axis=1)
        return float(sum(self._segment_time(L) for L in seg if L > 0.0))

    def _segment_time(self, length: float) -> float:
        T = self.ramp_time()
        v = self.speed
        return length / v + T if length >= v * T else 2.0 * T

    def arc_length(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distance along the path s(t) [m] at times t [s], and the vertices' cumulative
        distances (m,) [m] (the time law; see the module docstring)."""
        t = np.asarray(t, dtype=float)
        vtx = self.vertices()
        seg = np.linalg.norm(np.diff(vtx, axis=0), axis=1)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        tau = t - self.wipe_start
        if self.time_law == "constant" or self.speed <= 0.0 or len(seg) == 0:
            return np.clip(self.speed * tau, 0.0, cum[-1]), cum
        T = self.ramp_time()
        v = self.speed
        s = np.zeros(t.shape)
        t0 = 0.0
        for i, L in enumerate(seg):
            if L <= 0.0:
                continue
            vp = v if v * T <= L else L / T  # peak speed of the segment
            d_ramp = 0.5 * vp * T  # distance covered by one ramp
            dur = self._segment_time(L)
            x = tau - t0  # time into the segment
            inside = (x > 0.0) & (x <= dur)
            xi = x[inside]
            up = np.clip(xi / T, 0.0, 1.0)
            dn = np.clip((dur - xi) / T, 0.0, 1.0)
            s_up = vp * T * (up**3 - 0.5 * up**4)  # ∫ v (3τ² - 2τ³): 0 .. d_ramp
            s_dn = L - vp * T * (dn**3 - 0.5 * dn**4)
            cruise = d_ramp + vp * (xi - T)
            s[inside] = cum[i] + np.where(xi < T, s_up, np.where(dur - xi < T, s_dn, cruise))
            s[x > dur] = cum[i + 1]
            t0 += dur
        return s, cum

    def xy(self, t: np.ndarray) -> np.ndarray:
        """Positions (n, 2) [m] relative to the surface centre at times t (n,) [s]."""
        t = np.asarray(t, dtype=float)
        vtx = self.vertices()
        if len(vtx) == 1:
            return np.broadcast_to(vtx[0], (*t.shape, 2)).copy()
        s, cum = self.arc_length(t)
        return np.stack([np.interp(s, cum, vtx[:, 0]), np.interp(s, cum, vtx[:, 1])], axis=-1)

    def velocity(self, t: np.ndarray) -> np.ndarray:
        """Velocities (n, 2) [m/s] (central differences of :meth:`xy`, 1 ms)."""
        h = 5e-4
        return (self.xy(np.asarray(t) + h) - self.xy(np.asarray(t) - h)) / (2 * h)


@dataclass(frozen=True, kw_only=True)
class PathProfile(Config):
    """The 1-D surface position x_e(t) a path sees on a surface:
    x_e(t) = gap + z(p(0)) − z(p(t)), the height change along the path (vertical; for a
    slope of angle α the distance along the normal is smaller by cos α)."""

    KIND: ClassVar[str] = "path"
    gap: float = param(0.01, lo=0.0, hi=1.0, unit="m", doc="initial distance to the surface")
    surface: SurfaceKind = param(doc="the surface")
    path: PathConfig = param(default_factory=PathConfig, doc="the wiping path")

    def __call__(self, t: np.ndarray) -> np.ndarray:
        surf = make_surface(self.surface)
        xy = self.path.xy(np.asarray(t, dtype=float))
        z = surf.height(xy[..., 0], xy[..., 1])
        z0 = surf.height(*self.path.xy(np.zeros(1))[0])
        return self.gap + float(np.asarray(z0).ravel()[0]) - z
