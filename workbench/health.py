"""The health verdict of a run: are its numbers the controller's, or the simulation's?

A pure function of the trace (:func:`assess`), on both levels. Each check is a measured
figure against a documented threshold (:class:`HealthConfig`, defaults and their reasons
in docs/metrics.md, "Health"); a run is ``healthy`` when every figure is within its
threshold, else ``suspect`` with one reason per figure beyond it. Checks:

* ``contact_loss`` — fraction of the samples after first contact out of contact (the
  ``impact`` window of the touch-down itself left out: a bounce there is the approach's,
  measured by ``peak`` and the overshoot);
* ``spikes`` — samples where the true force departs from its moving median (window
  ``spike_window``) by more than max(``spike_abs``, ``spike_rel`` · |f_d|) (arm only);
* ``sensor_blind`` — time the controller's reading was NaN or stale (older than
  ``stale_after``, a dropout or a lost sensor) (arm only; needs ``trace.sensor_age``);
* ``saturation`` — largest tangential distance between the tool and its target (the IK
  clamped the step to the joint speed or position limits, or the servo could not follow)
  (arm only);
* ``arm_clearance`` — the smallest distance between the arm's links and the surface its
  collision guard measured (``trace.arm_clearance``; a link touching the surface loads it
  beside the tool) (arm only);
* ``peak`` — peak true force after first contact over the largest desired force;
* ``chatter`` — RMS of the true force minus its moving average (window
  ``chatter_window``: the energy above about 1/window), over the contact phase without
  the ``settle`` after first contact and after each switch of the force or stiffness
  profile (a step response is not chatter).

The status of a run (``ok``/``stopped``) says whether it ran to the end; the verdict says
whether what it measured can be trusted.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any, Literal

import numpy as np
from avic.core.config import Config, param
from avic.core.trace import Trace
from numpy.typing import NDArray

Level = Literal["1d", "arm"]

CHECKS: tuple[str, ...] = (
    "contact_loss",
    "spikes",
    "sensor_blind",
    "saturation",
    "arm_clearance",
    "peak",
    "chatter",
)
"""Every check, in the order of the reasons."""

LEVEL_CHECKS: dict[str, tuple[str, ...]] = {
    "1d": ("contact_loss", "peak", "chatter"),
    "arm": CHECKS,
}
"""The checks each level runs (the 1-D model has no sensor, IK or servo to saturate, and
its contact model has no single-step artefacts to look for)."""


@dataclass(frozen=True, kw_only=True)
class HealthConfig(Config):
    """Thresholds of the health checks (docs/metrics.md, "Health", gives the reasons)."""

    contact_loss_max: float = param(
        0.001, lo=0.0, hi=1.0, doc="largest fraction of samples out of contact after first contact"
    )
    spike_window: float = param(0.02, lo=0.001, hi=1.0, unit="s", doc="moving-median window")
    spike_abs: float = param(
        2.0, lo=0.0, unit="N", doc="a departure from the moving median beyond this is a spike ..."
    )
    spike_rel: float = param(0.1, lo=0.0, hi=10.0, doc="... or beyond this fraction of |f_d|")
    spikes_max: int = param(0, lo=0, doc="largest number of spike samples")
    stale_after: float = param(
        0.005, lo=0.0, unit="s", doc="a reading older than this is stale (blind)"
    )
    blind_max: float = param(
        0.005, lo=0.0, unit="s", doc="largest total time with a NaN or stale reading"
    )
    tracking_max: float = param(
        0.002, lo=0.0, unit="m", doc="largest tangential distance between tool and target"
    )
    tracking_skip: float = param(
        0.05, lo=0.0, unit="s", doc="start of the run left out of the tracking check"
    )
    peak_ratio_max: float = param(
        1.6, lo=1.0, doc="largest peak true force over the largest desired force"
    )
    chatter_window: float = param(
        0.02, lo=0.001, hi=1.0, unit="s", doc="moving-average window of the chatter check"
    )
    chatter_abs: float = param(0.5, lo=0.0, unit="N", doc="largest chatter RMS ...")
    chatter_rel: float = param(0.025, lo=0.0, doc="... or this fraction of the mean |f_d|")
    settle: float = param(
        0.1, lo=0.0, unit="s", doc="left out of the chatter check after contact and switches"
    )
    impact: float = param(
        0.02, lo=0.0, unit="s",
        doc="left out of the contact-loss and spike checks after first contact (the touch-down)",
    )  # fmt: skip
    clearance_min: float = param(
        0.005, lo=0.0, unit="m",
        doc="smallest distance allowed between an arm link and the surface (the collision "
        "guard's; the start is refused nearer, avic.scenario.CLEARANCE)",
    )  # fmt: skip


@dataclass(frozen=True, slots=True)
class Finding:
    """One check of one run."""

    check: str  # one of CHECKS
    value: float  # the measured figure (unit below); NaN: not measurable (e.g. no contact)
    limit: float  # the threshold it is compared with
    unit: str
    suspect: bool
    text: str  # one line for the reasons

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True, slots=True)
class Health:
    """The verdict of a run and its figures."""

    findings: tuple[Finding, ...]

    @property
    def verdict(self) -> Literal["healthy", "suspect"]:
        return "suspect" if any(f.suspect for f in self.findings) else "healthy"

    @property
    def reasons(self) -> tuple[str, ...]:
        """One line per figure beyond its threshold (empty when healthy)."""
        return tuple(f.text for f in self.findings if f.suspect)

    @property
    def suspect_checks(self) -> tuple[str, ...]:
        return tuple(f.check for f in self.findings if f.suspect)

    def figures(self) -> dict[str, float]:
        return {f.check: f.value for f in self.findings}

    def as_dict(self) -> dict[str, Any]:
        """What ``metrics.json`` holds under ``health``."""
        return {
            "verdict": self.verdict,
            "reasons": list(self.reasons),
            "figures": {f.check: f.as_dict() for f in self.findings},
        }

    def line(self) -> str:
        """One line for ``avic run``."""
        if not self.reasons:
            return "health: healthy"
        return "health: suspect: " + "; ".join(self.reasons)


# ----------------------------------------------------------------------------------------
# pure helpers over arrays


def _odd_window(window: float, dt: float) -> int:
    """Samples of a centred window of ``window`` [s] at step ``dt`` (odd, >= 1)."""
    n = max(1, round(window / dt))
    return n + 1 - n % 2


def moving_median(f: NDArray[np.float64], n: int) -> NDArray[np.float64]:
    """Centred moving median of ``f`` (k,) over ``n`` samples (odd), edges padded."""
    if n <= 1 or f.size == 0:
        return f.copy()
    h = n // 2
    fp = np.pad(f, (h, h), mode="edge")
    return np.median(np.lib.stride_tricks.sliding_window_view(fp, n), axis=1)


def moving_average(f: NDArray[np.float64], n: int) -> NDArray[np.float64]:
    """Centred moving average of ``f`` (k,) over ``n`` samples (odd), edges padded."""
    if n <= 1 or f.size == 0:
        return f.copy()
    h = n // 2
    c = np.concatenate([[0.0], np.cumsum(np.pad(f, (h, h), mode="edge"))])
    return (c[n:] - c[:-n]) / n


def segment_median(
    f: NDArray[np.float64], t: NDArray[np.float64], breaks: Sequence[float], n: int
) -> NDArray[np.float64]:
    """:func:`moving_median` of ``f`` (k,) taken within each segment between the switching
    times ``breaks`` [s] (a segment starts at the first sample after its switch, edges padded
    inside it): the window never straddles a scheduled step of f_d or k_e, so a step that
    the force then follows monotonically is no departure, while a single-sample drop or a
    ringing inside a segment still is."""
    if f.size < 2:
        return f.copy()
    half = 0.5 * float(t[1] - t[0])  # the sample at the switch time itself is the old segment's
    cuts = sorted({int(np.searchsorted(t, b + half)) for b in breaks} - {0, f.size})
    out = np.empty_like(f)
    for a, b in zip([0, *cuts], [*cuts, f.size], strict=True):
        out[a:b] = moving_median(f[a:b], n)
    return out


def _first_contact(contact: NDArray[np.bool_]) -> int:
    return int(np.argmax(contact)) if contact.any() else contact.size


# ----------------------------------------------------------------------------------------
# the checks


def _impact_end(tr: Trace, cfg: HealthConfig, i0: int, dt: float) -> int:
    """First sample after the touch-down window."""
    return min(len(tr), i0 + round(cfg.impact / dt)) if i0 < len(tr) else len(tr)


def _contact_loss(tr: Trace, cfg: HealthConfig, i0: int, dt: float) -> Finding:
    after = tr.contact[_impact_end(tr, cfg, i0, dt) :]
    frac = float(np.count_nonzero(~after) / after.size) if after.size else math.nan
    lim = cfg.contact_loss_max
    bad = frac > lim
    return Finding("contact_loss", frac, lim, "fraction", bool(bad),
                   f"contact lost {100 * frac:.2f} % of the time after first contact "
                   f"(> {100 * lim:g} %)")  # fmt: skip


def _spikes(tr: Trace, cfg: HealthConfig, i0: int, dt: float) -> Finding:
    f = np.asarray(tr.f_true, dtype=float)
    j = _impact_end(tr, cfg, i0, dt)
    med = segment_median(f, np.asarray(tr.t), tr.breakpoints, _odd_window(cfg.spike_window, dt))
    dev = np.abs(f - med)[j:]
    thr = np.maximum(cfg.spike_abs, cfg.spike_rel * np.abs(np.asarray(tr.fd_raw)[j:]))
    n = int(np.count_nonzero(dev > thr))
    worst = float(dev.max()) if dev.size else 0.0
    return Finding("spikes", float(n), float(cfg.spikes_max), "samples", n > cfg.spikes_max,
                   f"{n} force spike samples (largest departure {worst:.1f} N from the "
                   f"{1e3 * cfg.spike_window:g} ms moving median, threshold "
                   f"max({cfg.spike_abs:g} N, {100 * cfg.spike_rel:g} % of f_d))")  # fmt: skip


def _sensor_blind(tr: Trace, cfg: HealthConfig, dt: float) -> Finding:
    blind = ~np.isfinite(np.asarray(tr.f_meas, dtype=float))
    if tr.sensor_age is not None:
        blind |= np.asarray(tr.sensor_age) > cfg.stale_after + 1e-9
    t_blind = float(np.count_nonzero(blind) * dt)
    return Finding("sensor_blind", t_blind, cfg.blind_max, "s", t_blind > cfg.blind_max + 1e-12,
                   f"sensor blind (NaN or older than {1e3 * cfg.stale_after:g} ms) for "
                   f"{1e3 * t_blind:.0f} ms (> {1e3 * cfg.blind_max:g} ms)")  # fmt: skip


def _saturation(tr: Trace, cfg: HealthConfig, dt: float) -> Finding:
    if tr.p_tool is None or tr.p_ref is None or tr.n_est is None:
        return Finding("saturation", math.nan, cfg.tracking_max, "m", False, "")
    e = np.asarray(tr.p_ref) - np.asarray(tr.p_tool)  # (n, 3)
    n = np.asarray(tr.n_est)
    e_t = e - np.sum(e * n, axis=1)[:, None] * n
    d = np.linalg.norm(e_t, axis=1)[round(cfg.tracking_skip / dt) :]
    worst = float(d.max()) if d.size else 0.0
    return Finding("saturation", worst, cfg.tracking_max, "m", worst > cfg.tracking_max,
                   f"IK or servo saturation: the tool was {1e3 * worst:.1f} mm from its target "
                   f"along the surface (> {1e3 * cfg.tracking_max:g} mm)")  # fmt: skip


def _arm_clearance(tr: Trace, cfg: HealthConfig) -> Finding:
    c = math.nan if tr.arm_clearance is None else float(tr.arm_clearance)
    return Finding("arm_clearance", c, cfg.clearance_min, "m", c < cfg.clearance_min,
                   f"an arm link came within {1e3 * c:.1f} mm of the surface "
                   f"(< {1e3 * cfg.clearance_min:g} mm; the tool's force is not all the "
                   "surface carried)")  # fmt: skip


def _peak(tr: Trace, cfg: HealthConfig, i0: int) -> Finding:
    f = np.asarray(tr.f_true, dtype=float)[i0:]
    fd = float(np.max(np.abs(tr.fd_raw))) if len(tr) else math.nan
    if not f.size or not fd > 0.0:
        return Finding("peak", math.nan, cfg.peak_ratio_max, "f_d", False, "")
    ratio = float(f.max()) / fd
    return Finding("peak", ratio, cfg.peak_ratio_max, "f_d", ratio > cfg.peak_ratio_max,
                   f"peak true force {f.max():.1f} N is {ratio:.2f} x the largest f_d "
                   f"{fd:g} N (> {cfg.peak_ratio_max:g} x)")  # fmt: skip


def _chatter(tr: Trace, cfg: HealthConfig, i0: int, dt: float) -> Finding:
    f = np.asarray(tr.f_true, dtype=float)
    r = f - moving_average(f, _odd_window(cfg.chatter_window, dt))
    keep = np.zeros(f.size, dtype=bool)
    keep[i0:] = True
    t = np.asarray(tr.t)
    for t_s in (t[i0] if i0 < f.size else math.inf, *tr.breakpoints):
        keep &= ~((t >= t_s) & (t < t_s + cfg.settle))
    fd_mean = float(np.mean(np.abs(tr.fd_raw[keep]))) if keep.any() else 0.0
    lim = max(cfg.chatter_abs, cfg.chatter_rel * fd_mean)
    rms = float(np.sqrt(np.mean(r[keep] ** 2))) if keep.any() else math.nan
    bad = rms > lim
    return Finding("chatter", rms, lim, "N", bool(bad),
                   f"chatter: {rms:.2f} N RMS of the force above ~{1 / cfg.chatter_window:g} Hz "
                   f"(> {lim:.2g} N)")  # fmt: skip


def verdict_text(trace: Trace, scenario: Mapping[str, Any]) -> str:
    """:meth:`Health.line` of a run from its trace and its scenario as plain data (the
    viewer's form, ``to_dict(scenario)``); the stale bound as in
    ``avic.runner.health_of``."""
    level = str(scenario.get("level", "1d"))
    cfg = HealthConfig()
    if level == "arm":
        arm = scenario.get("arm") or {}
        rate = float((arm.get("sensor") or {}).get("rate_hz", 1000.0))
        hold = 1.0 / rate + float(arm.get("control_dt", 0.001))
        cfg = cfg.replace(stale_after=max(cfg.stale_after, hold))
    return assess(trace, level, cfg).line()


def assess(trace: Trace, level: str, cfg: HealthConfig | None = None) -> Health:
    """The health of a run from its trace (the checks of ``LEVEL_CHECKS[level]``)."""
    cfg = cfg or HealthConfig()
    checks = LEVEL_CHECKS[level]
    n = len(trace)
    if n < 2:
        return Health(())
    dt = float(trace.t[1] - trace.t[0])
    i0 = _first_contact(np.asarray(trace.contact, dtype=bool))
    out: list[Finding] = []
    for name in checks:
        if name == "contact_loss":
            out.append(_contact_loss(trace, cfg, i0, dt))
        elif name == "spikes":
            out.append(_spikes(trace, cfg, i0, dt))
        elif name == "sensor_blind":
            out.append(_sensor_blind(trace, cfg, dt))
        elif name == "saturation":
            out.append(_saturation(trace, cfg, dt))
        elif name == "arm_clearance":
            out.append(_arm_clearance(trace, cfg))
        elif name == "peak":
            out.append(_peak(trace, cfg, i0))
        elif name == "chatter":
            out.append(_chatter(trace, cfg, i0, dt))
    return Health(tuple(out))
