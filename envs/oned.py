"""The paper's 1-D contact model (docs/equations.md section 1), fast.

The tool moves along the surface normal x (growing into the surface). The environment is
a spring that can lose contact, f_e = k_e(t) max(0, x − x_e(t)) [N]. The controller's
reference is the perturbed estimate x̂_e = x_e + η x_e (docs/equations.md section 3); it returns
ê and the arm is commanded to x_c = x̂_e + ê, reached either at once (ideal position servo)
or through a first-order lag x' = (x_c − x)/τ (integrated exactly over each step).

The run starts with the tool at rest at x = x0 (0 by default) and the surface ``gap``
ahead, so it includes the approach and the moment of contact; the controller starts at
ê0 = x0 − x̂_e(0). Everything steps at ``dt``; the controller itself runs its adaptive law
every T (see :mod:`avic.controllers.impedance`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, Literal, Protocol

import numpy as np
from avic.core.config import Config, param
from avic.core.errors import ConfigError
from avic.core.trace import Trace
from avic.geometry.path import PathProfile
from avic.geometry.profiles import (
    ForceProfile,
    PlaneProfile,
    StiffnessSchedule,
    SurfaceProfile,
)


@dataclass(frozen=True, kw_only=True)
class ServoConfig(Config):
    """How the arm follows x_c: ``ideal`` (x = x_c) or a first-order ``lag`` of ``tau``."""

    kind: Literal["ideal", "lag"] = param("ideal", choices=("ideal", "lag"), doc="servo model")
    tau: float = param(0.002, lo=0.0, lo_open=True, hi=1.0, unit="s", doc="lag time constant")


@dataclass(frozen=True, kw_only=True)
class OneDConfig(Config):
    """A 1-D run: surface profile, force profile, stiffness schedule, servo, estimate error."""

    surface: SurfaceProfile | PathProfile = param(
        default_factory=PlaneProfile, doc="surface profile x_e(t)"
    )
    force: ForceProfile = param(default_factory=ForceProfile, doc="desired force f_d(t)")
    stiffness: StiffnessSchedule = param(default_factory=StiffnessSchedule, doc="k_e(t)")
    servo: ServoConfig = param(default_factory=ServoConfig, doc="arm servo model")
    eta: float = param(0.1, lo=-0.9, hi=10.0, doc="η: surface estimate x̂_e = (1 + η) x_e")
    x0: float = param(0.0, lo=-1.0, hi=1.0, unit="m", doc="start position of the tool")
    duration: float = param(2.0, lo=0.0, lo_open=True, hi=600.0, unit="s", doc="run length")
    dt: float = param(5e-5, lo=1e-7, hi=0.1, unit="s", doc="loop period (controller dt)")
    record_every: int = param(1, lo=1, doc="keep every n-th sample in the trace")

    def check(self) -> None:
        if self.duration / self.dt > 5e7:
            raise ConfigError(
                f"duration / dt = {self.duration / self.dt:.3g} steps is more than 5e7", field="dt"
            )


class Controller(Protocol):
    """What the 1-D model needs of a controller (see :class:`avic.controllers.ImpedanceController`)."""

    RECORD_FIELDS: ClassVar[tuple[str, ...]]

    def reset(self, e0: float = 0.0) -> None:
        """Start a run ``e0`` [m] from the reference surface."""

    def step(self, f_d: float, f_e: float) -> float:
        """One loop period: desired and measured force [N] -> ê [m]."""
        ...


def sample_profiles(config: OneDConfig) -> tuple[np.ndarray, ...]:
    """(t, x_e, x̂_e, k_e, f_d), each (n + 1,), sampled every dt over the run."""
    n = round(config.duration / config.dt)
    t = np.arange(n + 1) * config.dt  # the command for step i is held on [t_i, t_i+1)
    x_e = config.surface(t)
    return t, x_e, (1.0 + config.eta) * x_e, config.stiffness(t), config.force(t)


def servo_gain(config: OneDConfig) -> float:
    """Fraction of the command error the servo closes in one dt (1 for the ideal servo)."""
    if config.servo.kind == "ideal":
        return 1.0
    return 1.0 - math.exp(-config.dt / config.servo.tau)


def simulate(config: OneDConfig, controller: Controller, *, fused: bool | None = None) -> Trace:
    """Run the 1-D model with ``controller`` (reset here) and return the trace.

    The controller's loop period must equal ``config.dt``.

    Args:
        fused: run the controller's per-``dt`` law inline (:func:`_run_fused`, about 3×
            faster, the same trace bit for bit: ``tests/test_fastpaths.py``); ``None``
            (default) fuses an :class:`avic.controllers.ImpedanceController` whose ``step`` is
            the stock one, ``False`` always calls ``controller.step``.
    """
    ctl_dt = getattr(getattr(controller, "config", None), "dt", config.dt)
    if abs(ctl_dt - config.dt) > 1e-12 * config.dt:
        raise ConfigError(
            f"controller dt = {ctl_dt:g} s differs from the model's dt = {config.dt:g} s",
            field="dt",
        )
    n = round(config.duration / config.dt)
    t, x_e_all, x_ref_all, k_e_all, fd_all = sample_profiles(config)
    x_e_l, x_ref_l = x_e_all.tolist(), x_ref_all.tolist()
    k_e_l, fd_l = k_e_all.tolist(), fd_all.tolist()
    a_lag = servo_gain(config)

    every = config.record_every
    fields = tuple(getattr(controller, "RECORD_FIELDS", ()))
    rec_idx = range(0, n, every)
    m = len(rec_idx)
    f_rec = np.empty(m)
    x_rec = np.empty(m)
    e_rec = np.empty(m)
    ctl_rec = np.empty((m, len(fields)))

    x = config.x0
    controller.reset(e0=x - x_ref_l[0])
    if fused is None:
        fused = _fusable(controller)
    if fused:
        j, stop = _run_fused(
            controller, n, every, fields, x, x_e_l, x_ref_l, k_e_l, fd_l, a_lag, t,
            f_rec, x_rec, e_rec, ctl_rec,
        )  # fmt: skip
        return _trace(config, t, x_e_all, x_ref_all, k_e_all, fd_all, fields, n, every, m, j,
                      stop, f_rec, x_rec, e_rec, ctl_rec)  # fmt: skip
    step = controller.step
    j = 0
    stop = ""
    for i in range(n):
        pen = x - x_e_l[i]
        f_e = k_e_l[i] * pen if pen > 0.0 else 0.0
        e_hat = step(fd_l[i], f_e)
        if i % every == 0:
            f_rec[j] = f_e
            x_rec[j] = x
            e_rec[j] = e_hat
            if fields:
                ctl_rec[j] = [getattr(controller, name) for name in fields]
            j += 1
        x_c = x_ref_l[i + 1] + e_hat
        x = x + a_lag * (x_c - x)
        if not (-10.0 < x < 10.0):  # NaN fails both comparisons
            stop = f"diverged at t = {t[i]:.4f} s (x = {x!r} m)"
            break
    return _trace(config, t, x_e_all, x_ref_all, k_e_all, fd_all, fields, n, every, m, j, stop,
                  f_rec, x_rec, e_rec, ctl_rec)  # fmt: skip


def _trace(config: OneDConfig, t, x_e_all, x_ref_all, k_e_all, fd_all, fields, n, every, m, j,
           stop, f_rec, x_rec, e_rec, ctl_rec) -> Trace:  # fmt: skip
    """The trace of a 1-D run from the recorded arrays (cut to ``j`` rows if stopped)."""
    if stop:
        keep = j
        f_rec, x_rec, e_rec, ctl_rec = f_rec[:keep], x_rec[:keep], e_rec[:keep], ctl_rec[:keep]
        m = keep
    sel = np.arange(0, n, every)[:m]
    breaks = tuple(sorted(set(config.force.breakpoints) | set(config.stiffness.breakpoints)))
    return Trace(
        t=t[sel],
        fd_raw=fd_all[sel],
        fd_smooth=ctl_rec[:, fields.index("fd_smooth")] if "fd_smooth" in fields else fd_all[sel],
        f_meas=f_rec,
        f_true=f_rec,
        x=x_rec,
        x_e=x_e_all[sel],
        x_ref=x_ref_all[sel],
        e_hat=e_rec,
        k_e=k_e_all[sel],
        contact=x_rec > x_e_all[sel],
        controller={name: ctl_rec[:, i] for i, name in enumerate(fields)},
        breakpoints=breaks,
        stop_reason=stop,
    )


def _fusable(controller: object) -> bool:
    """Whether ``controller`` is an ImpedanceController with the stock per-dt law."""
    from avic.controllers.impedance import ImpedanceController

    return isinstance(controller, ImpedanceController) and (
        type(controller).step is ImpedanceController.step
    )


def _run_fused(ctl, n, every, fields, x, x_e_l, x_ref_l, k_e_l, fd_l, a_lag, t,
               f_rec, x_rec, e_rec, ctl_rec) -> tuple[int, str]:  # fmt: skip
    """The 1-D loop with ``ImpedanceController.step`` inlined on local variables.

    The same floating-point operations in the same order as ``ctl.step`` (so the same
    trace, bit for bit); the slow part (``ctl._adapt``: NTD, adaptive law, σ source) is
    called on the controller every T, with its state synchronised before and after, and
    the controller's attributes are brought up to date at every recorded sample and at the
    end, so ``RECORD_FIELDS`` (including the ``delta_b``/``delta_k`` properties) and the
    final state are what ``step`` would leave. The steps between two adaptations run in an
    inner loop without the period bookkeeping. Returns ``(rows recorded, stop reason)``.
    """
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
    j = 0
    next_rec = 0  # index of the next recorded step
    stop = ""
    i = 0
    while i < n:
        if tick == 0:  # the adaptation instant: ctl.step's first branch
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
            # ---- the per-dt part of ImpedanceController.step(f_d, f_e)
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
                    _sync(ctl, flt, tick - (k - i) - 1, first, fe_prev, fe_dot, integral, capped,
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
    _sync(ctl, flt, tick, first, fe_prev, fe_dot, integral, capped, df, u, e, v)
    return j, stop


def _sync(ctl, flt, tick, first, fe_prev, fe_dot, integral, capped, df, u, e, v) -> None:
    """Write the fused loop's locals back into the controller (what ``step`` keeps)."""
    ctl._tick, ctl._first, ctl._fe_prev, ctl._fe_dot = tick, first, fe_prev, fe_dot
    ctl.integral, ctl._capped, ctl.delta_f, ctl.u = integral, capped, df, u
    flt.e, flt.e_dot = e, v
