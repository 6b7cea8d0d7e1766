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
from typing import Literal

import numpy as np
from avic.controllers.base import ForceController, OneDPlan
from avic.controllers.registry import check_period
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


def simulate(
    config: OneDConfig, controller: ForceController, *, fused: bool | None = None
) -> Trace:
    """Run the 1-D model with ``controller`` (reset here) and return the trace.

    The controller's period ``dt`` must equal ``config.dt`` (a :class:`ConfigError`
    otherwise).

    Args:
        fused: let the controller run the loop itself (its ``oned_loop()``,
            :class:`avic.controllers.base.FusedOneD`; for an ImpedanceController about 3×
            faster, the same trace bit for bit: ``tests/test_fastpaths.py``); ``None``
            (default) fuses when the controller offers it, ``False`` always calls
            ``controller.step``, ``True`` requires the fused loop.
    """
    check_period(controller, config.dt, where="1-D model")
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
    loop = None
    if fused is not False:
        offer = getattr(controller, "oned_loop", None)
        loop = offer() if callable(offer) else None
        if loop is None and fused:
            raise ConfigError(
                f"the {type(controller).__name__} offers no fused 1-D loop", field="controller"
            )
    if loop is not None:
        j, stop = loop(OneDPlan(
            n=n, every=every, x0=x, x_e=x_e_l, x_ref=x_ref_l, k_e=k_e_l, f_d=fd_l,
            a_lag=a_lag, t=t, fields=fields, f_rec=f_rec, x_rec=x_rec, e_rec=e_rec,
            ctl_rec=ctl_rec,
        ))  # fmt: skip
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
