"""The 1-D contact model (avic.envs.oned) with stand-in controllers whose answer is known.

A stand-in controller commands a prescribed ê, so the tool's path, the contact force and
every recorded column have closed forms: x = x̂_e + ê for the ideal servo, the exact
first-order step response for the lag, f_e = k_e max(0, x − x_e) (EQUATIONS.md section 1).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from avic.controllers import ImpedanceConfig, NTDConfig, build
from avic.core.errors import ConfigError
from avic.envs.oned import (
    OneDConfig,
    ServoConfig,
    sample_profiles,
    servo_gain,
    simulate,
)
from avic.geometry.profiles import ForceProfile, PlaneProfile, SlopeProfile, StiffnessSchedule


class Hold:
    """Commands ê(i) = e_of(i) (a function of the step index); records what it saw."""

    RECORD_FIELDS = ("seen", "calls")

    def __init__(self, e_of) -> None:
        self.e_of = e_of
        self.reset()

    def reset(self, e0: float = 0.0) -> None:
        self.e0 = e0
        self.calls = 0
        self.seen = math.nan
        self.log: list[tuple[float, float]] = []

    def step(self, f_d: float, f_e: float) -> float:
        self.log.append((f_d, f_e))
        self.seen = f_e
        e = self.e_of(self.calls)
        self.calls += 1
        return e


def _cfg(**kw) -> OneDConfig:
    base = {
        "surface": PlaneProfile(gap=0.01),
        "force": ForceProfile(offset=(10.0, 30.0), times=(0.003,)),
        "stiffness": StiffnessSchedule(values=(5000.0, 8000.0), times=(0.006,)),
        "eta": 0.2,
        "duration": 0.01,
        "dt": 1e-4,
    }
    base.update(kw)
    return OneDConfig(**base)


def test_profiles_are_sampled_every_dt_including_the_end() -> None:
    cfg = _cfg(surface=SlopeProfile(gap=0.01, rate=0.5))
    t, x_e, x_ref, k_e, f_d = sample_profiles(cfg)
    assert len(t) == 101  # n + 1 samples: the command of step i is held on [t_i, t_i+1)
    np.testing.assert_allclose(t, np.linspace(0.0, 0.01, 101), rtol=0, atol=1e-15)
    np.testing.assert_allclose(x_e, 0.01 + 0.5 * t, rtol=1e-14)
    np.testing.assert_allclose(x_ref, 1.2 * (0.01 + 0.5 * t), rtol=1e-14)  # x̂_e = (1 + η) x_e
    assert k_e[0] == 5000.0
    assert k_e[-1] == 8000.0
    assert f_d[0] == 10.0
    assert f_d[-1] == 30.0


def test_servo_gain_closed_form() -> None:
    assert servo_gain(_cfg()) == 1.0
    lag = _cfg(servo=ServoConfig(kind="lag", tau=0.002))
    assert servo_gain(lag) == pytest.approx(1.0 - math.exp(-1e-4 / 0.002), rel=1e-14)


def test_ideal_servo_puts_the_tool_at_the_command() -> None:
    cfg = _cfg()
    e_cmd = 0.0005  # 0.5 mm past the estimated surface
    ctl = Hold(lambda i: e_cmd)
    tr = simulate(cfg, ctl)
    # the run starts at x0 = 0 with the controller at ê0 = x0 − x̂_e(0)
    assert ctl.e0 == pytest.approx(0.0 - 1.2 * 0.01, rel=1e-14)
    assert len(tr.t) == 100
    np.testing.assert_allclose(tr.t, np.arange(100) * 1e-4, atol=1e-15)
    x_expect = np.full(100, 1.2 * 0.01 + e_cmd)
    x_expect[0] = 0.0  # the first sample is the start position
    np.testing.assert_allclose(tr.x, x_expect, rtol=1e-14)
    k_e = np.where(tr.t < 0.006, 5000.0, 8000.0)
    f_expect = k_e * np.maximum(0.0, x_expect - 0.01)
    np.testing.assert_allclose(tr.f_true, f_expect, rtol=1e-12)
    np.testing.assert_array_equal(tr.f_meas, tr.f_true)  # one force in the 1-D model
    np.testing.assert_array_equal(tr.contact, x_expect > 0.01)
    np.testing.assert_array_equal(tr.e_hat, e_cmd)
    np.testing.assert_allclose(tr.fd_raw, np.where(tr.t < 0.003, 10.0, 30.0))
    np.testing.assert_array_equal(tr.fd_smooth, tr.fd_raw)  # no fd_smooth field: the raw f_d
    np.testing.assert_allclose(tr.x_e, 0.01)
    np.testing.assert_allclose(tr.x_ref, 0.012)
    np.testing.assert_array_equal(tr.k_e, k_e)
    assert tr.breakpoints == (0.003, 0.006)
    assert tr.stop_reason == ""
    # the controller saw f_e at the start of each step, and its fields are recorded
    np.testing.assert_allclose([fe for _, fe in ctl.log], f_expect, rtol=1e-12)
    np.testing.assert_allclose([fd for fd, _ in ctl.log], tr.fd_raw)
    np.testing.assert_array_equal(tr.controller["calls"], np.arange(1, 101))
    np.testing.assert_allclose(tr.controller["seen"], f_expect, rtol=1e-12)


def test_lag_servo_is_the_exact_first_order_response() -> None:
    tau = 0.002
    cfg = _cfg(servo=ServoConfig(kind="lag", tau=tau), eta=0.0)
    e_cmd = 0.001
    tr = simulate(cfg, Hold(lambda i: e_cmd))
    x_c = 0.01 + e_cmd
    # x(t) = x_c (1 − e^{−t/τ}) from x(0) = 0, exact at every sample
    np.testing.assert_allclose(tr.x, x_c * (1.0 - np.exp(-tr.t / tau)), rtol=1e-9, atol=1e-15)


def test_record_every_keeps_every_nth_sample() -> None:
    cfg = _cfg(record_every=7)
    tr = simulate(cfg, Hold(lambda i: 0.001 * i))
    idx = np.arange(0, 100, 7)
    np.testing.assert_allclose(tr.t, idx * 1e-4, atol=1e-15)
    np.testing.assert_allclose(tr.e_hat, 0.001 * idx)
    np.testing.assert_array_equal(tr.controller["calls"], idx + 1)
    x = np.where(idx == 0, 0.0, 0.012 + 0.001 * (idx - 1))  # x_i = x̂_e + ê_{i−1}
    np.testing.assert_allclose(tr.x, x, rtol=1e-12)


def test_divergence_stops_the_run_with_its_time() -> None:
    cfg = _cfg(duration=0.01)
    ctl = Hold(lambda i: 0.0 if i < 30 else 20.0)
    tr = simulate(cfg, ctl)
    assert tr.stop_reason.startswith("diverged at t = 0.0030 s (x = ")
    assert len(tr.t) == 31  # samples up to and including the step that diverged
    assert tr.x[-1] == pytest.approx(0.012)
    nan = simulate(cfg, Hold(lambda i: math.nan if i == 5 else 0.0))
    assert "diverged at t = 0.0005 s" in nan.stop_reason  # NaN stops the run too


def test_fused_loop_diverges_where_the_plain_loop_does() -> None:
    cfg = _cfg(duration=0.05, eta=0.0, stiffness=StiffnessSchedule(values=(1e6,)))
    wild = ImpedanceConfig(m=1e-3, b=0.0, k=0.0, k_p=50.0, T=1e-4, dt=1e-4,
                           ntd=NTDConfig(enabled=False))  # fmt: skip
    a = simulate(cfg, build(wild), fused=True)
    b = simulate(cfg, build(wild), fused=False)
    assert "diverged" in b.stop_reason
    assert a.stop_reason == b.stop_reason
    assert len(a.t) == len(b.t) < 500


def test_controller_dt_must_equal_the_model_dt() -> None:
    cfg = _cfg()
    with pytest.raises(ConfigError, match="differs from the model's dt"):
        simulate(cfg, build(ImpedanceConfig(T=0.001, dt=5e-5)))
    simulate(cfg, build(ImpedanceConfig(T=0.001, dt=1e-4)))  # equal: fine


def test_too_many_steps_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="more than 5e7"):
        OneDConfig(duration=600.0, dt=1e-7)
    OneDConfig(duration=5.0, dt=1e-7)  # 5e7 steps exactly: allowed


@pytest.mark.parametrize("every", [1, 3])
def test_fused_and_plain_loops_give_the_same_run(every: int) -> None:
    cfg = _cfg(duration=0.05, record_every=every, surface=SlopeProfile(gap=0.001, rate=0.05))
    c = ImpedanceConfig(T=0.001, dt=1e-4, k_p=2.0, k_i=5.0, k_d=0.001, max_rate=0.05,
                        derivative_cutoff=100.0)  # fmt: skip
    a, b = build(c), build(c)
    ta, tb = simulate(cfg, a, fused=True), simulate(cfg, b, fused=False)
    # rtol 1e-12: the same law inlined; a tolerance so a reordering is not a failure
    assert ta.allclose(tb)
    assert len(ta.t) == len(tb.t) == len(range(0, 500, every))
    assert ta.contact.any()
    for name in ("integral", "u", "delta_f", "e", "e_dot", "_fe_prev", "_fe_dot"):
        assert getattr(a, name) == pytest.approx(getattr(b, name), rel=1e-12, abs=1e-15), name
    assert (a._tick, a._first, a._capped) == (b._tick, b._first, b._capped)


@pytest.mark.parametrize("every", [1, 7])
def test_fused_and_plain_loops_agree_with_a_binding_speed_cap(every: int) -> None:
    cfg = _cfg(duration=0.05, record_every=every, eta=0.0)
    c = ImpedanceConfig(T=0.001, dt=1e-4, k_p=4.0, k_i=5.0, max_rate=0.005,
                        ntd=NTDConfig(enabled=False))  # fmt: skip
    a, b = build(c), build(c)
    ta, tb = simulate(cfg, a, fused=True), simulate(cfg, b, fused=False)
    # the cap binds: the tool approaches at exactly max_rate for most of the run
    speed = np.diff(tb.e_hat) / (every * 1e-4)
    assert np.isclose(np.abs(speed), 0.005, rtol=1e-6).mean() > 0.5
    assert ta.allclose(tb)  # rtol 1e-12: the same law inlined
    for name in ("integral", "u", "delta_f", "e", "e_dot", "_fe_prev", "_fe_dot"):
        assert getattr(a, name) == pytest.approx(getattr(b, name), rel=1e-12, abs=1e-15), name
    assert (a._tick, a._first, a._capped) == (b._tick, b._first, b._capped)
    for name in a.RECORD_FIELDS:  # the internals recorded mid-period are step's too
        np.testing.assert_allclose(ta.controller[name], tb.controller[name], rtol=1e-12,
                                   atol=1e-15, err_msg=name)  # fmt: skip
