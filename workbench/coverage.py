"""Cleaning quality of an arm run: how much of the wiped path and area got the intended force.

Pure functions of the trace (numpy), plus one matplotlib figure at the edge
(:func:`plot_coverage`). Definitions (docs/metrics.md, "Cleaning quality"):

* a sample is *in tolerance* when the tool is in contact and the true normal force is
  within ``band`` (±10 %) of the raw desired force;
* **path fraction**: the tool tip's path length over the surface (xy, from the first
  sample to the last) travelled in tolerance, over the whole length (a stretch wiped in the
  air or with the wrong force counts against it);
* **area fraction**: the surface is cut into square cells of ``cell`` [m]; a cell is
  *swept* when the tool centre passes within ``radius`` [m] (the wiping footprint) of it,
  and *in tolerance* when, of the time the tool was in contact over it, at least half was
  in tolerance (a cell swept only in the air is not); the fraction is in-tolerance cells
  over swept cells.

:func:`coverage_grid` gives the per-cell maps (for the PNG and the Rerun viewer).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from avic.core.trace import Trace
from numpy.typing import NDArray

BAND = 0.1  # ±10 % of f_d
CELL = 0.002  # [m] map resolution
RADIUS = 0.01  # [m] default footprint radius of the wiping tool (the runner passes the tool's)

Extent = tuple[float, float, float, float]  # (x_min, x_max, y_min, y_max) world [m]
MapKind = Literal["ok_fraction", "mean_force", "dwell", "dwell_ok"]


@dataclass(frozen=True, slots=True)
class Cleaning:
    """Cleaning quality of one run (fractions in [0, 1]; NaN without motion or sweep)."""

    path_fraction: float
    area_fraction: float
    path_length: float  # [m]
    swept_area: float  # [m²]

    def as_dict(self) -> dict[str, float]:
        return {
            "path_fraction": self.path_fraction,
            "area_fraction": self.area_fraction,
            "path_length": self.path_length,
            "swept_area": self.swept_area,
        }


def in_tolerance(trace: Trace, band: float = BAND) -> NDArray[np.bool_]:
    """(n,) in contact with |f_true - f_d| <= band |f_d|."""
    f = np.asarray(trace.f_true, dtype=float)
    fd = np.asarray(trace.fd_raw, dtype=float)
    return np.asarray(trace.contact, dtype=bool) & (np.abs(f - fd) <= band * np.abs(fd))


def path_fraction(trace: Trace, band: float = BAND) -> tuple[float, float]:
    """(fraction of the tool's xy path length in tolerance, path length [m]); a segment
    i -> i+1 counts with the state of sample i."""
    if trace.p_tool is None or len(trace) < 2:
        return math.nan, 0.0
    xy = np.asarray(trace.p_tool, dtype=float)[:, :2]
    seg = np.linalg.norm(np.diff(xy, axis=0), axis=1)  # (n-1,)
    total = float(seg.sum())
    if not total > 0.0:
        return math.nan, 0.0
    ok = in_tolerance(trace, band)[:-1]
    return float(seg[ok].sum() / total), total


@dataclass(frozen=True, slots=True)
class CoverageMaps:
    """Per-cell maps (ny, nx) over ``extent``; cell (j, i) is centred at
    (x_min + (i + 0.5) cell, y_min + (j + 0.5) cell)."""

    dwell: NDArray[np.float64]  # time the tool was over the cell [s]
    dwell_contact: NDArray[np.float64]  # ... in contact [s]
    dwell_ok: NDArray[np.float64]  # ... in tolerance [s]
    force_sum: NDArray[np.float64]  # ∫ f_true dt over the contact time [N s]
    extent: Extent
    cell: float

    @property
    def swept(self) -> NDArray[np.bool_]:
        return self.dwell > 0.0

    @property
    def ok(self) -> NDArray[np.bool_]:
        """Cells in tolerance: at least half the contact time over them in tolerance."""
        return (self.dwell_contact > 0.0) & (self.dwell_ok >= 0.5 * self.dwell_contact)

    def grid(self, kind: MapKind = "ok_fraction") -> NDArray[np.float64]:
        """A map: ``ok_fraction`` (in-tolerance share of the contact time), ``mean_force``
        [N] (over the contact time), ``dwell`` or ``dwell_ok`` [s]; NaN where not swept."""
        with np.errstate(invalid="ignore", divide="ignore"):
            if kind == "ok_fraction":
                g = np.where(self.dwell_contact > 0, self.dwell_ok / self.dwell_contact, 0.0)
            elif kind == "mean_force":
                g = np.where(self.dwell_contact > 0, self.force_sum / self.dwell_contact, np.nan)
            elif kind == "dwell":
                g = self.dwell.copy()
            elif kind == "dwell_ok":
                g = self.dwell_ok.copy()
            else:
                raise ValueError(f"unknown map {kind!r}")
        return np.where(self.swept, g, np.nan)


def coverage_maps(trace: Trace, *, cell: float = CELL, radius: float = RADIUS,
                  band: float = BAND) -> CoverageMaps:  # fmt: skip
    """The per-cell dwell and force maps of a run (see the module docstring)."""
    if trace.p_tool is None or len(trace) < 2:
        raise ValueError("coverage needs an arm trace (p_tool)")
    if not (cell > 0.0 and radius > 0.0):
        raise ValueError(f"cell and radius must be positive, got {cell!r}, {radius!r}")
    dt = float(trace.t[1] - trace.t[0])
    xy = np.asarray(trace.p_tool, dtype=float)[:, :2]
    lo = xy.min(axis=0) - radius - cell
    hi = xy.max(axis=0) + radius + cell
    nx, ny = (int(v) for v in np.ceil((hi - lo) / cell))
    contact = np.asarray(trace.contact, dtype=bool)
    ok = in_tolerance(trace, band)
    f = np.where(contact, np.asarray(trace.f_true, dtype=float), 0.0)
    # the sample's own cell, then every cell whose centre is within the radius of the
    # sample, via a stencil of cell offsets checked against the exact distance
    ij = np.floor((xy - lo) / cell).astype(int)  # (n, 2)
    frac = (xy - lo) / cell - ij  # position inside the own cell, (n, 2) in [0, 1)
    r_c = radius / cell
    k = math.ceil(r_c) + 1
    dwell = np.zeros((ny, nx))
    dwell_c = np.zeros((ny, nx))
    dwell_ok = np.zeros((ny, nx))
    force = np.zeros((ny, nx))
    for di in range(-k, k + 1):
        for dj in range(-k, k + 1):
            # distance from the sample to the centre of cell (i + di, j + dj), in cells
            d2 = (di + 0.5 - frac[:, 0]) ** 2 + (dj + 0.5 - frac[:, 1]) ** 2
            hit = d2 <= r_c * r_c
            if not hit.any():
                continue
            ii = ij[hit, 0] + di
            jj = ij[hit, 1] + dj
            np.add.at(dwell, (jj, ii), dt)
            np.add.at(dwell_c, (jj, ii), dt * contact[hit])
            np.add.at(dwell_ok, (jj, ii), dt * ok[hit])
            np.add.at(force, (jj, ii), dt * f[hit])
    extent = (float(lo[0]), float(lo[0] + nx * cell), float(lo[1]), float(lo[1] + ny * cell))
    return CoverageMaps(dwell, dwell_c, dwell_ok, force, extent, cell)


def coverage_grid(trace: Trace, kind: MapKind = "ok_fraction", *, cell: float = CELL,
                  radius: float = RADIUS, band: float = BAND) -> tuple[NDArray[np.float64], Extent]:  # fmt: skip
    """One coverage map (ny, nx) and its extent ``(x_min, x_max, y_min, y_max)`` [m]
    (world xy; row j is y, NaN where the tool never passed): see :meth:`CoverageMaps.grid`."""
    m = coverage_maps(trace, cell=cell, radius=radius, band=band)
    return m.grid(kind), m.extent


def cleaning(trace: Trace, *, cell: float = CELL, radius: float = RADIUS,
             band: float = BAND) -> Cleaning:  # fmt: skip
    """The cleaning metrics of an arm run."""
    pf, length = path_fraction(trace, band)
    if trace.p_tool is None or len(trace) < 2:
        return Cleaning(math.nan, math.nan, 0.0, 0.0)
    m = coverage_maps(trace, cell=cell, radius=radius, band=band)
    n_swept = int(m.swept.sum())
    area = float(np.count_nonzero(m.ok) / n_swept) if n_swept else math.nan
    return Cleaning(pf, area, length, n_swept * cell * cell)


def plot_coverage(trace: Trace, path: Path, *, title: str = "", cell: float = CELL,
                  radius: float = RADIUS, band: float = BAND) -> Path:  # fmt: skip
    """``coverage.png``: mean true force and in-tolerance share per swept cell, the tool
    path on top; written atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from avic.core.io import write_with

    m = coverage_maps(trace, cell=cell, radius=radius, band=band)
    c = cleaning(trace, cell=cell, radius=radius, band=band)
    fd = float(np.median(np.abs(trace.fd_raw)))
    ext = tuple(1e3 * v for v in m.extent)  # mm
    xy = 1e3 * np.asarray(trace.p_tool)[:, :2]
    aspect = (m.extent[3] - m.extent[2]) / (m.extent[1] - m.extent[0])
    fig, axes = plt.subplots(2, 1, figsize=(8, min(10.0, 1.6 + 2 * 6.0 * aspect)),
                             constrained_layout=True)  # fmt: skip
    panels: tuple[tuple[MapKind, str, str, tuple[float, float]], ...] = (
        ("mean_force", f"mean true force in contact [N] (f_d ≈ {fd:.3g} N)", "coolwarm",
         (fd * (1 - 3 * band), fd * (1 + 3 * band))),
        ("ok_fraction", f"share of the contact time within ±{100 * band:g} % of f_d", "RdYlGn",
         (0.0, 1.0)),
    )  # fmt: skip
    for ax, (kind, label, cmap, (vmin, vmax)) in zip(axes, panels, strict=True):
        im = ax.imshow(m.grid(kind), origin="lower", extent=ext, cmap=cmap, vmin=vmin, vmax=vmax,
                       interpolation="nearest", aspect="equal")  # fmt: skip
        ax.plot(xy[:, 0], xy[:, 1], color="k", lw=0.5, alpha=0.6)
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("y [mm]")
        fig.colorbar(im, ax=ax, label=label, shrink=0.9)
    axes[0].set_title(
        (f"{title}: " if title else "")
        + f"path {100 * c.path_fraction:.1f} %, area {100 * c.area_fraction:.1f} % "
        f"in tolerance (footprint r = {1e3 * radius:g} mm, {1e3 * cell:g} mm cells)"
    )
    write_with(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    plt.close(fig)
    return path
