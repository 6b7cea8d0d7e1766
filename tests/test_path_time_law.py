"""The paths' time law: every segment starts and ends at rest with bounded acceleration and
jerk, cruising at ``speed``; the constant law is the paper's (s = v (t - t0)); and on the
arm the force stays within ±1 N of f_d through the end of a path and after.

Expected values by hand: the smoothstep speed ramp v (3τ² - 2τ³) over T has peak
acceleration 1.5 v/T and jerk 6 v/T², covers v T/2, and a segment of length L takes L/v + T.
"""

from __future__ import annotations

import numpy as np
import pytest
from avic.envs.arm.run import simulate_arm
from avic.geometry.path import PathConfig
from avic.scenario import arm_scenarios, paper_scenarios

DT = 1e-4


def _kinematics(p: PathConfig):
    t = np.arange(0.0, p.wipe_start + p.duration() + 0.3, DT)
    xy = p.xy(t)
    v = np.gradient(xy, DT, axis=0)
    a = np.gradient(v, DT, axis=0)
    return t, xy, np.linalg.norm(v, axis=1), np.linalg.norm(a, axis=1)


@pytest.mark.parametrize("speed", [0.02, 0.05, 0.1])
def test_line_starts_and_ends_at_rest_with_bounded_accel(speed: float) -> None:
    p = PathConfig(kind="line", speed=speed, length=0.15, wipe_start=0.4)
    T = max(1.5 * speed / p.accel, np.sqrt(6.0 * speed / p.jerk))
    assert p.ramp_time() == pytest.approx(T)
    assert p.duration() == pytest.approx(0.15 / speed + T)
    t, xy, sp, acc = _kinematics(p)
    assert sp.max() == pytest.approx(speed, rel=1e-3)  # cruise speed = speed
    assert acc.max() <= 1.5 * speed / T * 1.01 <= p.accel * 1.01
    assert sp[t <= p.wipe_start - 2 * DT].max() < 1e-12  # at rest before
    assert sp[np.argmin(np.abs(t - p.wipe_start))] < 1e-6  # and starting from rest (cubic)
    end = p.wipe_start + p.duration()
    assert sp[t >= end + 2 * DT].max() < 1e-9  # and after
    np.testing.assert_allclose(xy[-1], p.vertices()[-1], atol=1e-12)
    # jerk: finite differences of the acceleration stay below 6 v / T² (+ the jumps at the
    # ramp ends, where it is bounded but discontinuous)
    jerk = np.abs(np.diff(acc)) / DT
    assert np.percentile(jerk, 99) <= 6.0 * speed / T**2 * 1.05


def test_raster_comes_to_rest_at_every_corner() -> None:
    p = PathConfig(kind="raster", speed=0.1, length=0.1, width=0.04, pitch=0.02, wipe_start=0.0)
    _, xy, sp, acc = _kinematics(p)
    vtx = p.vertices()
    for corner in vtx[1:-1]:
        k = int(np.argmin(np.linalg.norm(xy - corner, axis=1)))
        assert np.linalg.norm(xy[k] - corner) < 1e-9
        assert sp[k] < 1e-3
    assert acc.max() <= p.accel * 1.01
    # a cross move (2 cm < v T = 6 cm) runs at the lower peak L/T
    assert p.duration() == pytest.approx(3 * (0.1 / 0.1 + 0.6) + 2 * (2 * 0.6))


def test_constant_law_is_the_paper_profile() -> None:
    p = PathConfig(kind="line", speed=0.15, length=0.3, wipe_start=0.0, time_law="constant")
    t = np.array([0.0, 0.5, 1.0, 2.0, 3.0])
    s = np.clip(0.15 * t, 0.0, 0.3)  # by hand
    np.testing.assert_allclose(p.xy(t)[:, 0] - p.start[0], s, atol=1e-15)
    for scn in paper_scenarios().values():  # the paper scenarios keep it (Tables 2-7)
        assert scn.path.kind == "hold" or scn.path.time_law == "constant"


@pytest.mark.parametrize("surface", ["plane", "slope"])
def test_no_force_jump_at_the_end_of_the_path(surface: str) -> None:
    scn = arm_scenarios()[f"arm-{surface}"]
    path = scn.path.replace(speed=0.1, length=0.06, start=(-0.03, 0.0))
    end = path.wipe_start + path.duration()
    scn = scn.replace(path=path, duration=end + 0.4)
    tr = simulate_arm(scn)
    after = tr.t > 1.1  # settled after the approach; through the stop and after it
    assert tr.t[-1] > end + 0.3
    assert np.max(np.abs(tr.f_true[after] - tr.fd_raw[after])) <= 1.0
