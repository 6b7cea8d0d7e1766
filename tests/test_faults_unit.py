"""The sensor and surface faults (avic.envs.arm.faults) on hand-made wrench streams.

Each fault is checked where it acts (its value there, from its definition in
docs/robustness.md) and just outside (no effect): interval edges are [start, end).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from avic.core.errors import ConfigError
from avic.envs.arm.faults import FaultConfig, SensorFaults, surface_shift_at

W = [1.0, -2.0, 3.0, 0.1, -0.2, 0.3]


def _w(k: float) -> list[float]:
    return [v + k for v in W]


def test_no_fault_passes_the_wrench_through() -> None:
    f = SensorFaults(FaultConfig(), period=0.001)
    assert not FaultConfig().active
    for t in (0.0, 0.5, 3.0):
        assert f.apply_values(t, _w(t)) == _w(t)
    np.testing.assert_array_equal(f.apply(0.2, np.array(W)), W)


def test_dropout_holds_the_last_reading_inside_its_interval_only() -> None:
    f = SensorFaults(FaultConfig(dropout=((1.0, 2.0),)), period=0.01)
    assert f.cfg.active
    assert f.apply_values(0.99, _w(0)) == _w(0)
    assert f.apply_values(1.0, _w(1)) == _w(0)  # the start is inside
    assert f.apply_values(1.5, _w(2)) == _w(0)
    assert f.apply_values(2.0, _w(3)) == _w(3)  # the end is outside
    assert f.apply_values(2.5, _w(4)) == _w(4)
    g = SensorFaults(FaultConfig(dropout=((0.0, 1.0),)), period=0.01)
    assert g.apply_values(0.0, _w(5)) == _w(5)  # nothing to hold yet: the reading passes
    assert g.apply_values(0.5, _w(6)) == _w(5)
    g.reset()
    assert g.apply_values(0.6, _w(7)) == _w(7)  # reset forgets the held reading


def test_nan_interval() -> None:
    f = SensorFaults(FaultConfig(nan=((3.0, 4.0),)), period=0.01)
    assert f.cfg.active
    assert f.apply_values(2.999, _w(0)) == _w(0)
    r = f.apply_values(3.0, _w(0))
    assert len(r) == 6
    assert all(math.isnan(v) for v in r)
    assert all(math.isnan(v) for v in f.apply(3.9, np.array(W)))
    assert f.apply_values(4.0, _w(1)) == _w(1)


def test_a_spike_adds_its_force_to_one_reading_along_the_tool_axis() -> None:
    f = SensorFaults(FaultConfig(spikes=(5.0,), spike_force=150.0), period=0.01)
    assert f.cfg.active
    for t in (4.995 + 1e-9, 5.0, 5.005 - 1e-9):  # within half a period
        r = f.apply_values(t, _w(0))
        assert r[2] == pytest.approx(W[2] + 150.0)
        assert r[:2] == W[:2]
        assert r[3:] == W[3:]
    for t in (4.99, 5.0051, 5.01):
        assert f.apply_values(t, _w(0)) == _w(0)
    assert FaultConfig(spikes=(1.0,)).spike_force == 200.0


def test_bias_jump_from_its_time_on() -> None:
    f = SensorFaults(FaultConfig(bias_jump_time=6.0, bias_jump_force=-2.5), period=0.01)
    assert f.cfg.active
    assert f.apply_values(5.999, _w(0)) == _w(0)
    for t in (6.0, 7.0, 100.0):
        r = f.apply_values(t, _w(0))
        assert r[2] == pytest.approx(W[2] - 2.5)
        assert [r[i] for i in (0, 1, 3, 4, 5)] == [W[i] for i in (0, 1, 3, 4, 5)]
    at_zero = SensorFaults(FaultConfig(bias_jump_time=0.0), period=0.01)
    assert at_zero.cfg.active
    assert at_zero.apply_values(0.0, _w(0))[2] == pytest.approx(W[2] + 5.0)  # the default 5 N
    assert not FaultConfig(bias_jump_time=-0.5).active


def test_faults_combine_and_never_modify_the_input() -> None:
    cfg = FaultConfig(dropout=((1.0, 2.0),), spikes=(0.5,), bias_jump_time=0.2,
                      bias_jump_force=1.0)  # fmt: skip
    f = SensorFaults(cfg, period=0.01)
    w = _w(0)
    r = f.apply_values(0.5, w)
    assert r[2] == pytest.approx(W[2] + 1.0 + 200.0)  # bias and spike add up
    assert w == _w(0)  # the caller's list is untouched
    before = f.apply_values(0.9, _w(1))
    assert f.apply_values(1.5, _w(2)) == before  # the held reading includes the bias
    assert before[2] == pytest.approx(W[2] + 1 + 1.0)


def test_surface_shift_inside_its_intervals() -> None:
    cfg = FaultConfig(surface_shift=((1.0, 2.0, -0.01), (3.0, 3.5, 0.004)))
    assert not cfg.active  # a surface fault, not a sensor fault
    assert surface_shift_at(cfg, 0.999) == 0.0
    assert surface_shift_at(cfg, 1.0) == -0.01
    assert surface_shift_at(cfg, 1.999) == -0.01
    assert surface_shift_at(cfg, 2.0) == 0.0
    assert surface_shift_at(cfg, 3.2) == 0.004
    assert surface_shift_at(cfg, 3.5) == 0.0
    assert surface_shift_at(FaultConfig(), 1.0) == 0.0


@pytest.mark.parametrize(
    ("kwargs", "field", "message"),
    [
        ({"dropout": ((1.0,),)}, "dropout[0]", "expected 2 values, got 1"),
        ({"dropout": ((0.0, 1.0), (2.0, 1.0))}, "dropout[1]", "needs 0 <= start < end"),
        ({"nan": ((1.0, 1.0),)}, "nan[0]", "needs 0 <= start < end"),
        ({"surface_shift": ((0.0, 1.0),)}, "surface_shift[0]", "expected 3 values, got 2"),
        ({"surface_shift": ((-0.5, 1.0, 0.01),)}, "surface_shift[0]", "start < end"),
        ({"surface_shift": ((0.0, 1.0, 0.051),)}, "surface_shift[0]", "beyond ±0.05 m"),
        ({"surface_shift": ((0.0, 1.0, -0.06),)}, "surface_shift[0]", "dz = -0.06 m"),
    ],
)
def test_bad_faults_name_the_field(kwargs: dict, field: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message) as e:
        FaultConfig(**kwargs)
    assert e.value.field == field


def test_edge_values_are_allowed() -> None:
    FaultConfig(dropout=((0.0, 1e-3),), surface_shift=((0.0, 1.0, 0.05), (2.0, 3.0, -0.05)))


def test_fresh_says_whether_the_sensor_reading_got_through() -> None:
    f = SensorFaults(FaultConfig(dropout=((1.0, 2.0),), nan=((3.0, 4.0),)), period=0.01)
    assert f.fresh is True  # nothing held yet
    f.apply_values(0.5, _w(0))
    assert f.fresh is True
    f.apply_values(1.5, _w(1))
    assert f.fresh is False  # held: the controller sees an old reading
    f.apply_values(2.5, _w(2))
    assert f.fresh is True
    f.apply_values(3.5, _w(3))
    assert f.fresh is False  # NaN: no reading
    f.reset()
    assert f.fresh is True


def test_spike_window_is_open_at_half_a_period() -> None:
    f = SensorFaults(FaultConfig(spikes=(1.0,), spike_force=10.0), period=0.5)
    assert f.apply_values(1.25, _w(0)) == _w(0)  # |t − t_spike| = period / 2: outside
    assert f.apply_values(0.75, _w(0)) == _w(0)
    assert f.apply_values(1.2, _w(0))[2] == pytest.approx(W[2] + 10.0)


def test_apply_returns_floats_for_integer_readings() -> None:
    f = SensorFaults(FaultConfig(), period=0.01)
    out = f.apply(0.0, np.array([1, 2, 3, 4, 5, 6]))
    assert out.dtype == np.float64


def test_bad_interval_message_shows_start_and_end() -> None:
    with pytest.raises(ConfigError, match=r"got \(2\.0, 1\.0\)$"):
        FaultConfig(surface_shift=((2.0, 1.0, 0.01),))
