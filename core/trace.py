"""The typed trace of a run, the same record for both levels.

One row per recorded sample, arrays of shape (n,) unless noted. Forces [N]; positions along
the surface normal [m], growing into the surface; time [s]. In the 1-D model the measured
and true forces are the same; on the arm ``f_meas`` is the F/T sensor's normal force as the
controller saw it and ``f_true`` the true tool-surface contact force from MuJoCo.
The arm fields are ``None`` in the 1-D model.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import IO

import numpy as np

CORE_COLUMNS = ("t", "fd_raw", "fd_smooth", "f_meas", "f_true", "x", "x_e", "x_ref", "e_hat",
                "k_e", "contact")  # fmt: skip
ARM_COLUMNS = ("q", "p_tool", "p_ref", "n_est", "f_sensor", "tau_sensor", "sensor_age",
               "f_contact")  # fmt: skip


@dataclass(frozen=True)
class Trace:
    """A run's time series.

    Attributes:
        t: time [s].
        fd_raw, fd_smooth: desired force, raw and NTD-smoothed [N].
        f_meas, f_true: measured normal force (what the controller saw), true contact force [N].
        x, x_e, x_ref: tool, true surface and estimated surface positions along the normal [m].
        e_hat: the controller's command ê for the next period [m].
        k_e: environment stiffness [N/m].
        contact: tool touching the surface (bool).
        controller: each of the controller's RECORD_FIELDS -> (n,) array.
        q: (n, 7) joint positions [rad] (arm only).
        p_tool, p_ref: (n, 3) tool-tip position and its Cartesian target in the world [m].
        n_est: (n, 3) surface-normal estimate used for the command and the force projection.
        f_sensor: (n, 3) F/T force after the sensor model, world axes [N].
        tau_sensor: (n, 3) F/T torque about the sensor origin after the sensor model,
            world axes [N·m].
        sensor_age: (n,) age of the reading the controller used: time since the last
            fresh, finite sensor sample [s] (grows during a dropout or NaN readings).
        f_contact: (n, 3) true tool-surface contact force, world axes [N]: the force the
            tool exerts on the surface, normal and tangential (friction drag) parts, from
            MuJoCo's contacts (same sign convention as ``f_sensor``; ``f_true`` is its
            component along −n).
        arm_clearance: the smallest distance between the arm's links and the surface its
            collision guard saw over the run [m], capped at the guard's margin (arm only).
        breakpoints: switching times of the force or stiffness profile [s].
        stop_reason: "" when the run completed, else why it stopped early.
    """

    t: np.ndarray
    fd_raw: np.ndarray
    fd_smooth: np.ndarray
    f_meas: np.ndarray
    f_true: np.ndarray
    x: np.ndarray
    x_e: np.ndarray
    x_ref: np.ndarray
    e_hat: np.ndarray
    k_e: np.ndarray
    contact: np.ndarray
    controller: dict[str, np.ndarray] = field(default_factory=dict)
    q: np.ndarray | None = None
    p_tool: np.ndarray | None = None
    p_ref: np.ndarray | None = None
    n_est: np.ndarray | None = None
    f_sensor: np.ndarray | None = None
    tau_sensor: np.ndarray | None = None
    sensor_age: np.ndarray | None = None
    f_contact: np.ndarray | None = None
    breakpoints: tuple[float, ...] = ()
    stop_reason: str = ""
    arm_clearance: float | None = None

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def columns(self) -> dict[str, np.ndarray]:
        """Flat name -> 1-D array, for tables: vectors split into ``q0..q6``, ``p_tool_x`` ...;
        controller fields prefixed ``ctl_``."""
        cols: dict[str, np.ndarray] = {name: getattr(self, name) for name in CORE_COLUMNS}
        for name in ARM_COLUMNS:
            arr = getattr(self, name)
            if arr is None:
                continue
            if name == "q":
                cols.update({f"q{i}": arr[:, i] for i in range(arr.shape[1])})
            elif arr.ndim == 1:
                cols[name] = arr
            else:
                cols.update({f"{name}_{ax}": arr[:, i] for i, ax in enumerate("xyz")})
        cols.update({f"ctl_{k}": v for k, v in self.controller.items()})
        return cols

    def equals(self, other: Trace) -> bool:
        """Bitwise equality of every array and field."""
        for f in fields(self):
            a, b = getattr(self, f.name), getattr(other, f.name)
            if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
                if a is None or b is None or not np.array_equal(a, b):
                    return False
            elif isinstance(a, dict):
                if a.keys() != b.keys() or not all(np.array_equal(a[k], b[k]) for k in a):
                    return False
            elif a != b:
                return False
        return True

    def allclose(self, other: Trace, *, rtol: float = 1e-12, atol: float = 1e-12) -> bool:
        """Equality within a tolerance of every float array (others exactly): for two code
        paths that compute the same run in other orders (``rtol``, ``atol`` in the arrays'
        units). Shapes, booleans, breakpoints and the stop reason must match exactly."""
        for f in fields(self):
            a, b = getattr(self, f.name), getattr(other, f.name)
            if isinstance(a, dict):
                if not isinstance(b, dict) or a.keys() != b.keys():
                    return False
                pairs = [(a[k], b[k]) for k in a]
            elif isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
                if a is None or b is None:
                    return False
                pairs = [(a, b)]
            else:
                if a != b:
                    return False
                continue
            for x, y in pairs:
                x, y = np.asarray(x), np.asarray(y)
                if x.shape != y.shape:
                    return False
                if x.dtype.kind == "f" or y.dtype.kind == "f":
                    if not np.allclose(x, y, rtol=rtol, atol=atol, equal_nan=True):
                        return False
                elif not np.array_equal(x, y):
                    return False
        return True


def read_trace_columns(path: Path | IO[bytes],
                       columns: Sequence[str] | None = None) -> dict[str, np.ndarray]:  # fmt: skip
    """Columns of a written trace file (``trace.parquet``, :func:`avic.runner.write_trace`),
    or of its bytes in a file object (float columns as float64, whatever the file holds):
    every column, or those of ``columns`` that the file has (the others are not read).

    Here, not in :mod:`avic.runner`, so that a process that only draws plots reads traces
    without importing the controllers and the simulators; one file read as one
    ``ParquetFile`` (``pq.read_table`` would import ``pyarrow.dataset``: 0.05 s a process),
    in this thread: pyarrow's thread pool cost more CPU than it saved on a run's file (an arm
    trace, 47 columns of 2000 rows: 2.9-4.6 ms of process CPU a file with it, 2.5 ms
    without; the 17 columns a figure reads 1.2 ms), and the workers share the cores."""
    import pyarrow.parquet as pq

    with pq.ParquetFile(path) as f:
        names = None
        if columns is not None:
            have = set(f.schema_arrow.names)
            names = [c for c in dict.fromkeys(columns) if c in have]
        t = f.read(columns=names, use_threads=False)
    out = {}
    for name in t.column_names:
        a = t.column(name).to_numpy()
        out[name] = a.astype(np.float64) if a.dtype == np.float32 else a
    return out
