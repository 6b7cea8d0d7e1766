"""The controllers on the paper's 1-D contact model: closed forms and the paper's checks."""

import dataclasses

import numpy as np
import pytest
from avic import metrics
from avic.controllers import (
    AICConfig,
    AVICConfig,
    ImpedanceConfig,
    NTDConfig,
    PIDPAVICConfig,
    build,
)
from avic.core.errors import ConfigError, StabilityError
from avic.envs.oned import OneDConfig, ServoConfig, simulate
from avic.geometry.profiles import ForceProfile, PlaneProfile, StiffnessSchedule
from avic.reproduce import second_order_overshoot

SECTION2 = OneDConfig(
    surface=PlaneProfile(gap=0.0),
    force=ForceProfile(offset=(10.0, 20.0), times=(0.5,)),
    stiffness=StiffnessSchedule(values=(3000.0,)),
    eta=0.0,
    duration=1.0,
    dt=1e-4,
)


def _section2(ntd: NTDConfig) -> float:
    ctl = build(ImpedanceConfig(m=1.0, b=50.0, k=0.0, T=0.001, dt=1e-4, ntd=ntd))
    tr = simulate(SECTION2, ctl)
    return metrics.compute(
        tr.t, tr.fd_raw, tr.f_true, np.ones_like(tr.contact), tr.breakpoints
    ).overshoot


def test_section2_impedance_overshoot_matches_paper_and_closed_form():
    ov = _section2(NTDConfig(enabled=False))
    closed = second_order_overshoot(1.0, 50.0, 3000.0, 10.0)
    assert closed == pytest.approx(1.996, abs=1e-3)
    assert ov == pytest.approx(2.0, abs=0.1)
    assert ov == pytest.approx(closed, abs=0.05)


def test_section2_ntd_reduces_overshoot():
    assert _section2(NTDConfig(r=500.0, h=0.002)) <= 0.12
    assert _section2(NTDConfig(r=3000.0, h=0.05)) <= 1e-6  # "no overshoot"
    # trends of Figure 2: smaller r and larger h give less overshoot
    by_r = [_section2(NTDConfig(r=r, h=0.002)) for r in (500.0, 1000.0, 3000.0)]
    by_h = [_section2(NTDConfig(r=3000.0, h=h)) for h in (0.002, 0.01, 0.05)]
    assert by_r == sorted(by_r)
    assert by_h == sorted(by_h, reverse=True)


def _plane(duration: float, **kw) -> OneDConfig:
    return OneDConfig(duration=duration, dt=5e-5, record_every=20, **kw)


def test_steady_state_without_adaptation_equals_closed_form():
    # σ = 0, k_i = 0: k ê = k_p Δf and f = k_e (ê + η x_e) give
    # f = (k_e k_p f_d + k k_e η x_e) / (k + k_e k_p)
    cfg = _plane(6.0)
    ctl = PIDPAVICConfig(sigma=0.0, k_i=0.0, dt=cfg.dt)
    tr = simulate(cfg, build(ctl))
    ke, kp, k, fd = 1e4, ctl.k_p, ctl.k, 20.0
    eta_xe = cfg.eta * cfg.surface.gap
    expected = (ke * kp * fd + k * ke * eta_xe) / (k + ke * kp)
    assert expected != pytest.approx(fd, abs=0.1)  # the check is not trivial
    assert tr.f_true[-1] == pytest.approx(expected, abs=2e-3)


@pytest.mark.parametrize("kind", [PIDPAVICConfig, AICConfig, AVICConfig])
def test_adaptation_removes_steady_state_error_on_plane(kind):
    cfg = _plane(6.0)
    tr = simulate(cfg, build(kind(dt=cfg.dt)))
    err = np.abs(tr.f_true - tr.fd_raw)
    late = err[tr.t > 5.5].mean()
    mid = err[(tr.t > 1.5) & (tr.t < 2.0)].mean()
    assert late < 0.01
    assert late <= mid + 1e-12  # tends to zero


def test_pid_p_avic_table1_stays_bounded_for_10_s():
    cfg = _plane(10.0)
    tr = simulate(cfg, build(PIDPAVICConfig(dt=cfg.dt)))
    assert not tr.stop_reason
    assert np.all(np.isfinite(tr.e_hat))
    assert np.abs(tr.e_hat).max() < 0.05
    assert tr.f_true.max() < 25.0


def test_run_includes_approach_and_contact():
    cfg = _plane(2.0)
    tr = simulate(cfg, build(PIDPAVICConfig(dt=cfg.dt)))
    m = metrics.compute(tr.t, tr.fd_raw, tr.f_true, tr.contact)
    assert not tr.contact[0]
    assert tr.f_true[0] == 0.0
    assert 0.0 < m.t_first_contact < 0.5
    assert m.t_out_of_contact == 0.0
    assert m.overshoot < 1.0  # the paper's PID-P-AVIC: 0.32 N


def test_first_order_servo_lag_slows_contact():
    ideal = simulate(_plane(1.0), build(PIDPAVICConfig(dt=5e-5)))
    lag = simulate(
        _plane(1.0, servo=ServoConfig(kind="lag", tau=0.01)), build(PIDPAVICConfig(dt=5e-5))
    )
    t_ideal = ideal.t[np.argmax(ideal.contact)]
    t_lag = lag.t[np.argmax(lag.contact)]
    assert t_lag > t_ideal


def test_same_config_same_trace_bitwise():
    a = simulate(_plane(0.5), build(PIDPAVICConfig(dt=5e-5)))
    b = simulate(_plane(0.5), build(PIDPAVICConfig(dt=5e-5)))
    for name, col in a.columns().items():
        np.testing.assert_array_equal(col, b.columns()[name], err_msg=name)


def test_reset_makes_a_controller_reusable():
    ctl = build(PIDPAVICConfig(dt=5e-5))
    a = simulate(_plane(0.3), ctl)
    b = simulate(_plane(0.3), ctl)  # simulate resets it
    np.testing.assert_array_equal(a.f_true, b.f_true)


def test_record_has_internals():
    tr = simulate(_plane(1.0), build(PIDPAVICConfig(dt=5e-5)))
    for name in ("fd_smooth", "delta_b", "delta_k", "sigma", "integral", "gamma_b", "gamma_k"):
        assert name in tr.controller
    assert np.all(tr.controller["sigma"][1:] == 0.01)
    # Γ_b and Γ_k accumulate −σ k_p ΣΔf / (b or k): b Γ_b = k Γ_k
    np.testing.assert_allclose(120.0 * tr.controller["gamma_b"], 800.0 * tr.controller["gamma_k"])
    assert tr.fd_smooth[0] == 0.0
    assert tr.fd_smooth[-1] == pytest.approx(20.0, abs=1e-6)


# ---------------------------------------------------------------------------- bad configs


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"m": 0.0}, "m"),
        ({"m": -1.0}, "m"),
        ({"b": float("nan")}, "b"),
        ({"k": -5.0}, "k"),
        ({"T": 0.0}, "T"),
        ({"dt": -1e-3}, "dt"),
        ({"T": 0.005, "dt": 0.003}, "T"),  # not a whole multiple
        ({"k_p": "4"}, "k_p"),
        ({"sigma": 0.6}, "sigma"),  # beyond the Routh bound 0.505
        ({"allow_unstable": "yes"}, "allow_unstable"),
    ],
)
def test_bad_config_names_the_field(kwargs, field):
    with pytest.raises(ConfigError) as info:
        PIDPAVICConfig(**kwargs)
    assert info.value.field == field
    assert str(info.value).startswith(field)


def test_unstable_sigma_error_names_the_bounds_and_can_be_allowed():
    with pytest.raises(StabilityError, match=r"\(-6.25e-06, 0.50498\)"):
        PIDPAVICConfig(sigma=0.6)
    assert PIDPAVICConfig(sigma=0.6, allow_unstable=True).sigma == 0.6


def test_configs_are_frozen_and_keyword_only():
    cfg = PIDPAVICConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.sigma = 0.1  # type: ignore[misc]
    with pytest.raises(TypeError):
        PIDPAVICConfig(1.0)  # type: ignore[misc]


def test_controller_dt_must_match_model():
    with pytest.raises(ConfigError, match="dt"):
        simulate(_plane(0.1), build(PIDPAVICConfig(dt=1e-4)))
