"""Pure wrench algebra: change of frame and reference point, the weight of a tool.

A wrench is a force ``f`` [N] and a torque ``tau`` [N·m] *about the origin of the frame it
is expressed in*. Names carry the frame: ``f_sensor`` is expressed in the sensor frame,
``R_world_sensor`` maps sensor coordinates to world coordinates (``v_world = R @ v_sensor``)
and ``p_world_sensor`` is the sensor origin in world coordinates.

Every function is vectorisation-free on purpose (single wrenches, 3-vectors): they run
inside 1 kHz loops, where small numpy calls dominate.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

Vec3 = NDArray[np.float64]
Mat3 = NDArray[np.float64]

STANDARD_GRAVITY: tuple[float, float, float] = (0.0, 0.0, -9.81)
"""Gravity in the world frame [m/s²] (MuJoCo's default)."""


def _cross(a: Vec3, b: Vec3) -> Vec3:
    """Cross product of two 3-vectors (cheaper than ``np.cross`` for single vectors)."""
    return np.array(
        (
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        )
    )


def shift_wrench(f: ArrayLike, tau: ArrayLike, r: ArrayLike) -> tuple[Vec3, Vec3]:
    """Move the torque reference point without changing frame orientation.

    Args:
        f: force [N] (3,).
        tau: torque about the old reference point O [N·m] (3,).
        r: position of O relative to the new reference point P, i.e. ``p_O - p_P`` [m] (3,),
            in the same frame as ``f``.

    Returns:
        ``(f, tau_P)`` with ``tau_P = tau + r × f`` [N·m].
    """
    f = np.asarray(f, dtype=float)
    return f.copy(), np.asarray(tau, dtype=float) + _cross(np.asarray(r, dtype=float), f)


def wrench_to_frame(
    f_a: ArrayLike, tau_a: ArrayLike, R_b_a: ArrayLike, p_b_a: ArrayLike
) -> tuple[Vec3, Vec3]:
    """Express a wrench given in frame A (about A's origin) in frame B (about B's origin).

    Args:
        f_a: force in A [N] (3,).
        tau_a: torque about A's origin, in A [N·m] (3,).
        R_b_a: rotation from A to B coordinates, ``v_b = R_b_a @ v_a`` (3, 3).
        p_b_a: A's origin expressed in B [m] (3,).

    Returns:
        ``(f_b, tau_b)``: ``f_b = R f_a``, ``tau_b = R tau_a + p_b_a × f_b``.
        This is the transpose of the twist adjoint, so power ``f·v + tau·ω`` is invariant.
    """
    R = np.asarray(R_b_a, dtype=float)
    f_b = R @ np.asarray(f_a, dtype=float)
    tau_b = R @ np.asarray(tau_a, dtype=float) + _cross(np.asarray(p_b_a, dtype=float), f_b)
    return f_b, tau_b


def wrench_adjoint(R_b_a: ArrayLike, p_b_a: ArrayLike) -> NDArray[np.float64]:
    """The (6, 6) matrix of :func:`wrench_to_frame`: ``[f_b; tau_b] = X @ [f_a; tau_a]``."""
    R = np.asarray(R_b_a, dtype=float)
    p = np.asarray(p_b_a, dtype=float)
    px = np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])
    X = np.zeros((6, 6))
    X[:3, :3] = R
    X[3:, 3:] = R
    X[3:, :3] = px @ R
    return X


def gravity_wrench(
    mass: float,
    com_sensor: ArrayLike,
    R_world_sensor: ArrayLike,
    gravity_world: ArrayLike = STANDARD_GRAVITY,
) -> tuple[Vec3, Vec3]:
    """The weight of a rigid tool as a wrench at the sensor origin, in the sensor frame.

    Args:
        mass: tool mass [kg] (everything below the sensor's measuring face).
        com_sensor: tool centre of mass in the sensor frame [m] (3,).
        R_world_sensor: sensor orientation, ``v_world = R @ v_sensor`` (3, 3).
        gravity_world: gravitational acceleration in the world frame [m/s²] (3,).

    Returns:
        ``(f_sensor, tau_sensor)``: the gravity force acting *on the tool*
        ``m Rᵀ g`` [N] and its torque about the sensor origin ``c × f`` [N·m].
        A MuJoCo ``force``/``torque`` sensor on a tool at rest in free space reads the
        negative of this (the support the parent gives the tool), see ``avic.envs.arm.sensor``.
    """
    R = np.asarray(R_world_sensor, dtype=float)
    f = float(mass) * (R.T @ np.asarray(gravity_world, dtype=float))
    return f, _cross(np.asarray(com_sensor, dtype=float), f)
