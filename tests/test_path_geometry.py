"""The wiping paths' geometry (avic.geometry.path.PathConfig): the polyline of a line, a
raster and a hold, their lengths and durations, the positions at known times and the end
of the path, each against a hand computation (the time law itself: test_path_time_law.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from avic.core.errors import ConfigError
from avic.geometry.path import PathConfig


def test_line_and_raster_vertices_by_hand() -> None:
    line = PathConfig(kind="line", length=0.2, heading=90.0, start=(0.1, -0.05))
    np.testing.assert_allclose(line.vertices(), [[0.1, -0.05], [0.1, 0.15]], atol=1e-15)
    # a raster: passes along the heading, stepped `pitch` to the left, alternating direction;
    # width 0.05 at pitch 0.02 gives floor(2.5) + 1 = 3 passes
    r = PathConfig(
        kind="raster", length=0.3, width=0.05, pitch=0.02, heading=0.0, start=(-0.1, 0.0)
    )
    np.testing.assert_allclose(
        r.vertices(),
        [[-0.1, 0.0], [0.2, 0.0], [0.2, 0.02], [-0.1, 0.02], [-0.1, 0.04], [0.2, 0.04]],
        atol=1e-15,
    )  # fmt: skip
    # heading 90°: along +y, the passes stepped to the left, towards -x
    r90 = PathConfig(kind="raster", length=0.1, width=0.02, pitch=0.02, heading=90.0,
                     start=(0.0, 0.0))  # fmt: skip
    np.testing.assert_allclose(r90.vertices(), [[0, 0], [0, 0.1], [-0.02, 0.1], [-0.02, 0]],
                               atol=1e-15)  # fmt: skip
    assert r.total_length() == pytest.approx(3 * 0.3 + 2 * 0.02, abs=1e-15)
    assert line.total_length() == pytest.approx(0.2, abs=1e-15)


def test_hold_and_zero_length_paths_stay_at_the_start() -> None:
    for p in (PathConfig(kind="hold", start=(0.03, 0.04)),
              PathConfig(kind="line", length=0.0, start=(0.03, 0.04))):  # fmt: skip
        np.testing.assert_array_equal(p.vertices(), [[0.03, 0.04]])
        xy = p.xy(np.array([0.0, 1.0, 7.5]))
        assert xy.shape == (3, 2)
        np.testing.assert_array_equal(xy, [[0.03, 0.04]] * 3)
        assert p.total_length() == 0.0
        assert p.duration() == 0.0
    assert PathConfig(kind="line", speed=0.0).duration() == math.inf
    assert PathConfig(kind="line", speed=0.0).ramp_time() == 0.0


def test_constant_time_law_positions_and_the_end_of_the_path() -> None:
    """s = v (t - wipe_start), clipped to [0, the path's length]: before the start the tool
    waits at the first vertex, after the end at the last."""
    p = PathConfig(kind="line", length=0.2, speed=0.05, heading=0.0, start=(-0.1, 0.0),
                   wipe_start=0.5, time_law="constant")  # fmt: skip
    assert p.duration() == pytest.approx(0.2 / 0.05)
    t = np.array([0.0, 0.5, 1.5, 4.5, 9.0])
    np.testing.assert_allclose(p.xy(t)[:, 0], [-0.1, -0.1, -0.05, 0.1, 0.1], atol=1e-15)
    np.testing.assert_allclose(p.xy(t)[:, 1], 0.0, atol=1e-15)
    s, cum = p.arc_length(t)
    np.testing.assert_allclose(s, [0.0, 0.0, 0.05, 0.2, 0.2], atol=1e-15)
    np.testing.assert_allclose(cum, [0.0, 0.2], atol=1e-15)


def test_smooth_time_law_durations_by_hand() -> None:
    """T = max(1.5 v / accel, sqrt(6 v / jerk)); a segment of L >= v T takes L/v + T, a
    shorter one 2 T (its peak speed L/T); the raster's time is the sum over its segments."""
    p = PathConfig(kind="raster", length=0.3, width=0.02, pitch=0.02, speed=0.05, accel=0.25,
                   jerk=2.5)  # fmt: skip
    T = max(1.5 * 0.05 / 0.25, math.sqrt(6 * 0.05 / 2.5))
    assert p.ramp_time() == pytest.approx(T)
    # passes 0.3 (>= v T = 0.0173) and one cross move of 0.02 (>= v T too)
    assert p.duration() == pytest.approx(2 * (0.3 / 0.05 + T) + (0.02 / 0.05 + T))
    short = PathConfig(kind="line", length=0.01, speed=0.05, accel=0.25, jerk=2.5)  # < v T
    assert short.duration() == pytest.approx(2 * T)
    exact = PathConfig(kind="line", length=0.05 * T, speed=0.05, accel=0.25, jerk=2.5)
    assert exact.duration() == pytest.approx(0.05 * T / 0.05 + T)  # L = v T: both formulas
    # the smooth law covers half the ramp distance in the first ramp time, and ends at rest
    line = PathConfig(kind="line", length=0.2, speed=0.05, wipe_start=0.0, accel=0.25, jerk=2.5)
    s, _ = line.arc_length(np.array([T, line.duration(), line.duration() + 1.0]))
    np.testing.assert_allclose(s, [0.5 * 0.05 * T, 0.2, 0.2], atol=1e-12)


def test_a_raster_narrower_than_its_pitch_is_refused() -> None:
    with pytest.raises(ConfigError) as e:
        PathConfig(kind="raster", width=0.01, pitch=0.02)
    assert e.value.field == "width"
    assert str(e.value) == "width: raster width 0.01 m is less than one pitch (0.02 m)"
    # one pass (width 0) and a width of exactly one pitch are rasters
    assert len(PathConfig(kind="raster", width=0.0, pitch=0.02).vertices()) == 2
    assert len(PathConfig(kind="raster", width=0.02, pitch=0.02).vertices()) == 4
    # a line ignores width and pitch
    assert len(PathConfig(kind="line", width=0.01, pitch=0.02).vertices()) == 2
