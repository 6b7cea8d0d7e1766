"""Wiping paths in the surface's xy plane, and the 1-D profile a path sees on a surface.

A path is a polyline traversed at constant ``speed`` from ``wipe_start`` on (before that
the tool stays at the start point: the approach); it stops at its end. ``line`` is one
pass of ``length`` along ``heading``; ``raster`` is a zigzag of passes of ``length``,
``pitch`` apart, covering ``width`` across; ``hold`` stays at the start.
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
    speed: float = param(0.05, lo=0.0, hi=1.0, unit="m/s", doc="wiping speed")
    length: float = param(0.2, lo=0.0, hi=5.0, unit="m", doc="length of a pass")
    width: float = param(0.08, lo=0.0, hi=5.0, unit="m", doc="raster: extent across the passes")
    pitch: float = param(0.02, lo=0.001, hi=5.0, unit="m", doc="raster: spacing of the passes")
    heading: float = param(0.0, lo=-360.0, hi=360.0, unit="deg", doc="azimuth of the first pass")
    start: tuple[float, float] = param(
        (-0.1, 0.0), lo=-5.0, hi=5.0, unit="m", doc="start point, xy from the surface centre"
    )
    wipe_start: float = param(0.5, lo=0.0, hi=600.0, unit="s", doc="time the tool starts moving")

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

    def xy(self, t: np.ndarray) -> np.ndarray:
        """Positions (n, 2) [m] relative to the surface centre at times t (n,) [s]."""
        t = np.asarray(t, dtype=float)
        vtx = self.vertices()
        if len(vtx) == 1:
            return np.broadcast_to(vtx[0], (*t.shape, 2)).copy()
        seg = np.linalg.norm(np.diff(vtx, axis=0), axis=1)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        s = np.clip(self.speed * (t - self.wipe_start), 0.0, cum[-1])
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
