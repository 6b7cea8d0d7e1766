"""Cleaning quality (avic.coverage) on traces with a known answer, and on an arm run."""

from __future__ import annotations

import math

import numpy as np
import pytest
from avic.core.trace import Trace
from avic.coverage import cleaning, coverage_grid, path_fraction

DT = 0.001


def _line(n: int = 2001, speed: float = 0.05, f: np.ndarray | None = None,
          contact: np.ndarray | None = None) -> Trace:  # fmt: skip
    """The tool wiping a straight line along +x at ``speed`` [m/s], f_d = 20 N."""
    t = np.arange(n) * DT
    p = np.column_stack([0.4 + speed * t, np.full(n, 0.05), np.full(n, 0.1)])
    f = np.full(n, 20.0) if f is None else f
    contact = np.ones(n, dtype=bool) if contact is None else contact
    z = np.zeros(n)
    return Trace(t=t, fd_raw=np.full(n, 20.0), fd_smooth=np.full(n, 20.0), f_meas=f, f_true=f,
                 x=z, x_e=z, x_ref=z, e_hat=z, k_e=np.full(n, 1e4), contact=contact,
                 p_tool=p, p_ref=p, n_est=np.tile([0, 0, 1.0], (n, 1)))  # fmt: skip


def test_all_in_tolerance_is_full_coverage_and_the_swept_area_is_a_stadium() -> None:
    tr = _line()
    r, L = 0.01, 0.05 * 2.0
    c = cleaning(tr, radius=r, cell=0.001)
    assert c.path_fraction == 1.0
    assert c.area_fraction == 1.0
    assert c.path_length == pytest.approx(L, rel=1e-9)
    # a disc of radius r dragged along L sweeps a stadium: 2 r L + π r² (1 mm cells: 2 %)
    assert c.swept_area == pytest.approx(2 * r * L + math.pi * r * r, rel=0.02)


def test_half_the_path_at_the_wrong_force() -> None:
    n = 2001
    f = np.where(np.arange(n) < 1000, 20.0, 23.0)  # 23 N: 15 % off, out of the ±10 % band
    tr = _line(f=f)
    pf, _length = path_fraction(tr)
    assert pf == pytest.approx(0.5, abs=1e-9)  # 1000 of the 2000 equal segments
    c = cleaning(tr, radius=0.01, cell=0.001)
    # the cells of the first half (plus the start cap) vs the second half (plus the end
    # cap): equal shares up to the cells shared around the switch
    assert c.area_fraction == pytest.approx(0.5, abs=0.03)
    # 21.9 N (+9.5 %) is within the band
    assert path_fraction(_line(f=np.full(n, 21.9)))[0] == 1.0


def test_wiping_in_the_air_does_not_count() -> None:
    n = 2001
    contact = np.arange(n) >= 500  # the first quarter of the line in the air
    f = np.where(contact, 20.0, 0.0)
    c = cleaning(_line(f=f, contact=contact), radius=0.01, cell=0.001)
    assert c.path_fraction == pytest.approx(0.75, abs=1e-3)
    assert c.area_fraction < 0.8


def test_coverage_grid_maps_and_extent() -> None:
    tr = _line()
    g, (x0, x1, y0, y1) = coverage_grid(tr, "dwell", radius=0.01, cell=0.002)
    assert g.shape == (round((y1 - y0) / 0.002), round((x1 - x0) / 0.002))
    assert x0 < 0.4 - 0.01
    assert x1 > 0.5 + 0.01
    assert y0 < 0.04
    assert y1 > 0.06
    assert np.isnan(g[0, 0])  # a corner the tool never came near
    # a cell on the line in the middle: the tool is over it for 2 r / v = 0.4 s
    j = int((0.05 - y0) / 0.002)
    i = int((0.45 - x0) / 0.002)
    assert g[j, i] == pytest.approx(2 * 0.01 / 0.05, rel=0.02)
    force, _ = coverage_grid(tr, "mean_force", radius=0.01, cell=0.002)
    assert np.nanmax(np.abs(force - 20.0)) < 1e-9
