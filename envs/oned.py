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

import dataclasses
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from avic.controllers.base import ForceController, OneDPlan
from avic.controllers.registry import ControllerConfig, check_period
from avic.core.config import Config, param
from avic.core.errors import ConfigError, SimulationError
from avic.core.trace import Trace
from avic.envs.env import Action, Obs, ToolTarget, make_obs, normal_offset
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
    duration: float = param(2.0, lo=0.0, lo_open=True, hi=3600.0, unit="s", doc="run length")
    dt: float = param(5e-5, lo=1e-7, hi=0.1, unit="s", doc="loop period (controller dt)")
    record_every: int = param(1, lo=1, hi=1_000_000, doc="keep every n-th sample in the trace")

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


def oned_view(scn) -> tuple[OneDConfig, ControllerConfig]:  # scn: avic.envs.scenario.Scenario
    """The 1-D model config of a scenario and its controller config (dt = the 1-D loop
    period): the surface's height change along the path as x_e(t), ``scn.oned`` settings."""
    one = OneDConfig(
        surface=PathProfile(gap=scn.oned.gap, surface=scn.surface, path=scn.path),
        force=scn.force,
        stiffness=scn.stiffness,
        servo=scn.oned.servo,
        eta=scn.eta,
        duration=scn.duration,
        dt=scn.oned.dt,
        record_every=scn.oned.record_every,
    )
    return one, scn.controller.replace(dt=scn.oned.dt)


class OneDEnv:
    """The 1-D contact model as an environment (:mod:`avic.envs.env`).

    ``reset(scenario, seed)`` takes a :class:`OneDConfig` or a scenario (its 1-D view,
    :func:`oned_view`) and returns the observation at t = 0: the tool at rest at ``x0``,
    ``gap`` above the surface. ``step(action)`` holds ê (x_c = x̂_e + ê) or a
    :class:`ToolTarget` (x_c itself) for one ``dt``, moves the servo, and returns the
    next observation; the run stops when x leaves (−10, 10) m. The model has no noise:
    ``seed`` is accepted and unused. After ``done``, ``step`` raises.

    Attributes after ``reset``: ``config``, ``dt``, ``n`` (steps of the run), ``e0`` (ê at
    the start), ``tick`` (the index of the current observation), ``x`` [m].
    """

    def __init__(self) -> None:
        self.dt = 0.0
        self.e0 = 0.0
        self.n = 0
        self.tick = 0
        self.x = 0.0
        self._done = True

    def reset(self, scenario: object, seed: int | None = None) -> Obs:
        """Start a run of ``scenario`` (a OneDConfig or a Scenario)."""
        config = scenario if isinstance(scenario, OneDConfig) else oned_view(scenario)[0]
        self.config = config
        self.dt = config.dt
        self.n = round(config.duration / config.dt)
        self.t, x_e, x_ref, k_e, f_d = sample_profiles(config)
        self.profiles = (x_e, x_ref, k_e, f_d)  # (n + 1,) each, for traces
        self._x_e, self._x_ref = x_e.tolist(), x_ref.tolist()
        self._k_e, self._f_d = k_e.tolist(), f_d.tolist()
        self._a_lag = servo_gain(config)
        self.x = config.x0
        self.e0 = self.x - self._x_ref[0]
        self.tick = 0
        self._done = False
        return self._obs(0)

    def _obs(self, i: int) -> Obs:
        x, xe, xr = self.x, self._x_e[i], self._x_ref[i]
        pen = x - xe
        f_e = self._k_e[i] * pen if pen > 0.0 else 0.0
        done = i >= self.n
        self._done = done
        return make_obs(i * self.dt, self._f_d[i], self._k_e[i], f_e, f_e, x, xe, xr, x - xr,
                        pen > 0.0, True, False, 0.0, done, "", None, None, None, None, None,
                        None, None, None)  # fmt: skip

    def step(self, action: Action) -> Obs:
        """Hold ``action`` for one ``dt``; the next observation."""
        if self._done:
            raise SimulationError("the run is over; reset the environment", reason="done")
        i = self.tick
        e_hat = action if type(action) is float else normal_offset(action)
        if e_hat is not None:
            x_c = self._x_ref[i + 1] + e_hat
        elif isinstance(action, ToolTarget) and isinstance(action.position, (int, float)):
            x_c = float(action.position)  # the position along the normal
        else:
            raise TypeError(f"a 1-D tool target is a position along the normal, not {action!r}")
        x = self.x
        x = x + self._a_lag * (x_c - x)
        self.x = x
        self.tick = i + 1
        obs = self._obs(i + 1)
        if not (-10.0 < x < 10.0):  # NaN fails both comparisons
            self._done = True
            reason = f"diverged at t = {self.t[i]:.4f} s (x = {x!r} m)"
            return dataclasses.replace(obs, done=True, stop_reason=reason)
        return obs


def simulate(
    config: OneDConfig, controller: ForceController, *, fused: bool | None = None
) -> Trace:
    """Run the 1-D model with ``controller`` (reset here) and return the trace.

    The controller's period ``dt`` must equal ``config.dt`` (a :class:`ConfigError`
    otherwise). A thin loop over :class:`OneDEnv`, or the controller's own fused loop.

    Args:
        fused: let the controller run the loop itself (its ``oned_loop()``,
            :class:`avic.controllers.base.FusedOneD`; for an ImpedanceController about 3×
            faster, the same trace bit for bit: ``tests/test_fastpaths.py``); ``None``
            (default) fuses when the controller offers it, ``False`` always calls
            ``controller.step``, ``True`` requires the fused loop.
    """
    check_period(controller, config.dt, where="model's dt")
    env = OneDEnv()
    obs = env.reset(config)
    n, t = env.n, env.t
    x_e_all, x_ref_all, k_e_all, fd_all = env.profiles

    every = config.record_every
    fields = tuple(getattr(controller, "RECORD_FIELDS", ()))
    rec_idx = range(0, n, every)
    m = len(rec_idx)
    f_rec = np.empty(m)
    x_rec = np.empty(m)
    e_rec = np.empty(m)
    ctl_rec = np.empty((m, len(fields)))

    controller.reset(e0=env.e0)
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
            n=n, every=every, x0=env.x, x_e=env._x_e, x_ref=env._x_ref, k_e=env._k_e,
            f_d=env._f_d, a_lag=env._a_lag, t=t, fields=fields, f_rec=f_rec, x_rec=x_rec,
            e_rec=e_rec, ctl_rec=ctl_rec,
        ))  # fmt: skip
        return _trace(config, t, x_e_all, x_ref_all, k_e_all, fd_all, fields, n, every, m, j,
                      stop, f_rec, x_rec, e_rec, ctl_rec)  # fmt: skip
    step = controller.step
    env_step = env.step
    j = 0
    for i in range(n):
        e_hat = step(obs.f_d, obs.f_meas)
        if i % every == 0:
            f_rec[j] = obs.f_meas
            x_rec[j] = obs.x
            e_rec[j] = e_hat
            if fields:
                ctl_rec[j] = [getattr(controller, name) for name in fields]
            j += 1
        obs = env_step(e_hat)
        if obs.done:
            break
    return _trace(config, t, x_e_all, x_ref_all, k_e_all, fd_all, fields, n, every, m, j,
                  obs.stop_reason, f_rec, x_rec, e_rec, ctl_rec)  # fmt: skip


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
