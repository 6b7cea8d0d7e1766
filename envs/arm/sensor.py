"""Model of a 6-axis force/torque sensor between the flange and the cleaning tool.

Pure numpy, no MuJoCo: the environment reads MuJoCo's ideal ``force`` and ``torque``
sensors at the sensor site and feeds them to :meth:`FTSensor.update`.

Sign convention (checked numerically with a hanging mass, see ``tests/test_sensor.py``):
MuJoCo's ``force`` sensor at a site reports the interaction force between the site's body
(the child, here the tool) and its parent, expressed in the site frame, *acting on the
child*, i.e. the support the parent gives the tool. A tool of mass m hanging at rest reads
``-m g`` (``+m |g|`` upward in world coordinates); the ``torque`` sensor reads the matching
moment about the site, ``c × (-m g)``. At rest in contact the reading is therefore
``-(weight) - (environment force on the tool)``, and after gravity compensation it is the
wrench the tool exerts *on the environment*, at the sensor origin, in the sensor frame.
That is the convention of franka_ros' ``O_F_ext_hat_K`` ("forces applied by the robot to
the environment are positive"): pressing down on a table gives a force pointing down, into
the surface; :func:`normal_force` turns it into a positive pressing force.

Pipeline at each sensor sample (rate ``rate_hz``, phase locked to the first
:meth:`FTSensor.update` after :meth:`FTSensor.reset`)::

    ideal reading (MuJoCo convention)
      + tool weight model (gravity compensation: m Rᵀg and c × m Rᵀg)  -> contact wrench
      + bias                                                             (constant offset)
      + Gaussian noise (numpy Generator seeded from ``seed``)
      -> first-order IIR low-pass  y += α (x - y)   (α = 1: no filter)
      -> delay line of ``delay_samples`` sensor samples
      -> held until the next sample (zero-order hold)

MuJoCo's own sensor ``noise`` attribute adds nothing: since MuJoCo 3.1.4 it is only stored
in ``mjModel.sensor_noise`` for the user, so noise is added here, reproducibly.
Inertial forces of an accelerating tool are not compensated (as on a real sensor).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from avic.core.config import Config, param
from avic.envs.arm.wrench import STANDARD_GRAVITY
from numpy.typing import ArrayLike, NDArray

Vec = NDArray[np.float64]

_NOISE_BLOCK = 1024


@dataclass(frozen=True, kw_only=True)
class FTSensorConfig(Config):
    """A 6-axis F/T sensor with gravity compensation, bias, noise, low-pass, delay and rate."""

    tool_mass: float | None = param(
        None, lo=0.0, hi=50.0, unit="kg",
        doc="tool mass the gravity compensation assumes (the controller's calibration); "
        "unset: the identified mass of everything below the measuring face (the true tool)",
    )  # fmt: skip
    tool_com: tuple[float, float, float] | None = param(
        None, lo=-1.0, hi=1.0, unit="m",
        doc="tool centre of mass in the sensor frame the compensation assumes; unset: the "
        "identified one (the true tool)",
    )  # fmt: skip
    gravity: tuple[float, float, float] = param(
        STANDARD_GRAVITY, lo=-100.0, hi=100.0, unit="m/s^2", doc="gravity in the world frame"
    )
    bias_force: tuple[float, float, float] = param(
        (0.0, 0.0, 0.0), lo=-1000.0, hi=1000.0, unit="N", doc="constant force offset"
    )
    bias_torque: tuple[float, float, float] = param(
        (0.0, 0.0, 0.0), lo=-100.0, hi=100.0, unit="N*m", doc="constant torque offset"
    )
    noise_force_std: float = param(
        0.0, lo=0.0, hi=100.0, unit="N", doc="standard deviation of the force noise, per axis"
    )
    noise_torque_std: float = param(
        0.0, lo=0.0, hi=10.0, unit="N*m", doc="standard deviation of the torque noise, per axis"
    )
    filter_coefficient: float = param(
        1.0, lo=0.0, lo_open=True, hi=1.0, doc="IIR low-pass y += a (x - y); 1 = no filter"
    )
    delay_samples: int = param(0, lo=0, hi=10000, doc="transport delay in sensor samples")
    rate_hz: float = param(1000.0, lo=0.0, lo_open=True, hi=1e6, unit="Hz", doc="sample rate")
    seed: int = param(0, lo=0, hi=2**63 - 1, doc="seed of the noise generator")

    def calibrated(self, mass: float, com: Sequence[float]) -> FTSensorConfig:
        """This config with the unset calibration fields taken from an identification:
        ``mass`` [kg] and ``com`` [m] (sensor frame) of what hangs below the measuring face.
        Set fields stay as they are: a mis-set ``tool_mass`` then shows up as a force
        offset of (tool_mass − mass)·g along gravity, as on a real robot."""
        return self.replace(
            tool_mass=float(mass) if self.tool_mass is None else self.tool_mass,
            tool_com=tuple(float(v) for v in com) if self.tool_com is None else self.tool_com,
        )

    @property
    def cutoff_hz(self) -> float:
        """-3 dB frequency of the low-pass at ``rate_hz`` [Hz] (inf when α = 1)."""
        a = self.filter_coefficient
        if a >= 1.0:
            return math.inf
        # |H(e^{jw})|^2 = 1/2 for H(z) = a / (1 - (1-a) z^-1)
        c = 1.0 - a
        cos_w = (1.0 + c * c - 2.0 * a * a) / (2.0 * c)
        if cos_w <= -1.0:
            return self.rate_hz / 2.0
        return math.acos(cos_w) * self.rate_hz / (2.0 * math.pi)


class FTSensor:
    """Stateful sensor model; see the module docstring for the pipeline.

    The per-sample arithmetic runs on plain floats (a 3×3 rotation of g, a cross product,
    bias, noise, filter, ring buffer): about 5 µs per :meth:`update`, so it can run in a
    1 kHz loop next to ``mj_step``.
    """

    def __init__(self, config: FTSensorConfig) -> None:
        self.config = config
        self._period = 1.0 / config.rate_hz
        self._alpha = float(config.filter_coefficient)
        # an unset calibration compensates nothing here; the arm fills it in (calibrated())
        self._mass = float(config.tool_mass or 0.0)
        self._com = tuple(float(v) for v in (config.tool_com or (0.0, 0.0, 0.0)))
        self._gravity = tuple(float(v) for v in config.gravity)
        self._bias = [float(v) for v in config.bias_force + config.bias_torque]
        # gravity along z (g_x = g_y = 0) and no bias of -0.0: the weight's x and y products
        # (r g_x + r' g_y) are zeros, and a zero's sign cannot reach the output (each
        # component ends with + bias): the compensation leaves them out (the same floats)
        gx, gy, _ = self._gravity
        self._g_z = (gx == 0.0 and gy == 0.0
                     and not any(b == 0.0 and math.copysign(1.0, b) < 0.0 for b in self._bias))  # fmt: skip
        self._std = np.array(
            [config.noise_force_std] * 3 + [config.noise_torque_std] * 3, dtype=float
        )
        self._noisy = bool(np.any(self._std > 0.0))
        a = self._alpha
        # samples after which the filter has forgotten its state to 1e-12
        self._memory = 0 if a >= 1.0 else min(100000, math.ceil(math.log(1e-12) / math.log1p(-a)))
        self._keep = config.delay_samples + self._memory + 1
        # no filter and no delay: the output is the newest sample (update_values' short path)
        self._direct = self._keep == 1
        self.reset()

    # ------------------------------------------------------------------ state

    def reset(self) -> None:
        """Forget all samples and restart the noise stream from ``seed``."""
        # the stream's blocks: shared by every sensor of this seed and std (_NoiseStream)
        self._stream = _noise_stream(self.config.seed, self._std) if self._noisy else None
        self._block = -1  # the index of the current block in the stream
        self._own: list | None = None  # [generator, its next block] past the kept blocks
        # the noise rows of the current block (rows, 6), as numpy: a row is made floats when
        # a sample uses it (a 200 Hz loop on a 1 kHz sensor skips four rows of five); the
        # rows in it and the index of the next unused one
        self._noise: NDArray[np.float64] = np.zeros((0, 6))
        self._noise_n = 0
        self._noise_j = 0
        self._t0: float | None = None
        self._k = -1  # index of the last processed sample
        self._y = [0.0] * 6  # filter state
        self._line = [[0.0] * 6 for _ in range(self.config.delay_samples + 1)]  # ring buffer
        self._head = 0  # slot of the newest sample
        self._out: list[float] = [0.0] * 6  # held output (never modified in place)
        self._last_time = math.nan

    @property
    def n_samples(self) -> int:
        """Number of sensor samples taken since :meth:`reset`."""
        return self._k + 1

    @property
    def last_sample_time(self) -> float:
        """Time of the most recent sensor sample [s] (NaN before the first)."""
        return self._last_time

    @property
    def output(self) -> Vec:
        """The held output ``[fx, fy, fz, tx, ty, tz]`` (copy) [N, N·m]."""
        return np.array(self._out)

    # ------------------------------------------------------------------ update

    def _compensated(
        self, f_sensor: ArrayLike, tau_sensor: ArrayLike, R_world_sensor: ArrayLike
    ) -> list[float]:
        R = np.asarray(R_world_sensor, dtype=float).reshape(9).tolist()
        f = np.asarray(f_sensor, dtype=float).tolist()
        tau = np.asarray(tau_sensor, dtype=float).tolist()
        return self._compensated_values(f, tau, R)

    def _compensated_values(
        self, f: Sequence[float], tau: Sequence[float], R: Sequence[float]
    ) -> list[float]:
        """:meth:`compensate` on plain floats; ``R`` is the rotation row-major, flat (9,)."""
        gx, gy, gz = self._gravity
        m = self._mass
        # weight acting on the tool, sensor frame: m Rᵀ g
        wx = m * (R[0] * gx + R[3] * gy + R[6] * gz)
        wy = m * (R[1] * gx + R[4] * gy + R[7] * gz)
        wz = m * (R[2] * gx + R[5] * gy + R[8] * gz)
        cx, cy, cz = self._com
        return [
            f[0] + wx,
            f[1] + wy,
            f[2] + wz,
            tau[0] + cy * wz - cz * wy,
            tau[1] + cz * wx - cx * wz,
            tau[2] + cx * wy - cy * wx,
        ]

    def compensate(
        self, f_sensor: ArrayLike, tau_sensor: ArrayLike, R_world_sensor: ArrayLike
    ) -> Vec:
        """Ideal reading minus the tool's weight, ``reading + (m Rᵀg, c × m Rᵀg)``: the
        wrench the tool exerts on the environment, at the sensor origin, in the sensor
        frame (6,) [N, N·m]."""
        return np.array(self._compensated(f_sensor, tau_sensor, R_world_sensor))

    def update(
        self, t: float, f_sensor: ArrayLike, tau_sensor: ArrayLike, R_world_sensor: ArrayLike
    ) -> Vec:
        """Advance to time ``t`` and return the measured wrench.

        Args:
            t: simulation time [s], non-decreasing between calls.
            f_sensor: MuJoCo ``force`` sensor reading in the sensor frame [N] (3,).
            tau_sensor: MuJoCo ``torque`` sensor reading in the sensor frame [N·m] (3,).
            R_world_sensor: sensor orientation, ``v_world = R @ v_sensor`` (3, 3).

        Returns:
            ``[fx, fy, fz, tx, ty, tz]`` in the sensor frame [N, N·m]: the gravity-compensated
            wrench the tool applies to the environment, with bias, noise, filter, delay, and
            held between samples. Every sample instant passed since the previous call is
            processed with the current input (zero-order hold of the input).
        """
        return np.array(
            self.update_values(
                float(t),
                np.asarray(f_sensor, dtype=float).tolist(),
                np.asarray(tau_sensor, dtype=float).tolist(),
                np.asarray(R_world_sensor, dtype=float).reshape(9).tolist(),
            )
        )

    def update_values(
        self, t: float, f_sensor: Sequence[float], tau_sensor: Sequence[float],
        R_world_sensor: Sequence[float],
    ) -> list[float]:  # fmt: skip
        """:meth:`update` on plain floats (~2 µs instead of ~6 µs).

        Args:
            t: simulation time [s] (a float).
            f_sensor, tau_sensor: the ideal force [N] and torque [N·m] readings, 3 floats each.
            R_world_sensor: the sensor orientation, row-major, 9 floats (``site_xmat``).

        Returns:
            The measured wrench ``[fx, fy, fz, tx, ty, tz]`` as a list; it is the sensor's
            held output itself: do not modify it.
        """
        R, f, tau = R_world_sensor, f_sensor, tau_sensor
        return self.update_row(t, [R[0], R[1], R[2], R[3], R[4], R[5], R[6], R[7], R[8],
                                   f[0], f[1], f[2], tau[0], tau[1], tau[2]])  # fmt: skip

    def update_row(self, t: float, v: Sequence[float]) -> list[float]:
        """:meth:`update_values` on one row of floats, for the control loop: ``v[0:9]`` the
        sensor orientation (row-major, ``site_xmat``), ``v[9:12]`` the ideal force [N],
        ``v[12:15]`` the ideal torque [N·m] (more entries after them are not read).

        Returns:
            The measured wrench ``[fx, fy, fz, tx, ty, tz]``, the held output itself (do not
            modify it).
        """
        if self._t0 is None:
            self._t0 = t
            k_now = 0
        else:
            k_now = math.floor((t - self._t0) / self._period + 1e-6)
        if k_now < self._k:
            raise ValueError(f"time went backwards to t={t}; call reset() to restart the sensor")
        n_new = k_now - self._k
        if n_new <= 0:
            return self._out
        # gravity compensation (as _compensated_values) and bias, inlined: the hot path
        r0, r1, r2, r3, r4, r5, r6, r7, r8, f0, f1, f2, t0, t1, t2 = v[:15]
        gx, gy, gz = self._gravity
        m = self._mass
        if self._g_z:  # (see __init__)
            wx = m * (r6 * gz)
            wy = m * (r7 * gz)
            wz = m * (r8 * gz)
        else:
            wx = m * (r0 * gx + r3 * gy + r6 * gz)
            wy = m * (r1 * gx + r4 * gy + r7 * gz)
            wz = m * (r2 * gx + r5 * gy + r8 * gz)
        cx, cy, cz = self._com
        b0, b1, b2, b3, b4, b5 = self._bias
        x0 = f0 + wx + b0
        x1 = f1 + wy + b1
        x2 = f2 + wz + b2
        x3 = t0 + cy * wz - cz * wy + b3
        x4 = t1 + cz * wx - cx * wz + b4
        x5 = t2 + cx * wy - cy * wx + b5
        if self._direct:  # keep = 1: what the loop below does, without the ring and filter
            if self._noisy:  # the rows of the n_new samples: the newest one is added
                j = self._noise_j + n_new
                if j <= self._noise_n:
                    self._noise_j = j
                    e0, e1, e2, e3, e4, e5 = self._noise[j - 1].tolist()
                else:
                    e0, e1, e2, e3, e4, e5 = self._take_noise(n_new)
                x = [x0 + e0, x1 + e1, x2 + e2, x3 + e3, x4 + e4, x5 + e5]
            else:
                x = [x0, x1, x2, x3, x4, x5]
            self._y = self._out = self._line[0] = x
            self._k = k_now
            self._last_time = self._t0 + k_now * self._period
            return x
        x = [x0, x1, x2, x3, x4, x5]
        first = self._k < 0
        # samples older than the delay line plus the filter memory cannot show: skip them
        keep = self._keep
        if n_new > keep:
            self._skip_noise(n_new - keep)
            first = True
            n_new = keep
        a = self._alpha
        line = self._line
        n_line = len(line)
        y = self._y
        noisy = self._noisy
        for _ in range(n_new):
            if noisy:
                e = self._take_noise(1)
                xn = [x[0] + e[0], x[1] + e[1], x[2] + e[2], x[3] + e[3], x[4] + e[4],
                      x[5] + e[5]]  # fmt: skip
            else:
                xn = x
            if first:  # the filter and the delay line start full of the first sample
                y = list(xn)
                for i in range(n_line):
                    line[i] = y
                first = False
            elif a >= 1.0:
                y = xn
            else:
                y = [yi + a * (xi - yi) for yi, xi in zip(y, xn, strict=True)]
            self._head = (self._head + 1) % n_line
            line[self._head] = y  # lists are never modified in place: sharing is safe
        self._y = y
        # oldest slot = the sample delay_samples ago
        self._out = line[(self._head + 1) % n_line]
        self._k = k_now
        self._last_time = self._t0 + k_now * self._period
        return self._out

    # ------------------------------------------------------------------ the loop's form

    @property
    def direct(self) -> bool:
        """No filter and no delay: a sample's output is its own compensated reading plus
        its noise row (:meth:`update_row`'s short path, the one a loop may run inline)."""
        return self._direct

    def direct_state(self) -> tuple[Any, ...]:
        """What :meth:`update_row`'s short path reads, for a loop that runs it on local
        variables (only when :attr:`direct`, after the first update): ``(t0, period, k,
        (gx, gy, gz), m, (cx, cy, cz), bias (6), noisy, noise block, next row, rows, gravity
        along z)`` (the last: the compensation may leave out the weight's x and y products).
        The loop hands the state back with :meth:`set_direct_state` before anything else
        uses the sensor."""
        if not self._direct or self._t0 is None:
            raise ValueError("direct_state: a direct sensor after its first update")
        return (self._t0, self._period, self._k, self._gravity, self._mass, self._com,
                tuple(self._bias), self._noisy, self._noise, self._noise_j, self._noise_n,
                self._g_z)  # fmt: skip

    def set_direct_state(self, k: int, noise: NDArray[np.float64], noise_j: int, noise_n: int,
                         out: list[float]) -> None:  # fmt: skip
        """The state after a loop ran :meth:`update_row`'s short path inline: the index of
        its last sample ``k``, the noise block and its next row and rows, the held output
        ``out`` (6 floats; the sensor keeps the list)."""
        self._k = k
        self._noise, self._noise_j, self._noise_n = noise, noise_j, noise_n
        self._y = self._out = self._line[0] = out
        self._last_time = self._t0 + k * self._period if self._t0 is not None else math.nan

    def noise_rows(self, noise_j: int, n: int) -> tuple[list[float], NDArray[np.float64], int, int]:
        """The noise of ``n`` >= 1 new samples when the next unused row is ``noise_j``
        (a loop's local copy): ``(the last one's row (6 floats), the block, its next unused
        row, its rows)``, the stream as :meth:`update_row` consumes it."""
        self._noise_j = noise_j
        e = self._take_noise(n)
        return e, self._noise, self._noise_j, self._noise_n

    # ------------------------------------------------------------------ helpers

    def _take_noise(self, n: int) -> list[float]:
        """Consume the noise rows of ``n`` >= 1 samples; return the last one, 6 floats (the
        k-th sample always gets row k of the stream)."""
        j = self._noise_j + n
        if j <= self._noise_n:
            self._noise_j = j
            return self._noise[j - 1].tolist()
        self._skip_noise(n - 1)
        j = self._noise_j
        if j >= self._noise_n:  # the block is used up: the next one
            self._new_block()
            j = 0
        self._noise_j = j + 1
        return self._noise[j].tolist()

    def _new_block(self) -> None:
        """The next ``_NOISE_BLOCK`` rows of the stream as the current block."""
        stream = self._stream
        assert stream is not None
        b = self._block = self._block + 1
        if b < _STREAM_KEPT:
            self._noise = stream.block(b)
        else:  # past the kept blocks: this sensor's own generator, from the state after them
            if self._own is None:
                self._own = [stream.after_kept(), _STREAM_KEPT]
            rng, nxt = self._own
            for _ in range(b - nxt):  # blocks passed over
                rng.standard_normal((_NOISE_BLOCK, 6))
            self._noise = rng.standard_normal((_NOISE_BLOCK, 6)) * self._std
            self._own[1] = b + 1
        self._noise_n = _NOISE_BLOCK

    def _skip_noise(self, n: int) -> None:
        """Consume ``n`` noise rows, so sample k always gets the k-th row of the stream."""
        if not self._noisy:
            return
        left = self._noise_n - self._noise_j
        if n <= left:
            self._noise_j += n
            return
        n -= left
        full, rest = divmod(n, _NOISE_BLOCK)
        self._block += full  # (blocks passed over)
        self._new_block()
        self._noise_j = rest


class _NoiseStream:
    """The noise rows of one sensor seed and standard deviation, block by block: block b is
    the b-th ``standard_normal((_NOISE_BLOCK, 6))`` draw of ``default_rng(seed)`` times
    ``std``, as a sensor made it for itself before (the same numbers); the first
    ``_STREAM_KEPT`` blocks are kept for the next sensor of the stream (a run of the same
    seed: a repeated scenario, a suite's controllers on one scenario), later ones are made
    for each sensor from the generator's state after the kept ones."""

    def __init__(self, seed: int, std: NDArray[np.float64]) -> None:
        self.seed, self.std = seed, std
        self._rng = np.random.default_rng(seed)
        self._kept: list[NDArray[np.float64]] = []
        self._after: Any = None  # the generator's state after the kept blocks
        self._lock = threading.Lock()

    def block(self, b: int) -> NDArray[np.float64]:
        """Kept block ``b`` < ``_STREAM_KEPT`` (read-only)."""
        kept = self._kept
        if b < len(kept):
            return kept[b]
        with self._lock:  # (threads may share the stream: each block made once, in order)
            while len(kept) <= b and len(kept) < _STREAM_KEPT:
                blk = self._rng.standard_normal((_NOISE_BLOCK, 6)) * self.std
                blk.setflags(write=False)
                kept.append(blk)
            if len(kept) == _STREAM_KEPT and self._after is None:
                self._after = self._rng.bit_generator.state
        if b < len(kept):
            return kept[b]
        raise IndexError(b)

    def after_kept(self) -> np.random.Generator:
        """A generator at the first block past the kept ones (a sensor's own)."""
        self.block(_STREAM_KEPT - 1)
        rng = np.random.default_rng(self.seed)
        rng.bit_generator.state = self._after
        return rng


_STREAM_KEPT = 16  # blocks kept per stream (16.4 s of samples at 1 kHz, 786 kB)
_STREAMS: dict[tuple, _NoiseStream] = {}
_STREAMS_MAX = 8  # streams kept (oldest dropped first)
_STREAMS_LOCK = threading.Lock()  # (sensors may be made on several threads)


def _noise_stream(seed: int, std: NDArray[np.float64]) -> _NoiseStream:
    """The shared :class:`_NoiseStream` of ``seed`` and ``std`` (6,), made on first use."""
    key = (seed, tuple(std.tolist()))
    got = _STREAMS.get(key)
    if got is None:
        with _STREAMS_LOCK:
            got = _STREAMS.get(key)
            if got is None:
                while len(_STREAMS) >= _STREAMS_MAX:
                    del _STREAMS[next(iter(_STREAMS))]
                got = _STREAMS[key] = _NoiseStream(seed, std)
    return got


def normal_force(f_world: ArrayLike, n_world: ArrayLike) -> float:
    """Pressing force along a surface normal [N], positive when the tool presses in.

    Args:
        f_world: force the tool exerts on the environment, in world coordinates [N] (3,)
            (the compensated :class:`FTSensor` force rotated to world: ``R_world_sensor @ f``).
        n_world: outward surface normal estimate (any positive length) (3,).

    Returns:
        ``-f · n / |n|``: pressing into the surface pushes it along ``-n``.
    """
    n = np.asarray(n_world, dtype=float)
    norm = math.sqrt(float(n @ n))
    if not norm > 0.0:
        raise ValueError(f"surface normal must be non-zero, got {n_world!r}")
    return -float(np.asarray(f_world, dtype=float) @ n) / norm
