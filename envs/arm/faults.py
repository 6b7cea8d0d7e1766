"""Faults injected into an arm run from the scenario (``[arm.faults]``, docs/robustness.md).

Sensor faults act on the F/T sensor's output wrench (sensor frame), after the sensor model:

* ``dropout``: intervals [s] where no new sample arrives (the last one is held);
* ``nan``: intervals where the readings are NaN;
* ``spikes``: times [s] where one reading gets ``spike_force`` [N] added along the tool axis;
* ``bias_jump``: from ``bias_jump_time`` on, ``bias_jump_force`` [N] is added along the axis.

A held or NaN reading is not fresh (:attr:`SensorFaults.fresh`): the arm loop counts the
age of the reading from the last fresh, finite one and stops safely when it exceeds
``arm.sensor_timeout`` (docs/robustness.md).

Surface faults move the surface's spring reference along its mount axis during intervals:
``surface_shift`` = ((t0, t1, dz), ...): dz < 0 opens a gap (contact loss), dz > 0 is a
lifted section.

Pure numpy/float code; the loop calls :meth:`SensorFaults.apply` once per control tick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from avic.core.config import Config, param
from avic.core.errors import ConfigError


def _check_intervals(name: str, spans: tuple[tuple[float, ...], ...], width: int) -> None:
    for i, s in enumerate(spans):
        if len(s) != width:
            raise ConfigError(f"expected {width} numbers, got {len(s)}", field=f"{name}[{i}]")
        if not s[1] > s[0] >= 0.0:
            raise ConfigError(f"needs 0 <= start < end, got {s[:2]}", field=f"{name}[{i}]")


@dataclass(frozen=True, kw_only=True)
class FaultConfig(Config):
    """Faults of one run (all empty by default)."""

    dropout: tuple[tuple[float, float], ...] = param(
        (), lo=0.0, unit="s", doc="intervals without new sensor samples"
    )
    nan: tuple[tuple[float, float], ...] = param(
        (), lo=0.0, unit="s", doc="intervals of NaN readings"
    )
    spikes: tuple[float, ...] = param((), lo=0.0, unit="s", doc="times of one-sample spikes")
    spike_force: float = param(
        200.0, lo=-1e4, hi=1e4, unit="N", doc="spike size along the tool axis"
    )
    bias_jump_time: float = param(
        -1.0, lo=-1.0, hi=1e4, unit="s", doc="time of a bias jump (< 0: none)"
    )
    bias_jump_force: float = param(
        5.0, lo=-1e4, hi=1e4, unit="N", doc="bias added along the tool axis"
    )
    surface_shift: tuple[tuple[float, float, float], ...] = param(
        (), lo=-1.0, hi=1e4, doc="(t0 [s], t1 [s], dz [m]): the surface moved along its normal"
    )  # fmt: skip

    def check(self) -> None:
        _check_intervals("dropout", self.dropout, 2)
        _check_intervals("nan", self.nan, 2)
        _check_intervals("surface_shift", self.surface_shift, 3)
        for i, s in enumerate(self.surface_shift):
            if abs(s[2]) > 0.05:
                raise ConfigError(f"dz = {s[2]:g} m is beyond ±0.05 m", field=f"surface_shift[{i}]")

    @property
    def active(self) -> bool:
        """Any sensor fault configured."""
        return bool(self.dropout or self.nan or self.spikes or self.bias_jump_time >= 0.0)


def _inside(t: float, spans: tuple[tuple[float, ...], ...]) -> bool:
    return any(s[0] <= t < s[1] for s in spans)


class SensorFaults:
    """Applies the sensor faults of a :class:`FaultConfig` to the wrench stream."""

    def __init__(self, cfg: FaultConfig, period: float) -> None:
        self.cfg = cfg
        self.period = period  # control period [s]: a spike lasts one reading
        self._held: list[float] | None = None
        self.fresh = True  # the last apply_values passed the sensor's reading on

    def reset(self) -> None:
        self._held = None
        self.fresh = True

    def apply(self, t: float, wrench: np.ndarray) -> np.ndarray:
        """The faulty wrench (6,) at time ``t`` [s] (sensor frame, z along the tool axis)."""
        return np.array(self.apply_values(t, np.asarray(wrench, dtype=float).tolist()))

    def apply_values(self, t: float, wrench: list[float]) -> list[float]:
        """:meth:`apply` on a list of 6 floats (the control loop's form); ``wrench`` is not
        modified, the result may be it or the held reading (do not modify it either)."""
        c = self.cfg
        w = wrench
        if c.bias_jump_time >= 0.0 and t >= c.bias_jump_time:
            w = list(w)
            w[2] += c.bias_jump_force
        if any(abs(t - ts) < 0.5 * self.period for ts in c.spikes):
            w = list(w)
            w[2] += c.spike_force
        if _inside(t, c.dropout) and self._held is not None:
            self.fresh = False
            return self._held
        if _inside(t, c.nan):
            self.fresh = False
            return [math.nan] * 6
        self.fresh = True
        self._held = w
        return w


def surface_shift_at(cfg: FaultConfig, t: float) -> float:
    """Shift of the surface's spring reference at time ``t`` [m] (0 outside the intervals)."""
    for t0, t1, dz in cfg.surface_shift:
        if t0 <= t < t1:
            return dz
    return 0.0
