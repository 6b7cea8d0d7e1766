"""The planned tool axis of a wiping run, and the tool-tip target that makes the contact
independent of it.

The tool is a sphere: its contact with a surface depends only on where its *centre* is,
not on how it is tilted. The IK, however, steers the tool-tip site (the lowest point of the
sphere on the tool axis), so with a tilt error α between the tool axis and −n the centre
sits R(1 − cos α) lower than intended (R the sphere radius) and slides R sin α along the
surface: 37 µm (0.37 N at 10 000 N/m) at α = 3.5°. :func:`tip_targets` therefore places the
tip so that the centre is where the contact wants it for the axis the tool will actually
have: tip = p_s − ê n + R (n + z) (= p_s − ê n when z = −n). With it, the tool axis is free
to differ from −n without changing the force.

And it must differ where following the normal exactly is beyond the arm: the tilt rate of
the surface normal along the path is v κ (κ the curvature along the path): 2 rad/s on the
default complex surface at 10 cm/s, 3 rad/s at the paper's 15 cm/s. In the wiping postures
the Panda's wrist (joint 6, 2.61 rad/s, the IK allows 0.8 of it) needs about 1.3 times the
tilt rate, so the IK saturated, the tilt fell behind, and when it caught up the joint
speeds reversed within a few milliseconds: a servo lag of 2.5 mm and a 10 N force spike
(docs/arm.md, "Tool axis"). :func:`plan_tool_axis` plans the axis from the (known) path
instead: the normal sequence smoothed in time (zero phase, Gaussian) just enough that the
planned tilt rate stays below ``rate_max``. The planned axis follows the surface's shape
and lets its short ripple go; the position and the force do not lag.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

Arr = NDArray[np.float64]

SIGMA_LADDER: tuple[float, ...] = tuple(0.0025 * 2.0 ** (k / 2.0) for k in range(16))
"""Smoothing widths tried [s]: 2.5 ms to 0.45 s in steps of sqrt(2)."""


def tilt_rates(z: Arr, dt: float) -> Arr:
    """Angular rate [rad/s] of a sequence of unit axes ``z`` (k, 3) sampled every ``dt`` [s],
    (k − 1,): the angle between successive axes over ``dt``."""
    c = np.einsum("ij,ij->i", z[1:], z[:-1])
    s = np.linalg.norm(np.cross(z[:-1], z[1:]), axis=1)
    return np.arctan2(s, c) / dt


def gaussian_smoother(z: Arr, pad: int):
    """A function ``sigma_samples -> (k, 3)``: ``z`` (k, 3) convolved with a Gaussian of
    that width [samples], edges continued with their end values (``scipy.ndimage``'s
    ``mode="nearest"``), through one FFT of the padded sequence (each width then costs one
    inverse FFT: ~0.3 ms for a 3 s run, where a direct convolution at 0.1 s costs ~5 ms).
    ``pad`` [samples] must cover the widest kernel's support (4 sigma)."""
    k = z.shape[0]
    zp = np.pad(z, ((pad, pad), (0, 0)), mode="edge")
    n = zp.shape[0]
    nfft = 1 << (n - 1).bit_length()
    zp = np.pad(zp, ((0, nfft - n), (0, 0)), mode="edge")  # the tail continues the end value
    spec = np.fft.rfft(zp, axis=0)
    w = 2.0 * math.pi * np.fft.rfftfreq(nfft)  # [rad/sample]

    def smooth(sigma: float) -> Arr:
        out = np.fft.irfft(spec * np.exp(-0.5 * (w * sigma) ** 2)[:, None], n=nfft, axis=0)
        return out[pad : pad + k]

    return smooth


def plan_tool_axis(z_raw: Arr, dt: float, rate_max: float) -> tuple[Arr, float]:
    """The planned tool axis along a path, and the smoothing width used.

    Args:
        z_raw: the axis that follows the surface exactly, −n per tick (k, 3), unit rows.
        dt: the tick [s].
        rate_max: largest planned tilt rate [rad/s] (``math.inf``: no smoothing).

    Returns:
        ``(z, sigma)``: unit axes (k, 3) and the Gaussian width [s] (0 when ``z_raw``
        already stays below ``rate_max``; the narrowest of :data:`SIGMA_LADDER` that keeps
        the rate below it, found by bisection; the widest if none does, which still lowers
        the rate).
    """
    z_raw = np.asarray(z_raw, dtype=float)
    if z_raw.shape[0] < 2 or not math.isfinite(rate_max) or tilt_rates(z_raw, dt).max() <= rate_max:
        return z_raw, 0.0
    smooth = gaussian_smoother(z_raw, math.ceil(4.0 * SIGMA_LADDER[-1] / dt))

    def planned(i: int) -> tuple[Arr, bool]:
        z = smooth(SIGMA_LADDER[i] / dt)
        z /= np.linalg.norm(z, axis=1)[:, None]
        return z, bool(tilt_rates(z, dt).max() <= rate_max)

    # the rate falls with the width (a Gaussian's gain exp(-(ω σ)²/2) at every frequency)
    lo, hi = 0, len(SIGMA_LADDER) - 1
    z_hi, ok = planned(hi)
    if not ok:
        return z_hi, SIGMA_LADDER[hi]
    while lo < hi:
        mid = (lo + hi) // 2
        z_mid, ok = planned(mid)
        if ok:
            hi, z_hi = mid, z_mid
        else:
            lo = mid + 1
    return z_hi, SIGMA_LADDER[hi]


def tip_targets(p_s: Arr, n: Arr, z: Arr, radius: float) -> Arr:
    """Tool-tip targets [m] (k, 3) at ê = 0 for surface points ``p_s`` (k, 3), outward
    normals ``n`` (k, 3) and tool axes ``z`` (k, 3): the sphere centre R along n above
    the point, the tip R along z from the centre (module docstring). Subtract ê n for the
    controller's offset."""
    return p_s + radius * (n + z)
