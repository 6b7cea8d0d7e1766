"""Force-tracking metrics, defined once for both levels (see docs/metrics.md).

All take a time vector t [s] (uniform step), the raw desired force f_d [N], a force f [N]
(measured or true), and a contact flag; switching times of the force or stiffness profile
split the run into segments. The first segment starts at t = 0, so its settling time
includes the approach.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import asdict, dataclass, field

import numpy as np

SETTLE_BAND_REL = 0.02  # settling band: 2 % of the segment's mean |f_d| ...
SETTLE_BAND_MIN = 0.1  # ... but at least 0.1 N [N] ...
SETTLE_NOISE_K = 5.0  # ... and at least k σ_noise of the force in the steady window
SS_WINDOW = 0.2  # steady-state window: the last 0.2 s of each segment [s]
MAD_TO_SIGMA = 1.4826  # σ of a normal distribution per median absolute deviation


def no_worse(value: float, reference: float) -> bool:
    """``value`` is no worse (not larger) than ``reference`` within the comparison
    tolerance of 1 % or 5 mN, whichever is larger (a difference below it is not a
    difference): the rule of the held-out and validation comparisons of the σ ANFIS
    against fixed σ (docs/anfis-training.md)."""
    return value <= reference + max(0.01 * abs(reference), 0.005)


def clearly_better(value: float, reference: float) -> bool:
    """``value`` is below ``reference`` by more than the tolerance of :func:`no_worse`."""
    return value < reference - max(0.01 * abs(reference), 0.005)


@dataclass(frozen=True, slots=True)
class SegmentMetrics:
    """Metrics of one segment [t_start, t_end) of a run."""

    t_start: float  # [s]
    t_end: float  # [s]
    overshoot: float  # max(f − f_d) over the segment, >= 0 [N]
    settling_time: float  # from t_start until |f − f_d| stays in the band; NaN: never [s]
    ss_error: float  # mean |f − f_d| over the segment's last SS_WINDOW [N]
    ss_bias: float  # mean (f − f_d) over the same window [N]
    # what happened in the segment (for the reports' "why it differs"):
    t_peak: float = math.nan  # time of the overshoot's peak; NaN when there is none [s]
    f_d_step: float = 0.0  # step of f_d at t_start (new − old), 0 when f_d did not step [N]
    k_e_step: float = math.nan  # change of k_e at t_start [N/m]; NaN when k_e is unknown
    k_e_kick: float = math.nan  # force that change adds at once, f⁻ Δk_e / k_e⁻ [N]
    t_out_of_contact: float = math.nan  # time out of contact after first contact [s]
    noise_sigma: float = math.nan  # σ of the force's noise in the steady window [N]
    settle_band: float = math.nan  # half-width of the settling band [N]


@dataclass(frozen=True, slots=True)
class Metrics:
    """Metrics of a whole run (forces in N, times in s)."""

    overshoot: float  # max over the segments' overshoots (each in its step's direction)
    settling_time: float  # of the first segment, from t = 0
    ss_error: float  # mean |f − f_d| over the last SS_WINDOW of the run
    ss_bias: float  # signed mean over the same window
    rmse: float  # sqrt(mean (f − f_d)^2) from first contact to the end
    iae: float  # ∫ |f − f_d| dt from first contact to the end [N s]
    peak_force: float  # max f
    t_first_contact: float  # NaN when there was no contact
    t_out_of_contact: float  # time out of contact after first contact
    segments: tuple[SegmentMetrics, ...] = field(default_factory=tuple)
    noise_sigma: float = math.nan  # σ of the force's noise over the last SS_WINDOW [N]
    settle_band: float = math.nan  # the settling band of ``settling_time`` [N]

    def as_dict(self, prefix: str = "") -> dict[str, float]:
        """Flat mapping for tables: run metrics, then ``seg{i}_{name}`` per segment."""
        d = {f"{prefix}{k}": v for k, v in asdict(self).items() if k != "segments"}
        for i, s in enumerate(self.segments):
            for k, v in asdict(s).items():
                d[f"{prefix}seg{i}_{k}"] = v
        return d


# The run metrics a person reads first, in the order ``avic run`` prints them and the
# Rerun recording's text view lists them: (label with unit, Metrics attribute).
METRIC_ROWS: tuple[tuple[str, str], ...] = (
    ("overshoot [N]", "overshoot"),
    ("settling time [s]", "settling_time"),
    ("steady-state error [N]", "ss_error"),
    ("RMSE [N]", "rmse"),
    ("IAE [N s]", "iae"),
    ("peak force [N]", "peak_force"),
    ("first contact [s]", "t_first_contact"),
    ("out of contact [s]", "t_out_of_contact"),
)


def metric_rows(true: Metrics, measured: Metrics) -> list[tuple[str, float, float]]:
    """(label, value on the true force, value on the measured force) per row of
    :data:`METRIC_ROWS`: the one list both the CLI summary and the recording show."""
    return [(label, getattr(true, k), getattr(measured, k)) for label, k in METRIC_ROWS]


def settling_time(t: np.ndarray, err: np.ndarray, band: float) -> float:
    """Time from t[0] after which |err| <= band until the end; NaN if the last sample is out.

    Args:
        t: (n,) times [s]; err: (n,) error [N]; band: half-width [N].
    """
    out = np.abs(err) > band
    if out.size == 0 or out[-1]:
        return math.nan
    idx = np.flatnonzero(out)
    if idx.size == 0:
        return 0.0
    return float(t[idx[-1] + 1] - t[0])


def noise_sigma(f: np.ndarray) -> float:
    """Standard deviation [N] of the white noise on a force signal f (n,) [N].

    From the signal's high-frequency residual, its second difference f[i+1] − 2 f[i] + f[i−1]
    (variance 6 σ² for white noise; a smooth force, a step response or a slow sine adds
    almost nothing at 1 kHz), with the median absolute deviation for a spread that single
    spikes (an impact, a contact chatter) do not inflate. 0 for fewer than 5 samples.
    """
    f = np.asarray(f, dtype=float)
    if f.size < 5:
        return 0.0
    d2 = f[2:] - 2.0 * f[1:-1] + f[:-2]
    mad = float(np.median(np.abs(d2 - np.median(d2))))
    return MAD_TO_SIGMA * mad / math.sqrt(6.0)


def settle_band(f_d: np.ndarray, sigma: float) -> float:
    """Half-width [N] of the settling band of a segment: max(2 % of its mean |f_d|, 0.1 N,
    k σ_noise) (``SETTLE_BAND_REL``, ``SETTLE_BAND_MIN``, ``SETTLE_NOISE_K``)."""
    rel = SETTLE_BAND_REL * float(np.mean(np.abs(f_d))) if np.size(f_d) else 0.0
    return max(rel, SETTLE_BAND_MIN, SETTLE_NOISE_K * sigma)


def segment_metrics(t: np.ndarray, f_d: np.ndarray, f: np.ndarray, t0: float, t1: float,
                    after: float = -math.inf, direction: float = 1.0, f_d_step: float = 0.0,
                    k_e_step: float = math.nan, k_e_kick: float = math.nan,
                    contact: np.ndarray | None = None) -> SegmentMetrics:  # fmt: skip
    """Metrics on [t0, t1).

    Overshoot is taken in the direction of the change that opened the segment
    (``direction`` +1: the force rose to f_d, so overshoot is max(f − f_d); −1: it fell, so
    max(f_d − f)), and only on samples at or after ``after`` [s] (first contact). The
    settling band widens to ``SETTLE_NOISE_K`` σ of the force's noise in the steady window
    (:func:`settle_band`). ``f_d_step`` [N], ``k_e_step`` [N/m] and ``k_e_kick`` [N] are
    recorded as given;
    ``contact`` (n,) bool, when given, yields the time out of contact after ``after``.
    """
    sel = (t >= t0) & (t < t1)
    ts, e = t[sel], f[sel] - f_d[sel]
    if ts.size == 0:
        nan = math.nan
        return SegmentMetrics(
            t0, t1, nan, nan, nan, nan, f_d_step=f_d_step, k_e_step=k_e_step, k_e_kick=k_e_kick
        )
    ov_sel = ts >= after
    overshoot, t_peak = 0.0, math.nan
    if ov_sel.any():
        de = direction * e[ov_sel]
        j = int(np.argmax(de))
        if de[j] > 0.0:
            overshoot, t_peak = float(de[j]), float(ts[ov_sel][j])
    w = ts >= ts[-1] - SS_WINDOW
    sigma = noise_sigma(f[sel][w])
    band = settle_band(f_d[sel], sigma)
    ts_settle = settling_time(ts, e, band)
    out = math.nan
    if contact is not None:
        dt = float(t[1] - t[0]) if t.size > 1 else 0.0
        out = float(np.count_nonzero(~contact[sel][ov_sel]) * dt)
    return SegmentMetrics(
        t_start=t0,
        t_end=t1,
        overshoot=overshoot,
        settling_time=ts_settle + (ts[0] - t0) if not math.isnan(ts_settle) else math.nan,
        ss_error=float(np.mean(np.abs(e[w]))),
        ss_bias=float(np.mean(e[w])),
        t_peak=t_peak,
        f_d_step=f_d_step,
        k_e_step=k_e_step,
        k_e_kick=k_e_kick,
        t_out_of_contact=out,
        noise_sigma=sigma,
        settle_band=band,
    )


def _step(t: np.ndarray, f_d: np.ndarray, t0: float) -> float:
    """The step of f_d at t0 (new − old) [N]; 0 when f_d did not step (a smooth profile
    changes by much less in one sample than a step) and at t = 0."""
    i = int(np.searchsorted(t, t0))
    if i < 2 or i >= t.size:
        return 0.0
    jump = float(f_d[i] - f_d[i - 1])
    drift = abs(float(f_d[i - 1] - f_d[i - 2]))  # the change a smooth profile makes in one sample
    return jump if abs(jump) > 10.0 * drift + 1e-9 else 0.0


def _direction(t: np.ndarray, f_d: np.ndarray, t0: float) -> float:
    """+1 if f_d stepped up (or did not step) at t0, −1 if it stepped down; +1 at t = 0."""
    return -1.0 if _step(t, f_d, t0) < 0.0 else 1.0


def _k_e_change(t: np.ndarray, k_e: np.ndarray | None, f: np.ndarray,
                t0: float) -> tuple[float, float]:  # fmt: skip
    """(change of k_e at t0 [N/m], the force it adds at once [N]): a spring pressed to
    penetration p carries f⁻ = k_e⁻ p, so at unchanged p the force jumps by f⁻ Δk_e / k_e⁻.
    (0, 0) at t = 0; (NaN, NaN) without k_e."""
    if k_e is None:
        return math.nan, math.nan
    i = int(np.searchsorted(t, t0))
    if i < 1 or i >= t.size:
        return 0.0, 0.0
    dk = float(k_e[i] - k_e[i - 1])
    kick = float(f[i - 1]) * dk / float(k_e[i - 1]) if k_e[i - 1] > 0 else math.nan
    return dk, kick


def compute(t: np.ndarray, f_d: np.ndarray, f: np.ndarray, contact: np.ndarray,
            breakpoints: tuple[float, ...] = (), k_e: np.ndarray | None = None) -> Metrics:  # fmt: skip
    """All metrics of a run.

    Args:
        t: (n,) uniform times [s]; f_d: (n,) raw desired force [N]; f: (n,) force [N];
        contact: (n,) bool; breakpoints: switching times of f_d or k_e [s];
        k_e: (n,) environment stiffness [N/m], when known (for the segments' ``k_e_step``).
    """
    t = np.asarray(t, dtype=float)
    f_d = np.asarray(f_d, dtype=float)
    f = np.asarray(f, dtype=float)
    contact = np.asarray(contact, dtype=bool)
    n = t.size
    dt = float(t[1] - t[0]) if n > 1 else 0.0
    t_end = float(t[-1]) + dt if n else 0.0
    if contact.any():
        i0 = int(np.argmax(contact))
        t_c = float(t[i0])
    else:
        i0, t_c = n, math.nan
    edges = [0.0, *[b for b in breakpoints if 0.0 < b < t_end], t_end]
    after = t_c if not math.isnan(t_c) else math.inf
    k_arr = None if k_e is None else np.asarray(k_e, dtype=float)
    segs = tuple(
        segment_metrics(
            t,
            f_d,
            f,
            a,
            b,
            after=after,
            direction=_direction(t, f_d, a),
            f_d_step=_step(t, f_d, a),
            k_e_step=_k_e_change(t, k_arr, f, a)[0],
            k_e_kick=_k_e_change(t, k_arr, f, a)[1],
            contact=contact,
        )
        for a, b in itertools.pairwise(edges)
    )
    e = (f - f_d)[i0:]
    nan = math.nan
    whole = segment_metrics(t, f_d, f, 0.0, t_end, after=after)
    return Metrics(
        overshoot=max((s.overshoot for s in segs if not math.isnan(s.overshoot)), default=nan),
        settling_time=segs[0].settling_time if segs else nan,
        ss_error=whole.ss_error,
        ss_bias=whole.ss_bias,
        rmse=float(np.sqrt(np.mean(e**2))) if e.size else nan,
        iae=float(np.sum(np.abs(e)) * dt) if e.size else nan,
        peak_force=float(f.max()) if n else nan,
        t_first_contact=t_c,
        t_out_of_contact=float(np.count_nonzero(~contact[i0:]) * dt) if e.size else nan,
        segments=segs,
        noise_sigma=whole.noise_sigma,
        settle_band=segs[0].settle_band if segs else nan,
    )
