"""ImpedanceController.step against a reference written from EQUATIONS.md, in the open loop.

The 1-D model runs the controller's per-dt law inlined (``simulate(fused=True)``), so these
tests drive ``step`` directly: a prescribed measured-force sequence goes in, and every
internal the controller reports is compared with a second implementation of the paper's
law written here from EQUATIONS.md sections 2-3 and the module's documented choices
(filter by scipy's ``cont2discrete`` instead of our matrix exponential, the NTD with
numpy's ``sign``). Tolerances: the same formulas in a different order (rel 1e-9).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal
from avic.controllers import (
    CONFIG_KINDS,
    NTD,
    AICConfig,
    AnfisRate,
    AVICConfig,
    ConstantRate,
    ImpedanceConfig,
    ImpedanceController,
    NTDConfig,
    PIDPANFISAVICConfig,
    PIDPAVICConfig,
    SigmaBounds,
    build,
    sigma_bounds,
    zoh_matrices,
)
from avic.controllers.anfis_rate import load_model
from avic.controllers.filter import ImpedanceFilter
from avic.core.config import deferring
from avic.core.errors import ConfigError, ModelFileError

LAMBDA = 1e-8  # EQUATIONS.md section 3


def _fhan(x1: float, x2: float, r: float, h: float) -> float:
    """Han's fhan, EQUATIONS.md section 2, with numpy's sign."""
    sign = np.sign

    def fsg(x: float, d: float) -> float:
        return float((sign(x + d) - sign(x - d)) / 2)

    d = r * h**2
    a0 = h * x2
    y = x1 + a0
    a1 = math.sqrt(d * (d + 8 * abs(y)))
    a2 = a0 + sign(y) * (a1 - d) / 2
    a = (a0 + y) * fsg(y, d) + a2 * (1 - fsg(y, d))
    return float(-r * (a / d) * fsg(a, d) - r * sign(a) * (1 - fsg(a, d)))


class Reference:
    """The law of EQUATIONS.md section 3 as the module documents its discretisation:
    NTD, Γ updates and σ every T; PID terms, integral and ZOH filter every dt."""

    def __init__(self, c: ImpedanceConfig, sigma: float, rate=None) -> None:
        self.c, self.sig = c, sigma
        self.rate = rate if rate is not None else (lambda df, dr: sigma)
        A = np.array([[0.0, 1.0], [-c.k / c.m, -c.b / c.m]])
        B = np.array([[0.0], [1.0 / c.m]])
        Ad, Bd, *_ = scipy.signal.cont2discrete((A, B, np.eye(2), np.zeros((2, 1))), c.dt)
        self.Ad, self.Bd = Ad, Bd[:, 0]
        self.n = round(c.T / c.dt)
        self.g = c.law_gain
        self.alpha = (
            1 - math.exp(-2 * math.pi * c.derivative_cutoff * c.dt) if c.derivative_cutoff else 1.0
        )

    def run(self, fd: np.ndarray, fe: np.ndarray, e0: float) -> dict[str, np.ndarray]:
        c = self.c
        x = np.array([e0, 0.0])
        v1 = v2 = 0.0
        gb = gk = 0.0
        sig_prev = df_prev = 0.0
        fd_prev = fd_s = fd_dot = comp = sigma = 0.0
        dr = 0.0
        integral = 0.0
        fe_prev = fe[0]
        fe_dot = 0.0
        out: dict[str, list[float]] = {k: [] for k in ("e", "e_dot", "u", "delta_f", "integral",
                                                          "fd_smooth", "fd_dot", "sigma",
                                                          "gamma_b", "gamma_k", "delta_r")}  # fmt: skip
        for i, (f_d, f_e) in enumerate(zip(fd, fe, strict=True)):
            if i % self.n == 0:  # the adaptation instant
                first = i == 0
                if c.ntd.enabled:
                    fd_s, fd_dot = v1, v2
                    fh = _fhan(v1 - f_d, v2, c.ntd.r, c.ntd.h)
                    v1, v2 = v1 + c.T * v2, v2 + c.T * fh
                else:
                    fd_dot = 0.0 if first else (f_d - fd_prev) / c.T
                    fd_prev, fd_s = f_d, f_d
                df_T = fd_s - f_e
                dr = 0.0 if first else (df_T - df_prev) / c.T
                # Γ(t) = Γ(t − T) − σ g Δf(t − T) / b   (and / k)
                if c.ADAPT_DAMPING:
                    gb -= sig_prev * self.g * df_prev / c.b
                if c.ADAPT_STIFFNESS:
                    gk -= sig_prev * self.g * df_prev / c.k
                comp = c.b * gb + c.k * gk
                sigma = self.rate(df_T, dr)
                sig_prev, df_prev = sigma, df_T
            fe_dot += self.alpha * ((f_e - fe_prev) / c.dt - fe_dot)
            fe_prev = f_e
            df = fd_s - f_e
            u = c.k_p * df + c.k_i * integral + c.k_d * (fd_dot - fe_dot) - comp
            integral += df * c.dt
            x = self.Ad @ x + self.Bd * u
            for k, v in (("e", x[0]), ("e_dot", x[1]), ("u", u), ("delta_f", df),
                         ("integral", integral), ("fd_smooth", fd_s), ("fd_dot", fd_dot),
                         ("sigma", sigma), ("gamma_b", gb), ("gamma_k", gk),
                         ("delta_r", dr)):  # fmt: skip
                out[k].append(float(v))
        return {k: np.array(v) for k, v in out.items()}


def _drive(ctl: ImpedanceController, fd: np.ndarray, fe: np.ndarray, e0: float):
    ctl.reset(e0=e0)
    names = ("e", "e_dot", "u", "delta_f", "integral", "fd_smooth", "fd_dot", "sigma",
             "gamma_b", "gamma_k", "delta_r")  # fmt: skip
    out: dict[str, list[float]] = {k: [] for k in names}
    ret = []
    for f_d, f_e in zip(fd, fe, strict=True):
        ret.append(ctl.step(float(f_d), float(f_e)))
        for k in names:
            out[k].append(getattr(ctl, k))
    res = {k: np.array(v) for k, v in out.items()}
    np.testing.assert_array_equal(np.array(ret), res["e"])  # step returns the filter state
    return res


def _signals(n: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """A desired force with a step and a measured force that rises, rings and is noisy."""
    t = np.arange(n) * dt
    fd = np.where(t < 0.004, 20.0, 26.0) + 2.0 * np.sin(40 * t)
    rng = np.random.default_rng(7)
    fe = np.clip(30.0 * (1 - np.exp(-t / 0.003)) + 3 * np.sin(900 * t), 0, None)
    return fd, fe + 0.2 * rng.standard_normal(n)


CASES = [
    ImpedanceConfig(T=0.001, dt=1e-4, ntd=NTDConfig(enabled=False)),
    ImpedanceConfig(m=2.0, b=70.0, k=300.0, k_p=1.5, k_i=3.0, k_d=0.01, T=0.001, dt=2.5e-4),
    AICConfig(sigma=0.05, T=0.001, dt=1e-4, ntd=NTDConfig(enabled=False)),
    AVICConfig(sigma=0.03, T=0.0005, dt=1e-4),
    PIDPAVICConfig(sigma=0.02, T=0.001, dt=1e-4, ntd=NTDConfig(r=3500.0, h=0.003)),
    ImpedanceConfig(k_d=0.01, T=0.001, dt=1e-4, derivative_cutoff=0.5),  # below 1 Hz
    PIDPAVICConfig(
        sigma=0.1,
        k_p=3.0,
        k_i=2.0,
        k_d=0.5,
        b=90.0,
        k=500.0,
        T=0.001,
        dt=2e-4,
        derivative_cutoff=200.0,
        ntd=NTDConfig(enabled=False),
    ),
]


@pytest.mark.parametrize("cfg", CASES, ids=lambda c: c.KIND)
def test_step_follows_the_paper_law(cfg: ImpedanceConfig) -> None:
    fd, fe = _signals(120, cfg.dt)
    sigma = getattr(cfg, "sigma", 0.0)
    got = _drive(build(cfg), fd, fe, e0=-0.002)
    exp = Reference(cfg, sigma).run(fd, fe, e0=-0.002)
    for k in exp:
        # rel 1e-9: the same law, another discretisation routine and summation order
        scale = max(1.0, float(np.abs(exp[k]).max()))
        np.testing.assert_allclose(got[k], exp[k], rtol=1e-9, atol=1e-12 * scale, err_msg=k)
    if sigma:  # the adaptive terms really moved (the comparison is not 0 == 0)
        assert np.abs(exp["gamma_b"]).max() > 0
    assert np.ptp(exp["e"]) > 1e-6


def test_logged_delta_b_delta_k_follow_eq5() -> None:
    cfg = PIDPAVICConfig(sigma=0.05, T=0.001, dt=1e-4, ntd=NTDConfig(enabled=False))
    ctl = build(cfg)
    fd, fe = _signals(60, cfg.dt)
    _drive(ctl, fd, fe, e0=0.001)
    assert ctl.gamma_b != 0.0
    assert ctl.gamma_k != 0.0
    assert ctl.delta_b == pytest.approx(cfg.b * ctl.gamma_b / (ctl.e_dot + LAMBDA), rel=1e-12)
    assert ctl.delta_k == pytest.approx(cfg.k * ctl.gamma_k / (ctl.e + LAMBDA), rel=1e-12)
    rec = dict(zip(ctl.RECORD_FIELDS, ctl.record(), strict=True))
    assert rec["delta_b"] == ctl.delta_b
    assert rec["u"] == ctl.u
    assert rec["sigma"] == 0.05


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_speed_cap_limits_the_motion_and_holds_integral_and_adaptation(sign: float) -> None:
    # from rest, u = k_p Δf = ±80 N on m = 1 kg: the first step reaches |ê̇| = 80 dt =
    # 8 mm/s but moves only 4e-7 m, so a 5.3 mm/s cap binds first on the velocity alone
    vmax = 0.008 / 1.5
    cfg = PIDPAVICConfig(sigma=0.05, T=0.001, dt=1e-4, max_rate=vmax,
                         ntd=NTDConfig(enabled=False))  # fmt: skip
    fd, fe = (20.0, 0.0) if sign > 0 else (0.0, 20.0)
    ctl = build(cfg)
    ctl.reset(e0=-0.01)
    e_prev, integral_prev = ctl.e, ctl.integral
    for _ in range(40):
        e = ctl.step(fd, fe)
        assert abs(e - e_prev) <= vmax * cfg.dt * (1 + 1e-12)
        assert abs(ctl.e_dot) <= vmax * (1 + 1e-12)
        assert ctl.e_dot * sign > 0
        assert (e - e_prev) * sign > 0  # it moves the way the force pushes it
        assert ctl.integral == integral_prev  # capped at every step: conditional integration
        e_prev, integral_prev = e, ctl.integral
        # every step of the past periods was capped: Γ stays frozen (anti-windup)
        assert ctl.gamma_b == 0.0
        assert ctl.gamma_k == 0.0
    assert ctl.e_dot == pytest.approx(sign * vmax, rel=1e-12)
    free = build(cfg.replace(max_rate=0.0))
    free.reset(e0=-0.01)
    for _ in range(40):
        free.step(fd, fe)
    assert abs(free.e + 0.01) > 10 * abs(ctl.e + 0.01)  # the cap did something
    assert free.integral == pytest.approx(sign * 20.0 * 40 * cfg.dt, rel=1e-12)
    assert free.gamma_b != 0.0


def test_adaptation_resumes_once_the_cap_releases() -> None:
    # 100 steps of Δf = 20 N from rest: k_p Δf = 80 N on m = 1 kg reaches the 0.05 m/s cap
    # within a few steps, so every period holds a capped step and Γ stays frozen. Then
    # Δf = 1 N: u = 4 N and the filter slows below the cap, the periods run free again
    # and the law moves Γ again: Γ(t) = Γ(t − T) − σ g Δf(t − T) / (b or k) < 0 for Δf > 0
    # (later the growing compensation drives it back to the cap: both phases are counted)
    vmax = 0.05
    cfg = PIDPAVICConfig(sigma=0.05, T=0.001, dt=1e-4, max_rate=vmax, k_d=0.0,
                         ntd=NTDConfig(enabled=False))  # fmt: skip
    ctl = build(cfg)
    ctl.reset(e0=0.0)
    capped = 0
    for _ in range(100):
        integral = ctl.integral
        ctl.step(20.0, 0.0)
        capped += ctl.integral == integral
    assert capped > 90
    assert (ctl.gamma_b, ctl.gamma_k) == (0.0, 0.0)
    free = 0
    for _ in range(300):
        integral = ctl.integral
        ctl.step(20.0, 19.0)
        free += ctl.integral != integral and abs(ctl.e_dot) < 0.999 * vmax
    assert 50 < free < 250  # both free and capped steps in this phase
    assert ctl.gamma_b < 0.0
    assert ctl.gamma_k < 0.0


def test_the_period_check_is_the_scenarios_while_deferred() -> None:
    # T = 1.5 dt is not a whole number of loop periods: refused on its own; inside a
    # scenario being built (avic.scenario) the check is left to the level's loop period
    with pytest.raises(ConfigError, match="whole multiple of dt") as err:
        PIDPAVICConfig(T=0.0015, dt=0.001)
    assert err.value.field == "T"
    with deferring("loop_period"):
        assert PIDPAVICConfig(T=0.0015, dt=0.001).T == 0.0015
    with deferring("another_check"), pytest.raises(ConfigError, match="whole multiple"):
        PIDPAVICConfig(T=0.0015, dt=0.001)
    cfg = PIDPAVICConfig(sigma=0.05)
    assert build(cfg).config is cfg  # the controller keeps the config it was built from


def test_a_cap_never_reached_changes_nothing() -> None:
    cfg = PIDPAVICConfig(sigma=0.05, k_d=0.0, T=0.001, dt=1e-4, ntd=NTDConfig(enabled=False))
    fd, fe = _signals(100, cfg.dt)
    a = _drive(build(cfg), fd, fe, e0=-0.001)
    b = _drive(build(cfg.replace(max_rate=10.0)), fd, fe, e0=-0.001)
    assert np.abs(a["e_dot"]).max() < 1.0
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)  # same operations


def test_the_rate_source_gets_the_sampled_error_and_its_rate() -> None:
    calls: list[tuple[float, float]] = []

    class Rate:
        def reset(self) -> None:
            calls.clear()

        def __call__(self, delta_f: float, delta_r: float) -> float:
            calls.append((delta_f, delta_r))
            return 1e-3 * abs(delta_f) + 1e-5 * abs(delta_r)

    cfg = PIDPAVICConfig(sigma=0.01, T=0.001, dt=1e-4, ntd=NTDConfig(enabled=False))
    fd, fe = _signals(100, cfg.dt)
    ctl = ImpedanceController(cfg, rate=Rate())
    assert isinstance(ctl.rate, Rate)  # the given source, not the config's
    got = _drive(ctl, fd, fe, e0=-0.002)
    seen = list(calls)
    exp = Reference(cfg, 0.0, rate=Rate()).run(fd, fe, e0=-0.002)
    for k in exp:
        scale = max(1.0, float(np.abs(exp[k]).max()))
        np.testing.assert_allclose(got[k], exp[k], rtol=1e-9, atol=1e-12 * scale, err_msg=k)
    calls[:] = seen
    assert len(calls) == 10  # once per T
    df0 = fd[0] - fe[0]
    assert calls[0] == (pytest.approx(df0, rel=1e-12), 0.0)  # no rate at the first instant
    df1 = fd[10] - fe[10]
    assert calls[1][1] == pytest.approx((df1 - df0) / cfg.T, rel=1e-9)


def test_config_checks_name_the_field() -> None:
    with pytest.raises(
        ConfigError, match=r"^T: T = 0\.005 s must be a whole multiple of dt = 0\.0003 s$"
    ) as e:
        ImpedanceConfig(T=0.005, dt=3e-4)
    assert e.value.field == "T"
    ImpedanceConfig(T=0.005, dt=0.005 / (100 + 5e-5))  # within 1e-6 of a whole multiple
    with pytest.raises(ConfigError, match="whole multiple"):
        ImpedanceConfig(T=0.005, dt=0.005 / (100 + 5e-3))
    with pytest.raises(
        ConfigError, match=r"^k: must be > 0 when stiffness is adapted \(Γ_k divides by k\)$"
    ) as e:
        AICConfig(k=0.0)
    assert e.value.field == "k"
    with pytest.raises(
        ConfigError, match=r"^b: must be > 0 when damping is adapted \(Γ_b divides by b\)$"
    ) as e:
        AVICConfig(b=0.0)
    assert e.value.field == "b"
    AICConfig(k=0.5, b=0.5, allow_unstable=True)  # small but positive: fine
    ImpedanceConfig(b=0.0, k=0.0)  # nothing adapted: nothing divides
    ctl = build(ImpedanceConfig(b=0.0, k=0.0, ntd=NTDConfig(enabled=False)))
    assert ctl.step(20.0, 0.0) > 0.0


def test_reset_restores_the_initial_state() -> None:
    cfg = PIDPAVICConfig(sigma=0.05, T=0.001, dt=1e-4)
    ctl = build(cfg)
    fd, fe = _signals(80, cfg.dt)
    first = _drive(ctl, fd, fe, e0=0.003)
    second = _drive(ctl, fd, fe, e0=0.003)  # _drive resets: the same run again
    for k in first:
        np.testing.assert_array_equal(first[k], second[k], err_msg=k)  # same ops, same order
    ctl.reset(e0=0.004)
    assert (ctl.e, ctl.e_dot, ctl.integral, ctl.gamma_b, ctl.gamma_k, ctl.u) == (
        0.004, 0.0, 0.0, 0.0, 0.0, 0.0)  # fmt: skip
    assert (ctl.fd_smooth, ctl.fd_dot, ctl.delta_f, ctl.sigma, ctl.compensation) == (0, 0, 0, 0, 0)
    assert ctl.delta_r == 0.0
    ctl.reset()
    assert (ctl.e, ctl.e_dot) == (0.0, 0.0)  # the default start: on the reference surface


def test_registry_is_the_documented_list() -> None:
    # written here, not read from the code: a missing or renamed controller fails
    assert {
        "impedance": ImpedanceConfig,
        "aic": AICConfig,
        "avic": AVICConfig,
        "pid_p_avic": PIDPAVICConfig,
        "pid_p_anfis_avic": PIDPANFISAVICConfig,
    } == CONFIG_KINDS
    # the variants' table in avic.controllers.impedance: what is adapted, and g
    table = {
        ImpedanceConfig: (False, False, 0),
        AICConfig: (True, True, 2),
        AVICConfig: (True, False, 1),
        PIDPAVICConfig: (True, True, 2),
        PIDPANFISAVICConfig: (True, True, 2),
    }
    for cls, (damp, stiff, n) in table.items():
        c = cls()
        assert (c.ADAPT_DAMPING, c.ADAPT_STIFFNESS, c.n_adapt) == (damp, stiff, n), cls
    assert AICConfig(k_p=3.0).law_gain == 1.0
    assert AVICConfig().k == 0.0  # Duan 2018
    assert PIDPAVICConfig(k_p=3.0).law_gain == 3.0
    assert (PIDPAVICConfig().k_p, PIDPAVICConfig().k_i, PIDPAVICConfig().k_d) == (4.0, 0.01, 2.0)


def test_rate_sources() -> None:
    r = ConstantRate(0.25)
    r.reset()
    assert r(3.0, -7.0) == 0.25
    assert isinstance(ImpedanceConfig().rate_source(), ConstantRate)
    assert ImpedanceConfig().rate_source()(1.0, 1.0) == 0.0
    assert PIDPAVICConfig(sigma=0.02).rate_source()(1.0, 1.0) == 0.02


def test_anfis_rate_saturates_inputs_and_clips_output() -> None:
    model = load_model("builtin")
    (f_lo, f_hi), (r_lo, r_hi) = model.input_ranges
    src = AnfisRate(model, lo=0.0, hi=1.0)
    # inputs beyond the training domain are saturated to its edges
    for f, r in ((f_hi * 5, r_hi * 5), (f_lo * 5, r_lo * 5), (f_hi * 5, r_lo * 3)):
        edge_f, edge_r = min(max(f, f_lo), f_hi), min(max(r, r_lo), r_hi)
        assert src(f, r) == pytest.approx(min(max(model.evaluate(edge_f, edge_r), 0.0), 1.0))
    mid = model.evaluate(0.0, 0.0)
    narrow = AnfisRate(model, lo=mid + 0.01, hi=mid + 0.02)
    assert narrow(0.0, 0.0) == mid + 0.01
    narrow = AnfisRate(model, lo=mid - 0.02, hi=mid - 0.01)
    assert narrow(0.0, 0.0) == mid - 0.01
    cfg = PIDPANFISAVICConfig(sigma_max=0.2)
    rs = cfg.rate_source()
    assert isinstance(rs, AnfisRate)
    bnd = cfg.bounds(cfg.k_e_design)
    assert rs.lo == max(0.0, bnd.lo)
    assert rs.hi == pytest.approx(min(0.2, bnd.hi), rel=1e-8)
    assert rs.hi < bnd.hi or rs.hi == 0.2


def test_anfis_rate_needs_two_inputs() -> None:
    class OneInput:
        n_inputs = 1

    with pytest.raises(ModelFileError, match="2 inputs"):
        AnfisRate(OneInput(), 0.0, 1.0)  # type: ignore[arg-type]


# ----------------------------------------------------------------------------------------
# the filter and the σ bounds with parameters where a wrong formula shows (m ≠ 1, g ≠ k_p)


@pytest.mark.parametrize(("m", "b", "k", "dt"), [(2.5, 30.0, 400.0, 0.003), (0.4, 3.0, 0.0, 0.01)])
def test_zoh_matches_scipy_for_any_mass(m: float, b: float, k: float, dt: float) -> None:
    A = np.array([[0.0, 1.0], [-k / m, -b / m]])
    B = np.array([[0.0], [1.0 / m]])
    Ad_ref, Bd_ref, *_ = scipy.signal.cont2discrete((A, B, np.eye(2), np.zeros((2, 1))), dt, "zoh")
    Ad, Bd = zoh_matrices(m, b, k, dt)
    # atol 1e-13: two matrix-exponential routines
    np.testing.assert_allclose(Ad, Ad_ref, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(Bd, Bd_ref[:, 0], rtol=1e-12, atol=1e-13)
    flt = ImpedanceFilter(m, b, k, dt)
    flt.reset(0.01, -0.2)
    x = Ad_ref @ np.array([0.01, -0.2]) + Bd_ref[:, 0] * 3.0
    assert flt.step(3.0) == pytest.approx(x[0], rel=1e-12)
    assert flt.e_dot == pytest.approx(x[1], rel=1e-12)
    flt.reset()
    assert (flt.e, flt.e_dot) == (0.0, 0.0)


def _cubic_bounds(m, b, k, kp, ki, kd, ke, T, g, n):
    """σ interval from the Routh array of EQUATIONS.md section 4's cubic, G = n σ g k_e."""
    c = n * g * ke
    a3, a2 = T * m, (b + ke * kd) * T
    # a1 = (ke kp + k) T − c σ T > 0 ;  a0 = T ke ki + c σ > 0 ;  a2 a1 > a3 a0
    hi_a1 = (ke * kp + k) / c
    lo = -T * ke * ki / c
    # a2 ((ke kp + k) T − c σ T) > a3 (T ke ki + c σ)  <=>  σ < [a2 (ke kp + k) T − a3 T ke ki] / [c (a2 T + a3)]
    hi_routh = (a2 * (ke * kp + k) * T - a3 * T * ke * ki) / (c * (a2 * T + a3))
    return lo, hi_routh, hi_a1


def test_sigma_bounds_with_another_law_gain_and_one_adapted_term() -> None:
    args = {
        "m": 2.0,
        "b": 60.0,
        "k": 300.0,
        "k_p": 3.0,
        "k_i": 0.5,
        "k_d": 0.4,
        "k_e": 5000.0,
        "T": 0.002,
    }
    for g, n in ((1.0, 1), (1.0, 2), (2.5, 1)):
        bnd = sigma_bounds(**args, law_gain=g, n_adapt=n)
        lo, hi_r, hi_a1 = _cubic_bounds(2.0, 60.0, 300.0, 3.0, 0.5, 0.4, 5000.0, 0.002, g, n)
        assert (bnd.lo, bnd.hi_routh, bnd.hi_a1) == pytest.approx((lo, hi_r, hi_a1), rel=1e-12)
        assert bnd.hi == min(hi_r, hi_a1)
    # the default law gain is k_p (PID-P)
    assert sigma_bounds(**args).hi_routh == pytest.approx(
        _cubic_bounds(2.0, 60.0, 300.0, 3.0, 0.5, 0.4, 5000.0, 0.002, 3.0, 2)[1], rel=1e-12)  # fmt: skip
    # AVIC/AIC: g = 1, through the configs
    aic = AICConfig(k_p=3.0)
    assert aic.bounds(5000.0).hi_a1 == pytest.approx(
        (5000.0 * 3.0 + aic.k) / (2 * 5000.0), rel=1e-12
    )


def test_sigma_bounds_without_adaptation_and_small_gain() -> None:
    args = {"m": 1.0, "b": 120.0, "k": 800.0, "k_p": 1.0, "k_i": 0.0, "k_d": 0.0, "T": 0.005}
    free = sigma_bounds(**args, k_e=1e4, n_adapt=0)  # nothing adapted: no constraint
    assert (free.lo, free.hi, free.hi_routh, free.hi_a1) == (
        -math.inf,
        math.inf,
        math.inf,
        math.inf,
    )
    assert free.contains(1e6)
    assert free.contains(-1e6)
    assert ImpedanceConfig().bounds(1e4).hi == math.inf
    small = sigma_bounds(**args, k_e=0.25, law_gain=1.0, n_adapt=2)  # G = 0.5 σ: finite
    assert small.hi_a1 == pytest.approx((0.25 + 800.0) / 0.5, rel=1e-12)
    assert small.lo == 0.0


def test_sigma_interval_is_open() -> None:
    bnd = SigmaBounds(lo=-0.1, hi=0.5, hi_routh=0.5, hi_a1=0.6)
    assert bnd.contains(0.0)
    assert bnd.contains(0.4999)
    assert not bnd.contains(-0.1)
    assert not bnd.contains(0.5)
    assert not bnd.contains(0.7)
    assert not bnd.contains(-0.2)
    assert str(bnd) == "(-0.1, 0.5)"


def test_model_files_are_reloaded_when_they_change(tmp_path) -> None:
    import os

    path = tmp_path / "sigma.json"
    base = load_model("builtin")
    base.save(path)
    first = load_model(str(path))
    assert first == base
    assert load_model(str(path)) is first  # cached while the file is unchanged
    changed = base.with_consequents(np.asarray(base.consequents) * 0.5)
    changed.save(path)
    st = path.stat()
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))  # a later modification
    second = load_model(str(path))
    assert second == changed
    assert second != first
    with pytest.raises(ModelFileError):
        load_model(str(tmp_path / "missing.json"))


def test_anfis_config_model_file_and_routh_margin(tmp_path) -> None:
    with pytest.raises(ConfigError, match=r"no such file: .*nope\.json") as e:
        PIDPANFISAVICConfig(model=str(tmp_path / "nope.json"))
    assert e.value.field == "model"
    # σ_max above the Routh bound: the clip stays a hair (1e-9 relative) inside the bound
    cfg = PIDPANFISAVICConfig(sigma_max=10.0)
    bnd = cfg.bounds(cfg.k_e_design)
    rs = cfg.rate_source()
    assert rs.hi < bnd.hi
    assert rs.hi == pytest.approx(bnd.hi * (1 - 1e-9), rel=1e-13)
    assert rs.model is load_model("builtin")


def test_ntd_reset_sets_its_state() -> None:
    ntd = NTD(r=3500.0, h=0.007, T=0.005)
    ntd.step(20.0)
    ntd.step(20.0)
    assert (ntd.v1, ntd.v2) != (0.0, 0.0)
    ntd.reset()
    assert (ntd.v1, ntd.v2) == (0.0, 0.0)
    ntd.reset(3.0, -4.0)
    assert ntd.step(20.0) == (3.0, -4.0)  # the state at sample k, then it advances
    assert ntd.v1 == pytest.approx(3.0 + 0.005 * -4.0, rel=1e-15)
