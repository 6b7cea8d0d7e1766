"""Position-based impedance force controllers: fixed, AIC, AVIC and PID-P-AVIC.

All controllers share one law (docs/equations.md section 3, paper Eqs. 4-6):

    m ê̈ + b ê̇ + k ê = k_p Δf + k_i ∫Δf dt + k_d Δḟ − (b Γ_b + k Γ_k)
    Γ_b(t) = Γ_b(t − T) − σ g Δf(t − T) / b     (if damping is adapted)
    Γ_k(t) = Γ_k(t − T) − σ g Δf(t − T) / k     (if stiffness is adapted)

with Δf = f_d − f_e [N] (f_d smoothed by the NTD when it is on). ``b Γ_b + k Γ_k`` is the
paper's Δb ê̇ + Δk ê (Δb = b Γ_b/(ê̇ + λ), Δk = k Γ_k/(ê + λ)): the paper's own expansion
(Eq. 6) writes the adaptive terms this way, and it keeps the filter linear (the division by
ê̇ + λ, with λ = 1e-8, is never taken in the loop; Δb and Δk are reported for logging).

How the variants differ (the paper describes the baselines only in words; see
docs/paper-choices.md):

=================  =========================  =========  ===========================
kind               adapted                    g          force law u
=================  =========================  =========  ===========================
impedance          nothing                    -          k_p Δf (k_p = 1)
aic                damping and stiffness      1          Δf
avic               damping (k = 0, Duan 2018) 1          Δf
pid_p_avic         damping and stiffness      k_p        k_p Δf + k_i ∫Δf + k_d Δḟ
=================  =========================  =========  ===========================

Two rates. The loop runs every ``dt`` [s] (the force-sensor/servo rate): the PID terms, the
integral and the filter (exact ZOH, :mod:`avic.controllers.filter`). The NTD, the adaptive law
and the update-rate source step every ``T`` [s] (the paper's sampling time). With Table 1's
gains the closed loop has a pole near −(b + k_e k_d)/m ≈ −2·10⁴ s⁻¹, so the loop itself must
be closed much faster than T = 5 ms (the paper's Simulink loop is continuous); the 1-D model
defaults to dt = T/100.

The derivative Δḟ = ḟ_d − ḟ_e uses the NTD's v2 for ḟ_d (or the backward difference of the
raw f_d over T without the NTD) and the backward difference of f_e over dt, optionally
low-passed (``derivative_cutoff``), which a noisy sensor needs.
"""

from __future__ import annotations

import math
import operator
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from avic.controllers.arith import ROWS, SCALAR, Ops
from avic.controllers.base import OneDLoop, OneDPlan
from avic.controllers.filter import ImpedanceFilter
from avic.controllers.ntd import NTD, NTDConfig
from avic.controllers.rate import ConstantRate, RateSource
from avic.controllers.registry import ControllerConfig
from avic.controllers.stability import SigmaBounds, sigma_bounds
from avic.core.config import deferred, param
from avic.core.errors import ConfigError, StabilityError
from numpy.typing import NDArray

LAMBDA = 1e-8  # λ of Eq. 5: keeps the Δb, Δk denominators off zero (logging only)


def delta_b_of(b: Any, gamma_b: Any, e_dot: Any) -> Any:
    """Δb = b Γ_b / (ê̇ + λ) [N s/m], as the paper defines it (floats or arrays)."""
    return b * gamma_b / (e_dot + LAMBDA)


def delta_k_of(k: Any, gamma_k: Any, e: Any) -> Any:
    """Δk = k Γ_k / (ê + λ) [N/m] (floats or arrays)."""
    return k * gamma_k / (e + LAMBDA)


@dataclass(frozen=True, kw_only=True)
class ImpedanceConfig(ControllerConfig):
    """Fixed position-based impedance: m ê̈ + b ê̇ + k ê = k_p Δf (Table 1 impedance)."""

    KIND: ClassVar[str] = "impedance"
    ADAPT_DAMPING: ClassVar[bool] = False
    ADAPT_STIFFNESS: ClassVar[bool] = False

    # upper bounds keep every derived number (ZOH matrices, Routh bounds) finite
    m: float = param(1.0, lo=0.0, lo_open=True, hi=1e6, unit="kg", doc="impedance mass m")
    b: float = param(120.0, lo=0.0, hi=1e9, unit="N s/m", doc="impedance damping b")
    k: float = param(800.0, lo=0.0, hi=1e9, unit="N/m", doc="impedance stiffness k")
    k_p: float = param(
        1.0, lo=0.0, lo_open=True, hi=1e4, doc="proportional gain on the force error"
    )
    k_i: float = param(0.0, lo=0.0, hi=1e6, unit="1/s", doc="integral gain on the force error")
    k_d: float = param(0.0, lo=0.0, hi=1e3, unit="s", doc="derivative gain on the force error")
    T: float = param(0.005, lo=1e-5, hi=1.0, unit="s", doc="adaptation and NTD period T")
    dt: float = param(
        5e-5, lo=1e-7, hi=1.0, unit="s",
        doc="loop period (T a whole multiple); in a scenario the level sets it (oned.dt, "
        "arm.control_dt): refused there",
    )  # fmt: skip
    derivative_cutoff: float = param(
        0.0, lo=0.0, hi=1e6, unit="Hz", doc="low-pass on the measured-force derivative; 0 = off"
    )
    max_rate: float = param(
        0.0,
        lo=0.0,
        hi=10.0,
        unit="m/s",
        doc="cap on |dê/dt|, the speed of the commanded motion along the normal (approach "
        "speed on a real arm); 0 = no cap",
    )
    ntd: NTDConfig = param(default_factory=NTDConfig, doc="tracking differentiator")

    def check(self) -> None:
        ratio = self.T / self.dt
        # in a scenario, T is checked against the level's loop period (avic.scenario)
        if abs(ratio - round(ratio)) > 1e-6 * ratio and not deferred("loop_period"):
            raise ConfigError(
                f"T = {self.T:g} s must be a whole multiple of dt = {self.dt:g} s", field="T"
            )
        if self.ADAPT_STIFFNESS and self.k <= 0.0:
            raise ConfigError("must be > 0 when stiffness is adapted (Γ_k divides by k)", field="k")
        if self.ADAPT_DAMPING and self.b <= 0.0:
            raise ConfigError("must be > 0 when damping is adapted (Γ_b divides by b)", field="b")

    # -- what distinguishes the variants -------------------------------------------------
    @property
    def law_gain(self) -> float:
        """g in the Γ updates: 1 for the baselines, k_p for PID-P ("P at the update rate")."""
        return 1.0

    @property
    def n_adapt(self) -> int:
        """Number of adapted impedance terms."""
        return int(self.ADAPT_DAMPING) + int(self.ADAPT_STIFFNESS)

    def bounds(self, k_e: float) -> SigmaBounds:
        """Routh-Hurwitz interval of σ for environment stiffness ``k_e`` [N/m]."""
        return sigma_bounds(
            m=self.m, b=self.b, k=self.k, k_p=self.k_p, k_i=self.k_i, k_d=self.k_d,
            k_e=k_e, T=self.T, law_gain=self.law_gain, n_adapt=self.n_adapt,
        )  # fmt: skip

    def rate_source(self) -> RateSource:
        """The σ source (a constant 0 for the fixed impedance)."""
        return ConstantRate(0.0)


@dataclass(frozen=True, kw_only=True)
class _AdaptiveConfig(ImpedanceConfig):
    """Adds a fixed update rate σ checked against the Routh-Hurwitz bounds."""

    sigma: float = param(0.01, lo=-1.0, hi=10.0, doc="fixed update rate σ")
    k_e_design: float = param(
        10000.0,
        lo=0.0,
        lo_open=True,
        hi=1e9,
        unit="N/m",
        doc="environment stiffness for the σ bound",
    )
    allow_unstable: bool = param(False, doc="accept σ outside the Routh bounds (studies)")

    def check(self) -> None:
        super().check()
        self.check_sigma(self.sigma)

    def check_sigma(self, sigma: float) -> None:
        """Raise :class:`StabilityError` if ``sigma`` is outside the bounds (unless allowed)."""
        # σ = 0 switches adaptation off; the Routh array then has a root at s = 0 that
        # belongs to the Γ accumulator, which no longer moves: allowed.
        if self.allow_unstable or sigma == 0.0:
            return
        bnd = self.bounds(self.k_e_design)
        if not bnd.contains(sigma):
            raise StabilityError(
                f"{sigma:g} is outside the Routh-Hurwitz bounds {bnd} for k_e_design = "
                f"{self.k_e_design:g} N/m; set allow_unstable = true to run it anyway",
                field="sigma",
            )

    def rate_source(self) -> RateSource:
        return ConstantRate(self.sigma)


@dataclass(frozen=True, kw_only=True)
class AICConfig(_AdaptiveConfig):
    """AIC (ref. 25, Song 2022 as the paper describes it): damping and stiffness adapted
    by a fixed law on a conventional impedance, u = Δf."""

    KIND: ClassVar[str] = "aic"
    ADAPT_DAMPING: ClassVar[bool] = True
    ADAPT_STIFFNESS: ClassVar[bool] = True

    ntd: NTDConfig = param(
        default_factory=lambda: NTDConfig(enabled=False),
        doc="tracking differentiator (off: ref. 25 has none; the NTD is the paper's own)",
    )


@dataclass(frozen=True, kw_only=True)
class AVICConfig(_AdaptiveConfig):
    """AVIC (ref. 22, Duan 2018): damping adapted by a fixed law; k = 0 as in Duan."""

    KIND: ClassVar[str] = "avic"
    ADAPT_DAMPING: ClassVar[bool] = True

    k: float = param(0.0, lo=0.0, hi=1e9, unit="N/m", doc="impedance stiffness k (Duan: 0)")
    ntd: NTDConfig = param(
        default_factory=lambda: NTDConfig(enabled=False),
        doc="tracking differentiator (off: ref. 22 has none; the NTD is the paper's own)",
    )


@dataclass(frozen=True, kw_only=True)
class PIDPAVICConfig(_AdaptiveConfig):
    """PID-P-AVIC (section 3): PID on the force error and P at the update rate, fixed σ."""

    KIND: ClassVar[str] = "pid_p_avic"
    ADAPT_DAMPING: ClassVar[bool] = True
    ADAPT_STIFFNESS: ClassVar[bool] = True

    k_p: float = param(4.0, lo=0.0, lo_open=True, hi=1e4, doc="proportional gain k_p")
    k_i: float = param(0.01, lo=0.0, hi=1e6, unit="1/s", doc="integral gain k_i")
    k_d: float = param(2.0, lo=0.0, hi=1e3, unit="s", doc="derivative gain k_d")

    @property
    def law_gain(self) -> float:
        return self.k_p


class ImpedanceController:
    """The stateful controller: ``reset()``, then ``step(f_d, f_e) -> ê`` every ``dt``.

    Internals after each step, for logging (plain attributes or cheap properties):
    ``fd_smooth`` [N], ``fd_dot`` [N/s], ``delta_f`` [N], ``sigma`` [-], ``gamma_b``,
    ``gamma_k`` [m/s, m], ``delta_b`` [N s/m], ``delta_k`` [N/m], ``integral`` [N s],
    ``u`` [N], ``e`` [m], ``e_dot`` [m/s].
    """

    RECORD_FIELDS: ClassVar[tuple[str, ...]] = (
        "fd_smooth", "fd_dot", "delta_f", "sigma", "gamma_b", "gamma_k",
        "delta_b", "delta_k", "integral", "u",
    )  # fmt: skip

    # the state (reset_state): floats here, (N,) rows in an ImpedanceBatch
    fd_smooth: float
    fd_dot: float
    delta_f: float
    delta_r: float
    sigma: float
    gamma_b: float
    gamma_k: float
    compensation: float
    integral: float
    u: float
    _tick: int
    _first: bool
    _capped: bool
    _fe_prev: float
    _fe_dot: float
    _fd_prev: float
    _df_last: float
    _sigma_last: float

    def __init__(self, config: ImpedanceConfig, rate: RateSource | None = None) -> None:
        self.config = config
        self.rate: RateSource = rate if rate is not None else config.rate_source()
        c = config
        self._n = round(c.T / c.dt)
        self._dt = c.dt
        self._inv_dt = 1.0 / c.dt
        self._T = c.T
        self._filter = ImpedanceFilter(c.m, c.b, c.k, c.dt)
        self._ntd = NTD(c.ntd.r, c.ntd.h, c.T) if c.ntd.enabled else None
        self._kp, self._ki, self._kd = c.k_p, c.k_i, c.k_d
        self._vmax = c.max_rate
        self._vmax_on = c.max_rate > 0.0
        # the speed cap's constants (impedance_step): ±vmax, ±vmax dt; every row capped
        self._nvmax, self._vmax_dt = -c.max_rate, c.max_rate * c.dt
        self._nvmax_dt = -self._vmax_dt
        self._vmax_all = True
        self._g_b = c.law_gain / c.b if c.ADAPT_DAMPING else 0.0
        self._g_k = c.law_gain / c.k if c.ADAPT_STIFFNESS else 0.0
        self._b, self._k = c.b, c.k
        self._ntd_on: bool = self._ntd is not None
        self._alpha = (
            1.0 - math.exp(-2.0 * math.pi * c.derivative_cutoff * c.dt)
            if c.derivative_cutoff > 0.0
            else 1.0
        )
        self.reset()

    def reset(self, e0: float = 0.0) -> None:
        """Start a run with the arm ``e0`` [m] from the reference surface (negative: above)."""
        self._filter.reset(e0, 0.0)
        if self._ntd is not None:
            self._ntd.reset()
        self.rate.reset()
        reset_state(self, 0.0, False)

    @property
    def delta_b(self) -> float:
        """Δb = b Γ_b / (ê̇ + λ) [N s/m], as the paper defines it (spikes where ê̇ ~ 0)."""
        return delta_b_of(self._b, self.gamma_b, self._filter.e_dot)

    @property
    def delta_k(self) -> float:
        """Δk = k Γ_k / (ê + λ) [N/m]."""
        return delta_k_of(self._k, self.gamma_k, self._filter.e)

    # -- the law (one implementation: impedance_step, adapt_law, loop_law) ---------------
    def _adapt(self, f_d: float, f_e: float) -> None:
        adapt_law(self, f_d, f_e, SCALAR)

    def _rate_step(self, df: float, dr: float) -> float:
        return self.rate(df, dr)

    def step(self, f_d: float, f_e: float) -> float:
        """One loop period: desired force ``f_d`` [N], measured normal force ``f_e`` [N].

        Returns:
            ê [m]: the commanded position relative to the reference surface, along the
            normal into the surface, to hold for the next ``dt`` (:func:`impedance_step`,
            the law's one implementation, bound as this method).
        """
        return impedance_step(self, f_d, f_e)

    # -- N runs stepped together (avic.controllers.batch) -------------------------------
    def batch_key(self) -> Any:
        """What the rows of one batch share (the adaptation period in loop steps), or
        ``None`` when this controller must be stepped on its own (a subclass that
        overrides ``step``)."""
        if type(self).step is not ImpedanceController.step:
            return None
        return self._n

    @classmethod
    def batch_of(cls, controllers: Any, rows: Any) -> Any:
        """An :class:`avic.controllers.batch.ImpedanceBatch` of ``controllers`` (equal
        :meth:`batch_key`), for the engine's rows ``rows``."""
        return ImpedanceBatch(controllers, rows)

    # -- the 1-D model's fast path ----------------------------------------------------------
    def oned_loop(self) -> OneDLoop | None:
        """The fused 1-D loop (:class:`avic.controllers.base.FusedOneD`), or ``None`` for a
        subclass that overrides :meth:`step` (it must be stepped)."""
        if type(self).step is not ImpedanceController.step:
            return None
        return self._run_oned

    def _run_oned(self, plan: OneDPlan) -> tuple[int, str]:
        """The 1-D loop of ``plan`` with :meth:`step` inlined on local variables.

        The same floating-point operations in the same order as ``step`` (so the same
        trace, bit for bit: ``tests/test_fastpaths.py``); the slow part (:meth:`_adapt`:
        NTD, adaptive law, σ source) runs every T with the state synchronised before and
        after, and the attributes are brought up to date at every recorded sample and at
        the end, so ``RECORD_FIELDS`` (including the ``delta_b``/``delta_k`` properties)
        and the final state are what ``step`` would leave. The steps between two
        adaptations run in an inner loop without the period bookkeeping. Returns ``(rows
        recorded, stop reason)``.
        """
        n, every, fields, t = plan.n, plan.every, plan.fields, plan.t
        x_e_l, x_ref_l, k_e_l, fd_l, a_lag = plan.x_e, plan.x_ref, plan.k_e, plan.f_d, plan.a_lag
        f_rec, x_rec, e_rec, ctl_rec = plan.f_rec, plan.x_rec, plan.e_rec, plan.ctl_rec
        x = plan.x0
        ctl = self
        flt = ctl._filter
        a11, a12, a21, a22, b1, b2 = flt.a11, flt.a12, flt.a21, flt.a22, flt.b1, flt.b2
        e, v = flt.e, flt.e_dot
        n_T = ctl._n
        dt_c, inv_dt, alpha = ctl._dt, ctl._inv_dt, ctl._alpha
        kp, ki, kd = ctl._kp, ctl._ki, ctl._kd
        vmax = ctl._vmax
        vmax_dt = vmax * dt_c
        adapt = ctl._adapt
        tick, first = ctl._tick, ctl._first
        fe_prev, fe_dot = ctl._fe_prev, ctl._fe_dot
        integral, capped = ctl.integral, ctl._capped
        fd_s, fd_dot, comp = ctl.fd_smooth, ctl.fd_dot, ctl.compensation
        df = ctl.delta_f
        u = ctl.u
        sync = ctl._sync
        j = 0
        next_rec = 0  # index of the next recorded step
        stop = ""
        i = 0
        while i < n:
            if tick == 0:  # the adaptation instant: step's first branch
                pen = x - x_e_l[i]
                f_e = k_e_l[i] * pen if pen > 0.0 else 0.0
                ctl._first, ctl._capped = first, capped
                adapt(fd_l[i], f_e)
                capped = False
                fd_s, fd_dot, comp = ctl.fd_smooth, ctl.fd_dot, ctl.compensation
                tick = n_T
                if first:
                    fe_prev = f_e
                    first = False
            i1 = min(n, i + tick)
            for k, xe, ke, xr in zip(
                range(i, i1), x_e_l[i:i1], k_e_l[i:i1], x_ref_l[i + 1 : i1 + 1], strict=True
            ):
                pen = x - xe
                f_e = ke * pen if pen > 0.0 else 0.0
                # ---- the per-dt part of step(f_d, f_e)
                fe_dot = fe_dot + alpha * ((f_e - fe_prev) * inv_dt - fe_dot)
                fe_prev = f_e
                df = fd_s - f_e
                u = kp * df + ki * integral + kd * (fd_dot - fe_dot) - comp
                e_new = a11 * e + a12 * v + b1 * u
                v_new = a21 * e + a22 * v + b2 * u
                if vmax and (v_new > vmax or v_new < -vmax or abs(e_new - e) > vmax_dt):
                    v_new = max(-vmax, min(vmax, v_new))
                    e_new = e + max(-vmax_dt, min(vmax_dt, e_new - e))
                    capped = True  # the integral holds still
                else:
                    integral = integral + df * dt_c
                e = e_new
                v = v_new
                # ---- e is ê
                if k == next_rec:
                    next_rec += every
                    f_rec[j] = f_e
                    x_rec[j] = x
                    e_rec[j] = e
                    if fields:
                        sync(tick - (k - i) - 1, first, fe_prev, fe_dot, integral, capped,
                             df, u, e, v)  # fmt: skip
                        ctl_rec[j] = [getattr(ctl, name) for name in fields]
                    j += 1
                x = x + a_lag * ((xr + e) - x)
                if not (-10.0 < x < 10.0):  # NaN fails both comparisons
                    stop = f"diverged at t = {t[k]:.4f} s (x = {x!r} m)"
                    tick -= k - i + 1
                    break
            if stop:
                break
            tick -= i1 - i
            i = i1
        sync(tick, first, fe_prev, fe_dot, integral, capped, df, u, e, v)
        return j, stop

    def fast_stepper(self) -> FastStepper | None:
        """:meth:`step` for a single run's hot loop (``avic.envs.arm.run``) with its per-dt
        part on closure variables (the fused 1-D loop's form, for a loop this class does not
        own), or ``None`` where it may not stand in for :meth:`step`: a subclass, a ``step``
        or ``_adapt`` of the instance's own, or rows. The slow part is the law's own
        (:meth:`_adapt`: :func:`adapt_law`, the NTD, σ); the operations and their order are
        :func:`impedance_step`'s (the same ê and state bit for bit:
        ``tests/test_fastpaths.py``). The controller's attributes are the stepper's only
        after ``sync()`` (or what ``record()`` reads)."""
        if not (type(self) is ImpedanceController and "step" not in vars(self)
                and "_adapt" not in vars(self) and self._vmax_all is True
                and type(self._filter.e) is float):  # fmt: skip
            return None
        flt = self._filter
        a11, a12, a21, a22, b1, b2 = flt.a11, flt.a12, flt.a21, flt.a22, flt.b1, flt.b2
        n_T, dt, inv_dt, alpha = self._n, self._dt, self._inv_dt, self._alpha
        kp, ki, kd = self._kp, self._ki, self._kd
        cap_on, vmax, vdt, nvmax, nvdt = (self._vmax_on, self._vmax, self._vmax_dt, self._nvmax,
                                          self._nvmax_dt)  # fmt: skip
        tick, first, capped = self._tick, self._first, self._capped
        fe_prev, fe_dot, integral = self._fe_prev, self._fe_dot, self.integral
        fds, fdd, comp = self.fd_smooth, self.fd_dot, self.compensation
        df, u, e, v = self.delta_f, self.u, flt.e, flt.e_dot

        def step(f_d: float, f_e: float) -> float:
            nonlocal tick, first, capped, fe_prev, fe_dot, integral, fds, fdd, comp, df, u, e, v
            if tick == 0:  # the adaptation instant: the law's own slow part
                self._first, self._capped = first, capped
                # the class's own _adapt (checked above) without its frame (0.07 µs a call)
                adapt_law(self, f_d, f_e, SCALAR)
                capped = self._capped
                fds, fdd, comp = self.fd_smooth, self.fd_dot, self.compensation
                tick = n_T
                if first:
                    fe_prev = f_e
                    first = False
            tick -= 1
            fe_dot = fe_dot + alpha * ((f_e - fe_prev) * inv_dt - fe_dot)
            fe_prev = f_e
            df = fds - f_e
            u = kp * df + ki * integral + kd * (fdd - fe_dot) - comp
            int1 = integral + df * dt
            e_new = a11 * e + a12 * v + b1 * u
            v_new = a21 * e + a22 * v + b2 * u
            if cap_on:
                de = e_new - e
                if abs(v_new) > vmax or abs(de) > vdt:  # the speed cap: the integral holds
                    v_new = max(nvmax, min(vmax, v_new))
                    e_new = e + max(nvdt, min(vdt, de))
                    int1 = integral
                    capped = True
            integral = int1
            e = e_new
            v = v_new
            return e_new

        # RECORD_FIELDS' values as C doubles by one call (record_into): the caller's row
        # without a tuple of them unpacked into its own pack (0.45 against 0.58 µs a row);
        # Δb and Δk not per row but per block of rows (derive_rows: two properties and the
        # filter's two stores a row less, ~0.2 µs a 200 Hz tick): ê̇ in Δb's place, 0 in Δk's
        pack_fields = struct.Struct(f"{len(self.RECORD_FIELDS)}d").pack_into
        names = self.RECORD_FIELDS
        i_b, i_k = names.index("delta_b"), names.index("delta_k")
        i_gb, i_gk = names.index("gamma_b"), names.index("gamma_k")
        b_imp, k_imp = self._b, self._k

        def record_into(buf: Any, offset: int) -> None:
            pack_fields(buf, offset, fds, fdd, df, self.sigma, self.gamma_b, self.gamma_k,
                        v, 0.0, integral, u)  # fmt: skip

        def derive_rows(cols: Any, e_hat: Any) -> None:
            # the block's Δb and Δk columns from its Γ columns, the ê̇ in Δb's and the
            # returned ê (the filter's ê when the row was recorded): delta_b_of and
            # delta_k_of, the properties' own functions, element by element (the same floats)
            cols[i_b] = delta_b_of(b_imp, cols[i_gb], cols[i_b])
            cols[i_k] = delta_k_of(k_imp, cols[i_gk], e_hat)

        def sync() -> None:
            self._sync(tick, first, fe_prev, fe_dot, integral, capped, df, u, e, v)

        return FastStepper(step, record_into, sync, derive_rows)

    def _sync(self, tick: int, first: bool, fe_prev: float, fe_dot: float, integral: float,
              capped: bool, df: float, u: float, e: float, v: float) -> None:  # fmt: skip
        """Write the fused loop's locals back into the controller (what ``step`` keeps)."""
        self._tick, self._first, self._fe_prev, self._fe_dot = tick, first, fe_prev, fe_dot
        self.integral, self._capped, self.delta_f, self.u = integral, capped, df, u
        self._filter.e, self._filter.e_dot = e, v

    # -- periods ---------------------------------------------------------------------------
    @property
    def dt(self) -> float:
        """The loop period [s]: ``step`` must be called every ``dt``."""
        return self._dt

    @property
    def T(self) -> float:
        """The adaptation period [s] (NTD, adaptive law, σ), a whole multiple of ``dt``."""
        return self._T

    # -- state for logging ----------------------------------------------------------------
    @property
    def e(self) -> float:
        """ê [m], the filter state."""
        return self._filter.e

    @property
    def e_dot(self) -> float:
        """ê̇ [m/s]."""
        return self._filter.e_dot

    def record(self) -> tuple[float, ...]:
        """Current internals in the order of :attr:`RECORD_FIELDS`."""
        return tuple(getattr(self, name) for name in self.RECORD_FIELDS)


# ----------------------------------------------------------------------------------------
# the law, once: on a controller's floats (SCALAR) or on a batch's (N,) rows (ROWS)
#
# ``c`` is an ImpedanceController or an avic.controllers.batch.ImpedanceBatch: the same
# attribute names, holding floats or (N,) arrays. The operations and their order are those
# of the scalar law; the fused 1-D loop (_run_oned) inlines the fast part with the same ones.


@dataclass(frozen=True)
class FastStepper:
    """:meth:`ImpedanceController.fast_stepper`: ``step(f_d, f_e) -> ê`` as the controller's
    own, ``record_into(buf, offset)`` its :attr:`~ImpedanceController.RECORD_FIELDS` values
    now, written as C doubles into the writable buffer ``buf`` from byte ``offset`` on, but
    ê̇ [m/s] for ``delta_b`` and 0 for ``delta_k``, which ``derive_rows(cols, e_hat)`` then
    computes for a block of recorded rows (``cols``: (len(RECORD_FIELDS), n), one field a
    row, in place; ``e_hat``: the n ê that ``step`` returned), and ``sync()`` its state
    written back into the controller."""

    step: Callable[[float, float], float]
    record_into: Callable[[Any, int], None]
    sync: Callable[[], None]
    derive_rows: Callable[[Any, Any], None]


def reset_state(c: Any, zero: Any, no: Any) -> None:
    """The state of a run's start: ``zero`` is 0.0 or an (N,) array of zeros, ``no``
    False or an (N,) array of False (the filter, NTD and rate source are reset apart)."""
    c._tick = 0
    c._first = True
    c._fe_prev = c._fe_dot = c._fd_prev = zero
    c._df_last = zero  # Δf at the last adaptation instant
    c._sigma_last = zero
    c._capped = no
    c.fd_smooth = c.fd_dot = c.delta_f = c.delta_r = c.sigma = zero
    c.gamma_b = c.gamma_k = c.compensation = c.integral = c.u = zero


def adapt_law(c: Any, f_d: Any, f_e: Any, ops: Ops) -> None:
    """The slow part, every T: the NTD (or the raw f_d and its backward difference), Δr,
    the adaptive law Γ(t) = Γ(t − T) − σ(t − T) g Δf(t − T) / (b or k) (frozen while the
    speed cap held the filter during the last period: anti-windup), the compensation
    b Γ_b + k Γ_k and the next σ. A term that is not adapted has g / b = 0 (Γ stays 0)."""
    first = c._first
    ntd = c._ntd
    if ntd is not None:
        v1, v2 = ntd.step(f_d)
    if c._ntd_on is True:  # every row smooths f_d
        fd_s, fd_dot = v1, v2
    else:
        fd_dot = 0.0 if first else (f_d - c._fd_prev) / c._T
        c._fd_prev = f_d
        fd_s = f_d
        if ntd is not None:  # a batch whose rows differ: the NTD's rows where it is on
            fd_s = ops.where(c._ntd_on, v1, fd_s)
            fd_dot = ops.where(c._ntd_on, v2, fd_dot)
    c.fd_smooth, c.fd_dot = fd_s, fd_dot
    df = fd_s - f_e
    c.delta_r = dr = 0.0 if first else (df - c._df_last) / c._T
    step = ops.where(c._capped, 0.0, c._sigma_last * c._df_last)
    c._capped = c._capped & False
    c.gamma_b = c.gamma_b - step * c._g_b
    c.gamma_k = c.gamma_k - step * c._g_k
    c.compensation = c._b * c.gamma_b + c._k * c.gamma_k
    c.sigma = c._sigma_last = c._rate_step(df, dr)
    c._df_last = df


def impedance_step(c: Any, f_d: Any, f_e: Any, ops: Ops = SCALAR) -> Any:
    """One loop period of controller (or batch) ``c``: desired force ``f_d`` [N] and
    measured normal force ``f_e`` [N] (floats, or (N,) rows with ``ops = ROWS``) -> ê [m].

    Every ``c._n``-th call (the first included) runs the slow part (:func:`adapt_law`)
    first; a batch's rows share that period. Then the fast part, every dt: the filtered
    derivative of f_e, Δf, the PID force law u = k_p Δf + k_i ∫Δf + k_d (ḟ_d − ḟ_e) −
    (b Γ_b + k Γ_k), the exact-ZOH filter step and the speed cap (while capped, the
    integral holds still). The fused 1-D loop (``_run_oned``) inlines this part with the
    same operations.
    """
    if c._tick == 0:
        adapt_law(c, f_d, f_e, ops)
        c._tick = c._n
        if c._first:
            c._fe_prev = f_e
            c._first = False
    c._tick -= 1
    fe_dot = c._fe_dot + c._alpha * ((f_e - c._fe_prev) * c._inv_dt - c._fe_dot)
    c._fe_dot = fe_dot
    c._fe_prev = f_e
    df = c.fd_smooth - f_e
    c.delta_f = df
    integral = c.integral
    u = c._kp * df + c._ki * integral + c._kd * (c.fd_dot - fe_dot) - c.compensation
    c.integral = integral + df * c._dt
    c.u = u
    flt = c._filter
    e, v = flt.e, flt.e_dot
    e_new = flt.a11 * e + flt.a12 * v + flt.b1 * u
    v_new = flt.a21 * e + flt.a22 * v + flt.b2 * u
    if c._vmax_on:
        vmax, vdt = c._vmax, c._vmax_dt  # vmax dt
        de = e_new - e
        # |v| > vmax: v > vmax or v < -vmax (NaN: neither)
        cap = (abs(v_new) > vmax) | (abs(de) > vdt)
        if c._vmax_all is not True:  # a batch with uncapped rows (vmax = 0)
            cap = cap & c._vmax_all
        if ops.any(cap):
            # speed cap: the filter moves at most vmax; while it is capped the integral
            # and the adaptive law hold still (anti-windup by conditional integration)
            v_new = ops.where(cap, ops.clip(v_new, c._nvmax, vmax), v_new)
            e_new = ops.where(cap, e + ops.clip(de, c._nvmax_dt, vdt), e_new)
            c.integral = ops.where(cap, integral, c.integral)
            c._capped = c._capped | cap
    flt.e_dot = v_new
    flt.e = e_new
    return e_new


# ----------------------------------------------------------------------------------------
# N runs on (N,) rows


class _FilterRows:
    """The impedance filter's ZOH coefficients and state, one row per run."""

    def __init__(self, filters: Sequence[Any]) -> None:
        for name in ("a11", "a12", "a21", "a22", "b1", "b2"):
            setattr(self, name, np.array([getattr(f, name) for f in filters], dtype=float))
        self.e: Any = np.zeros(len(filters))
        self.e_dot: Any = np.zeros(len(filters))


_SIGMA_ROWS_MIN = 3  # fewest rows of one rate-source class evaluated as rows


class ImpedanceBatch:
    """N :class:`~avic.controllers.impedance.ImpedanceController` s on (N,) rows.

    The state attributes have the controller's names and hold (N,) arrays; ``step`` is
    :func:`avic.controllers.impedance.impedance_step` with the rows backend, the same code
    the scalar controller runs. The rows share the adaptation period (T / dt steps: the
    batch key); gains, adapted terms, NTD on/off, speed cap and derivative filter may
    differ per row. σ comes from each run's own rate source (one call per row every T).
    """

    RECORD_FIELDS: ClassVar[tuple[str, ...]] = (
        "fd_smooth", "fd_dot", "delta_f", "sigma", "gamma_b", "gamma_k",
        "delta_b", "delta_k", "integral", "u",
    )  # fmt: skip
    # the state (reset_state), (N,) rows (a float 0.0 where a first step broadcasts)
    fd_smooth: Any
    fd_dot: Any
    delta_f: Any
    delta_r: Any
    sigma: Any
    gamma_b: Any
    gamma_k: Any
    compensation: Any
    integral: Any
    u: Any

    def __init__(self, controllers: Sequence[Any], rows: Sequence[int]) -> None:
        self.controllers = ctl = list(controllers)
        self.rows = np.asarray(rows, dtype=np.intp)
        ns = {c._n for c in ctl}
        if len(ns) != 1:
            raise ValueError("the rows of an ImpedanceBatch share T / dt")
        self._n = ns.pop()

        def arr(name: str) -> NDArray[np.float64]:
            return np.array([float(getattr(c, name)) for c in ctl], dtype=float)

        self._dt, self._inv_dt, self._T = arr("_dt"), arr("_inv_dt"), arr("_T")
        self._alpha, self._kp, self._ki, self._kd = (
            arr("_alpha"),
            arr("_kp"),
            arr("_ki"),
            arr("_kd"),
        )
        self._vmax = arr("_vmax")
        self._vmax_on = bool(np.any(self._vmax > 0.0))
        self._nvmax, self._vmax_dt = -self._vmax, self._vmax * self._dt
        self._nvmax_dt = -self._vmax_dt
        pos = self._vmax > 0.0  # the capped rows
        self._vmax_all: Any = True if pos.all() else pos
        self._g_b, self._g_k, self._b, self._k = arr("_g_b"), arr("_g_k"), arr("_b"), arr("_k")
        self._filter = _FilterRows([c._filter for c in ctl])
        on = np.array([c._ntd is not None for c in ctl])
        default = NTDConfig()
        r = np.array([c._ntd.r if c._ntd is not None else default.r for c in ctl], dtype=float)
        h = np.array([c._ntd.h if c._ntd is not None else default.h for c in ctl], dtype=float)
        self._ntd = NTD(r, h, self._T, ROWS) if on.any() else None
        self._ntd_on: Any = True if on.all() else on
        self._rates = [c.rate for c in ctl]
        const = [getattr(rt, "sigma", None) if type(rt).__name__ == "ConstantRate" else None
                 for rt in self._rates]  # fmt: skip
        self._sigma_const = (
            np.array(const, dtype=float) if all(s is not None for s in const) else None
        )
        # the other rows' sources are called one by one; the constant rows' σ is a row
        self._sigma_rows = np.array([math.nan if s is None else s for s in const], dtype=float)
        self._var = [j for j, s in enumerate(const) if s is None]
        self._var_rates = [self._rates[j] for j in self._var]
        # the other rows' σ in one call where their sources' class offers rows(sources)
        # (AnfisRate: one model) and there are a few (one numpy evaluation costs about two
        # scalar calls); else one call per row
        kinds = {type(rt) for rt in self._var_rates}
        few = len(self._var_rates) < _SIGMA_ROWS_MIN
        rows_of = getattr(kinds.pop(), "rows", None) if len(kinds) == 1 and not few else None
        self._var_rows = rows_of(self._var_rates) if rows_of is not None else None
        self._zero_row = np.zeros(len(ctl))  # record_cols' Δk until derive_cols
        self.reset(np.zeros(len(ctl)))

    def reset(self, e0: NDArray[np.float64]) -> None:
        n = len(self.controllers)
        self._filter.e = np.array(e0, dtype=float).reshape(n)
        self._filter.e_dot = np.zeros(n)
        if self._ntd is not None:
            self._ntd.reset(np.zeros(n), np.zeros(n))
        for rt in self._rates:
            rt.reset()
        reset_state(self, np.zeros(n), np.zeros(n, dtype=bool))

    def _rate_step(self, df: NDArray[np.float64], dr: Any) -> NDArray[np.float64]:
        if self._sigma_const is not None:
            return self._sigma_const.copy()
        var = self._var
        out = self._sigma_rows.copy()
        if self._var_rows is not None:
            # (dr is a row but at the first adaptation, 0.0: broadcast_to, a Python function
            # of several us, only then)
            dr_rows = dr if isinstance(dr, np.ndarray) and dr.shape == df.shape else None
            if dr_rows is None:
                dr_rows = np.broadcast_to(dr, df.shape)
            out[var] = self._var_rows(df[var], dr_rows[var])
            return out
        dr_var = np.broadcast_to(dr, df.shape)[var].tolist()
        out[var] = [rt(a, b) for rt, a, b in zip(self._var_rates, df[var].tolist(), dr_var,
                                                 strict=True)]  # fmt: skip
        return out

    def step(self, f_d: NDArray[np.float64], f_e: NDArray[np.float64]) -> NDArray[np.float64]:
        return impedance_step(self, f_d, f_e, ROWS)

    @property
    def delta_b(self) -> NDArray[np.float64]:
        return delta_b_of(self._b, self.gamma_b, self._filter.e_dot)

    @property
    def delta_k(self) -> NDArray[np.float64]:
        return delta_k_of(self._k, self.gamma_k, self._filter.e)

    def record(self, out: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        if out is None:
            out = np.empty((len(self.controllers), len(self.RECORD_FIELDS)))
        for j, name in enumerate(self.RECORD_FIELDS):
            out[:, j] = getattr(self, name)  # a float (the first steps) broadcasts
        return out

    def record_cols(self, out: NDArray[np.float64]) -> None:
        """The :attr:`RECORD_FIELDS` after the last step into ``out`` (len(RECORD_FIELDS)
        × n,), field-major (one field's n rows after the other), by one call, but ê̇ [m/s]
        in Δb's place and 0 in Δk's, which :meth:`derive_cols` computes for a block of
        recorded steps (as the single run's :class:`FastStepper`: ``record_into`` and
        ``derive_rows``)."""
        vals = self._rec_get(self)
        try:
            np.concatenate(vals, out=out)
        except ValueError:  # a float (the first steps) broadcasts
            n = len(self.controllers)
            for j, v in enumerate(vals):
                out[j * n : (j + 1) * n] = v

    def derive_cols(self, cols: NDArray[np.float64], e_hat: NDArray[np.float64]) -> None:
        """Δb and Δk of a block of :meth:`record_cols` records ``cols`` (m, len(RECORD_FIELDS),
        n), in place, from its Γ's, the ê̇ in Δb's place and ``e_hat`` (m, n), the ê that
        :meth:`step` returned (the filter's ê): :func:`delta_b_of` and :func:`delta_k_of`,
        the properties' own functions, element by element (the same floats)."""
        i_b, i_k, i_gb, i_gk = self._rec_idx
        cols[:, i_b] = delta_b_of(self._b, cols[:, i_gb], cols[:, i_b])
        cols[:, i_k] = delta_k_of(self._k, cols[:, i_gk], e_hat)

    # record_cols' sources: RECORD_FIELDS with ê̇ for Δb and a zero row for Δk
    _rec_get = operator.attrgetter(*(
        {"delta_b": "_filter.e_dot", "delta_k": "_zero_row"}.get(k, k) for k in RECORD_FIELDS
    ))  # fmt: skip
    _rec_idx = tuple(map(RECORD_FIELDS.index, ("delta_b", "delta_k", "gamma_b", "gamma_k")))


ImpedanceController.step = impedance_step  # type: ignore[assignment,method-assign]
"""The controller's step is the law itself (no wrapper call on the scalar hot path)."""
