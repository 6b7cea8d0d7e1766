"""The time series a control engineer reads: one quantity per view, each with its unit, and
the run's parameters they need (the Routh bound of σ, the impedance b and k that turn
Γ_b, Γ_k into forces), taken from the scenario the loop reports.

Pure functions over the trace's arrays; nothing here talks to Rerun except the entity names.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np
from avic.core.trace import Trace
from numpy.typing import NDArray

Array = NDArray[np.float64]
RGB = tuple[int, int, int]


@dataclass(frozen=True)
class Series:
    """One line of a time-series view.

    Attributes:
        entity: the entity path (under the view's origin).
        name: the legend text, with the unit.
        color: RGB, 0..255.
        get: rows ``[a, b)`` of the trace -> (b - a,) values in the unit of ``name``.
        width: line width [UI points].
    """

    entity: str
    name: str
    color: RGB
    get: Callable[[Trace, int, int], Array]
    width: float = 1.5


@dataclass(frozen=True)
class SignalView:
    """One time-series view: a quantity, its unit, its series.

    Attributes:
        name: the view's title (quantity and unit).
        origin: the entity subtree the view shows.
        series: the lines, in legend order.
        legend: the legend's corner (``RightBottom``, ``RightTop``, ...; where the lines
            are not in steady state) or ``"hidden"`` (the title names the lines).
    """

    name: str
    origin: str
    series: tuple[Series, ...]
    legend: str = "RightBottom"


def _f64(a: Any) -> Array:
    return np.asarray(a, dtype=np.float64)


def _col(name: str, scale: float = 1.0) -> Callable[[Trace, int, int], Array]:
    def get(tr: Trace, a: int, b: int) -> Array:
        return _f64(getattr(tr, name)[a:b]) * scale

    return get


def _ctl(name: str, scale: float = 1.0) -> Callable[[Trace, int, int], Array]:
    def get(tr: Trace, a: int, b: int) -> Array:
        return _f64(tr.controller[name][a:b]) * scale

    return get


def _joint(i: int, tr: Trace, a: int, b: int) -> Array:
    assert tr.q is not None
    return _f64(tr.q[a:b, i])


def tangential(f: Array, n: Array) -> Array:
    """|f − (f·n) n| (k,) [N] of forces ``f`` (k, 3) [N] for unit normals ``n`` (k, 3)."""
    fn = np.einsum("ij,ij->i", f, n)
    return np.linalg.norm(f - fn[:, None] * n, axis=1)


def _tangential(field: str) -> Callable[[Trace, int, int], Array]:
    def get(tr: Trace, a: int, b: int) -> Array:
        f = _f64(getattr(tr, field)[a:b])
        n = _f64(tr.n_est[a:b]) if tr.n_est is not None else np.tile([0.0, 0.0, 1.0], (b - a, 1))
        return tangential(f, n)

    return get


# ----------------------------------------------------------------------------------------
# the controller's parameters from the scenario


@dataclass(frozen=True)
class ControllerParams:
    """What the views need from the controller's configuration.

    Attributes:
        b, k: the impedance's damping [N s/m] and stiffness [N/m] (Γ_b, Γ_k -> forces).
        bounds: ``k_e`` [N/m] -> Routh-Hurwitz interval ``(lo, hi)`` of σ, or ``None`` for
            a controller without an update rate.
        note: why the bounds are missing, or "".
    """

    b: float
    k: float
    bounds: Callable[[float], tuple[float, float]] | None
    note: str = ""


def controller_params(scenario: Mapping[str, Any], level: str) -> ControllerParams | None:
    """The controller's b, k and σ bounds from the scenario's ``controller`` table, on the
    arm with the loop period and the mass rule the arm applies (``avic.envs.arm.run``);
    ``None`` if the scenario has no controller table of a known kind."""
    ctl = scenario.get("controller")
    if not isinstance(ctl, Mapping):
        return None
    try:
        from avic.controllers import CONFIG_KINDS
        from avic.core.config import from_dict

        cls = CONFIG_KINDS[str(ctl["kind"])]
        cfg = from_dict(cls, {k: v for k, v in ctl.items() if k != "kind"})
    except Exception:  # an unknown or newer controller: the views go without
        return None
    note = ""
    if level == "arm":
        try:
            from avic.envs.arm.run import loop_mass

            arm = scenario["arm"]
            k_e_max = float(max(scenario["stiffness"]["values"]))
            cfg = cfg.replace(dt=float(arm["control_dt"]))
            if str(arm.get("mass_rule", "auto")) == "auto":
                m = loop_mass(cfg, k_e_max, cfg.dt, float(arm["servo_bandwidth"]))
                cfg = cfg.replace(m=max(cfg.m, m))
        except Exception as e:  # the bound is then the 1-D one
            note = f"σ bound without the arm's mass rule ({type(e).__name__})"
    b, k = float(cfg.b), float(cfg.k)
    if int(getattr(cfg, "n_adapt", 0)) == 0 or not hasattr(cfg, "bounds"):
        return ControllerParams(b=b, k=k, bounds=None, note=note)

    def bounds(k_e: float) -> tuple[float, float]:
        bd = cfg.bounds(k_e)
        return float(bd.lo), float(bd.hi)

    return ControllerParams(b=b, k=k, bounds=bounds, note=note)


def _sigma_bound(params: ControllerParams, which: int) -> Callable[[Trace, int, int], Array]:
    cache: dict[float, tuple[float, float]] = {}
    assert params.bounds is not None
    fn = params.bounds

    def get(tr: Trace, a: int, b: int) -> Array:
        k_e = _f64(tr.k_e[a:b])
        out = np.empty(k_e.size)
        for v in np.unique(k_e):
            key = float(v)
            if key not in cache:
                cache[key] = fn(key) if math.isfinite(key) and key > 0 else (math.nan, math.nan)
            out[k_e == v] = cache[key][which]
        return out

    return get


def _times_param(p: float, name: str) -> Callable[[Trace, int, int], Array]:
    return lambda tr, a, b: _f64(tr.controller[name][a:b]) * p


def _compensation(params: ControllerParams) -> Callable[[Trace, int, int], Array]:
    def get(tr: Trace, a: int, b: int) -> Array:
        out = np.zeros(b - a)
        if "gamma_b" in tr.controller:
            out += params.b * _f64(tr.controller["gamma_b"][a:b])
        if "gamma_k" in tr.controller:
            out += params.k * _f64(tr.controller["gamma_k"][a:b])
        return out

    return get


# ----------------------------------------------------------------------------------------
# the views

#: Colours: the desired force black/grey, measured blue, true orange, bounds red.
C_FD_RAW: RGB = (150, 150, 150)
C_FD: RGB = (30, 30, 30)
C_MEAS: RGB = (31, 119, 180)
C_TRUE: RGB = (255, 127, 14)
C_BOUND: RGB = (214, 39, 40)


def schedule_changes(scenario: Mapping[str, Any], table: str, key: str) -> bool:
    """Whether the scenario's ``table.key`` schedule has more than one distinct value (or,
    for the force, a sine term)."""
    t = scenario.get(table)
    if not isinstance(t, Mapping):
        return False
    vals = t.get(key) or []
    if table == "force" and any(float(a) != 0.0 for a in t.get("amplitude") or []):
        return True
    return len({float(v) for v in vals}) > 1


def signal_views(
    trace: Trace, scenario: Mapping[str, Any], level: str, params: ControllerParams | None
) -> list[SignalView]:
    """The time-series views of a run, in layout order; a series whose data the trace lacks
    is left out, and so is a view left with no series. ``trace`` may be the preallocated
    trace of a running loop (only its fields are looked at)."""
    ctl = trace.controller
    views: list[SignalView] = [
        SignalView(
            "Force [N]",
            "/force",
            (
                Series("/force/fd_raw", "f_d desired [N]", C_FD_RAW, _col("fd_raw"), 1.0),
                Series("/force/fd_smooth", "f_d smoothed (NTD) [N]", C_FD, _col("fd_smooth"), 1.0),
                Series("/force/measured", "f measured [N]", C_MEAS, _col("f_meas")),
                Series("/force/true", "f true [N]", C_TRUE, _col("f_true")),
            ),
        ),
        SignalView(
            "Force error f_d − f [N]",
            "/force_error",
            (
                Series(
                    "/force_error/measured",
                    "f_d − f measured [N]",
                    C_MEAS,
                    lambda tr, a, b: _f64(tr.fd_raw[a:b]) - _f64(tr.f_meas[a:b]),
                ),
                Series(
                    "/force_error/true",
                    "f_d − f true [N]",
                    C_TRUE,
                    lambda tr, a, b: _f64(tr.fd_raw[a:b]) - _f64(tr.f_true[a:b]),
                ),
            ),
        ),
    ]
    tang: list[Series] = []
    if getattr(trace, "f_contact", None) is not None:
        tang.append(Series("/tangential/contact", "|f_t| contact [N]", C_TRUE,
                           _tangential("f_contact")))  # fmt: skip
    if trace.f_sensor is not None:
        tang.append(Series("/tangential/sensor", "|f_t| F/T sensor [N]", C_MEAS,
                           _tangential("f_sensor")))  # fmt: skip
    if tang:
        views.append(SignalView("Tangential force |f_t| [N]", "/tangential", tuple(tang),
                                legend="RightTop"))  # fmt: skip
    sigma: list[Series] = []
    if "sigma" in ctl:
        sigma.append(Series("/sigma/value", "σ [-]", (44, 160, 44), _ctl("sigma"), 2.0))
        if params is not None and params.bounds is not None:
            sigma.append(Series("/sigma/bound_hi", "Routh bound σ_max [-]", C_BOUND,
                                _sigma_bound(params, 1), 1.0))  # fmt: skip
            sigma.append(Series("/sigma/bound_lo", "Routh bound σ_min [-]", (240, 150, 150),
                                _sigma_bound(params, 0), 1.0))  # fmt: skip
    if sigma:
        name = "σ [-] (green), Routh bounds (red)" if len(sigma) > 1 else "Update rate σ [-]"
        views.append(SignalView(name, "/sigma", tuple(sigma), legend="hidden"))
    if params is not None and ("gamma_b" in ctl or "gamma_k" in ctl):
        adapt: list[Series] = []
        if "gamma_b" in ctl:
            adapt.append(Series("/adaptive/b_gamma_b", "b·Γ_b [N]", (148, 103, 189),
                                _times_param(params.b, "gamma_b")))  # fmt: skip
        if "gamma_k" in ctl:
            adapt.append(Series("/adaptive/k_gamma_k", "k·Γ_k [N]", (140, 86, 75),
                                _times_param(params.k, "gamma_k")))  # fmt: skip
        adapt.append(Series("/adaptive/compensation", "b·Γ_b + k·Γ_k [N]", (30, 30, 30),
                            _compensation(params), 2.0))  # fmt: skip
        views.append(SignalView("Adaptive compensation b·Γ_b + k·Γ_k [N]", "/adaptive",
                                tuple(adapt)))  # fmt: skip
    views.append(SignalView("Command ê [mm]", "/command", (
        Series("/command/e_hat", "ê [mm]", (23, 190, 207), _col("e_hat", 1e3), 2.0),
    )))  # fmt: skip
    if "integral" in ctl:
        views.append(SignalView("Integral ∫(f_d − f) dt [N s]", "/integral", (
            Series("/integral/value", "∫Δf dt [N s]", (227, 119, 194), _ctl("integral"), 2.0),
        )))  # fmt: skip
    if schedule_changes(scenario, "stiffness", "values"):
        views.append(SignalView("Environment stiffness k_e [N/m]", "/stiffness", (
            Series("/stiffness/k_e", "k_e [N/m]", (100, 100, 100), _col("k_e"), 2.0),
        )))  # fmt: skip
    if trace.q is not None:
        colors = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40),
                  (148, 103, 189), (140, 86, 75), (227, 119, 194))  # fmt: skip
        q = tuple(
            Series(f"/joints/q{i}", f"q{i} [rad]", colors[i % 7], partial(_joint, i), 1.0)
            for i in range(trace.q.shape[1])
        )
        views.append(SignalView("Joints q [rad]", "/joints", q))
    return [v for v in views if v.series]


def contact_changes(contact: Any, first: bool) -> tuple[NDArray[np.int64], list[str]]:
    """Rows where ``contact`` (k,) changes, and the new states ("contact" / "free"); the
    first row counts as a change when ``first``."""
    c = np.asarray(contact, dtype=bool)
    if c.size == 0:
        return np.zeros(0, dtype=np.int64), []
    idx = np.flatnonzero(np.diff(c.astype(np.int8))) + 1
    if first:
        idx = np.concatenate(([0], idx))
    return idx.astype(np.int64), ["contact" if c[i] else "free" for i in idx]
