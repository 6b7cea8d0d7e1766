"""Damped-least-squares differential inverse kinematics for the tool tip.

Task: the tool-tip position ``p_target`` [m] and the tool axis ``z_target`` (unit vector;
the caller passes ``-n`` for a surface normal estimate ``n``). The rotation about the tool
axis is either free (``heading="free"``: a 5-D task, position + two tilt angles) or held to
a reference heading (``heading="hold"``: a full 6-D pose task).

One :meth:`DiffIK.step` does:

1. task error ``e`` at the base posture (the last command, or the measured ``q``), with the
   position part limited to ``max_speed * dt`` and the rotation part to
   ``max_angular_speed * dt`` (so a far target is approached at bounded speed);
2. ``dq_task = J^T (J J^T + lambda^2 I)^-1 (gain * e)`` through an SVD of the weighted task
   Jacobian, with damping ``lambda`` raised smoothly near singularities;
3. a posture step toward the home posture, ``posture_gain * dt * (q_home - q)``, projected
   on the exact null space of the task Jacobian (so it does not disturb the task to first
   order and the iteration converges to the target exactly);
4. uniform scaling of the step to the joint speed limits, then clamping of the result to
   the joint limits shrunk by ``joint_margin``.

Iterated on a static target it converges to ~1e-12 m (quadratically while far from the
limits and singularities).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from avic.config import Config, param
from avic.errors import ConfigError
from envs.arm.kinematics import ArmKinematics

Vec = NDArray[np.float64]
Mat = NDArray[np.float64]


@dataclass(frozen=True, kw_only=True)
class DiffIKConfig(Config):
    """Parameters of :class:`DiffIK`."""

    heading: Literal["free", "hold"] = param(
        "free", doc="rotation about the tool axis: free (5-D task) or held (6-D task)"
    )
    gain: float = param(
        1.0, lo=0.0, lo_open=True, hi=1.0, doc="fraction of the task error removed per step"
    )
    damping: float = param(
        1.0e-4, lo=0.0, hi=1.0, unit="m", doc="DLS damping far from singularities"
    )
    damping_max: float = param(0.05, lo=0.0, hi=1.0, unit="m", doc="DLS damping at a singularity")
    singular_threshold: float = param(
        0.03,
        lo=0.0,
        lo_open=True,
        hi=1.0,
        unit="m",
        doc="smallest singular value below which damping rises toward damping_max",
    )
    rotation_weight: float = param(
        0.2,
        lo=0.0,
        lo_open=True,
        hi=10.0,
        unit="m/rad",
        doc="length that converts rotation errors to position-like task units",
    )
    max_speed: float = param(
        0.5, lo=0.0, lo_open=True, hi=10.0, unit="m/s", doc="cap on the tool speed per step"
    )
    max_angular_speed: float = param(
        2.0, lo=0.0, lo_open=True, hi=50.0, unit="rad/s", doc="cap on the tool tilt rate"
    )
    posture_gain: float = param(
        1.0, lo=0.0, hi=1.0e3, unit="1/s", doc="null-space pull toward the home posture"
    )
    joint_margin: float = param(
        0.03, lo=0.0, hi=0.5, unit="rad", doc="commands stay this far inside the joint limits"
    )
    velocity_scale: float = param(
        0.8,
        lo=0.0,
        lo_open=True,
        hi=1.0,
        doc="joint speed limit as a fraction of the URDF velocity limits",
    )
    use_measured: bool = param(
        False,
        doc="linearise at the measured q instead of the last command (command: no servo lag "
        "or contact compliance in the IK loop)",
    )


# ----------------------------------------------------------------------------------------
# pure functions (small-vector helpers avoid numpy's per-call overhead in the control loop)


def cross3(a: Vec, b: Vec) -> Vec:
    """Cross product of two 3-vectors (``np.cross`` costs ~20x more for this size)."""
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def norm3(v: Vec) -> float:
    """Euclidean norm of a small vector."""
    return math.sqrt(float(v @ v))


def unit(v: ArrayLike, *, field: str = "vector") -> Vec:
    """``v / |v|``.

    Raises:
        ConfigError: ``v`` is zero or not finite.
    """
    a = np.asarray(v, dtype=float).reshape(3)
    n = norm3(a)
    if not math.isfinite(n) or n < 1e-12:
        raise ConfigError(f"must be a finite non-zero 3-vector, got {a!r}", field=field)
    return a / n


def tilt_error(R_world_tool: Mat, z_target: Vec) -> Vec:
    """Smallest rotation vector [rad] (world axes) that turns the tool axis onto ``z_target``.

    It is perpendicular to both axes; for antiparallel axes the rotation is about the tool
    x axis by pi.
    """
    z = R_world_tool[:, 2]
    axis = cross3(z, z_target)
    s = norm3(axis)
    c = float(z @ z_target)
    if s < 1e-12:
        return np.zeros(3) if c > 0.0 else math.pi * R_world_tool[:, 0]
    return axis * (math.atan2(s, c) / s)


def frame_from_axis(z_axis: Vec, x_hint: Vec) -> Mat:
    """Rotation whose z column is ``z_axis`` and whose x column is closest to ``x_hint``."""
    z = z_axis / norm3(z_axis)
    x = x_hint - (x_hint @ z) * z
    if norm3(x) < 1e-9:  # hint parallel to the axis: any perpendicular will do
        x = cross3(z, np.array([1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0]))
    x = x / norm3(x)
    return np.column_stack([x, cross3(z, x), z])


def clip_norm(v: Vec, limit: float) -> Vec:
    """``v`` scaled down to norm ``limit`` if longer."""
    n = norm3(v)
    return v if n <= limit else v * (limit / n)


def dls_solve(
    J: Mat, e: Vec, damping: float, damping_max: float, threshold: float, rank_tol: float = 1e-9
) -> tuple[Vec, Mat]:
    """Damped least squares ``dq = J^T (J J^T + lambda^2 I)^-1 e`` by SVD.

    ``lambda^2 = damping^2 + (1 - (s_min / threshold)^2) * damping_max^2`` when the smallest
    singular value ``s_min`` is below ``threshold`` (else ``damping^2``).

    Returns:
        ``(dq, V_r)`` where the columns of ``V_r`` span the row space of ``J`` (singular
        values above ``rank_tol``); ``I - V_r V_r^T`` projects on its null space.
    """
    U, s, Vt = np.linalg.svd(J, full_matrices=False)
    lam2 = damping**2
    s_min = float(s[-1])
    if s_min < threshold:
        lam2 += (1.0 - (s_min / threshold) ** 2) * damping_max**2
    dq = Vt.T @ ((s / (s**2 + lam2)) * (U.T @ e))
    return dq, Vt[s > rank_tol].T


def scale_to_speed(dq: Vec, dq_max: Vec) -> Vec:
    """``dq`` scaled uniformly (direction kept) so that ``|dq_i| <= dq_max_i``."""
    ratio = float(np.max(np.abs(dq) / dq_max))
    return dq if ratio <= 1.0 else dq / ratio


# ----------------------------------------------------------------------------------------


class DiffIK:
    """Stateful differential IK: integrates joint commands toward a moving tool target.

    Attributes:
        kin: the arm kinematics.
        cfg: the parameters.
        q_cmd: last joint command [rad] (7,).
        qdot_cmd: ``(q_cmd - previous q_cmd) / dt`` [rad/s] (7,), for servo feed-forward.
        x_ref: reference tool x axis (world) for ``heading="hold"``.
        error: last task error before the step ``(|e_p| [m], tilt/rotation angle [rad])``.
    """

    def __init__(self, kin: ArmKinematics, cfg: DiffIKConfig | None = None) -> None:
        self.kin = kin
        self.cfg = cfg or DiffIKConfig()
        self._qdot_max = self.cfg.velocity_scale * np.asarray(kin.model.velocityLimit, float)
        self._lo = kin.q_lower + self.cfg.joint_margin
        self._hi = kin.q_upper - self.cfg.joint_margin
        self.q_cmd: Vec = kin.q_home.copy()
        self.qdot_cmd: Vec = np.zeros(kin.nq)
        self.x_ref: Vec = np.array([1.0, 0.0, 0.0])
        self.error: tuple[float, float] = (0.0, 0.0)
        self.reset(kin.q_home)

    def reset(self, q: ArrayLike, x_ref: ArrayLike | None = None) -> None:
        """Start from posture ``q`` [rad]; hold heading ``x_ref`` (default: current x axis)."""
        self.q_cmd = np.asarray(q, dtype=float).copy()
        self.qdot_cmd = np.zeros(self.kin.nq)
        _, R = self.kin.tool_pose(self.q_cmd)
        self.x_ref = R[:, 0].copy() if x_ref is None else unit(x_ref, field="x_ref")
        self.error = (0.0, 0.0)

    def step(self, q: ArrayLike, p_target: ArrayLike, z_target: ArrayLike, dt: float) -> Vec:
        """Next joint command toward tool tip ``p_target`` [m] with tool axis ``z_target``.

        Args:
            q: measured joint positions [rad] (used when ``cfg.use_measured``).
            p_target: tool-tip target in the world [m], (3,).
            z_target: desired tool axis in the world, (3,), normalised here (``-n``).
            dt: IK period [s].

        Returns:
            The new joint command ``q_cmd`` [rad], (7,) (a copy).
        """
        if not dt > 0.0:
            raise ConfigError(f"must be positive, got {dt!r}", field="dt")
        cfg = self.cfg
        q0 = np.asarray(q, dtype=float) if cfg.use_measured else self.q_cmd
        z_t = unit(z_target, field="z_target")
        p, R, J = self.kin.tool_pose_jacobian(q0)
        e_p = np.asarray(p_target, dtype=float) - p
        w = cfg.rotation_weight
        if cfg.heading == "free":
            e_w = tilt_error(R, z_t)
            B = R[:, :2]
            A = np.vstack([J[:3], w * (B.T @ J[3:])])
            rot = B.T @ clip_norm(e_w, cfg.max_angular_speed * dt)
        else:
            e_w = pin.log3(frame_from_axis(z_t, self.x_ref) @ R.T)
            A = np.vstack([J[:3], w * J[3:]])
            rot = clip_norm(e_w, cfg.max_angular_speed * dt)
        self.error = (norm3(e_p), norm3(e_w))
        e = np.concatenate([clip_norm(e_p, cfg.max_speed * dt), w * rot])
        dq, V_r = dls_solve(A, cfg.gain * e, cfg.damping, cfg.damping_max, cfg.singular_threshold)
        dq_post = (cfg.posture_gain * dt) * (self.kin.q_home - q0)
        dq += dq_post - V_r @ (V_r.T @ dq_post)
        dq = scale_to_speed(dq, self._qdot_max * dt)
        q_new = np.clip(q0 + dq, self._lo, self._hi)
        self.qdot_cmd = (q_new - self.q_cmd) / dt
        self.q_cmd = q_new
        return q_new.copy()


class CommandInterpolator:
    """Linear interpolation of joint commands between IK updates (ZOH-free servo input).

    At each IK update call :meth:`set` with the new command; at each physics step call
    :meth:`ctrl` to get the position command and its velocity for the servo. The command
    ramps from the previous IK command to the new one over one IK period, so the servo
    reference is continuous (a 200 Hz staircase at 0.1 m/s would carry 0.5 mm steps).
    """

    def __init__(self, q: ArrayLike, period: float) -> None:
        if not period > 0.0:
            raise ConfigError(f"must be positive, got {period!r}", field="period")
        self.period = period
        self._q0 = np.asarray(q, dtype=float).copy()
        self._q1 = self._q0.copy()
        self._t0 = 0.0

    def set(self, q_new: ArrayLike, t: float) -> None:
        """New target ``q_new`` [rad], to be reached at ``t + period`` [s]."""
        self._q0 = self.at(t)[0]
        self._q1 = np.asarray(q_new, dtype=float).copy()
        self._t0 = t

    def at(self, t: float) -> tuple[Vec, Vec]:
        """``(q_ref [rad], qdot_ref [rad/s])`` at time ``t`` [s]."""
        s = (t - self._t0) / self.period
        if s >= 1.0:
            return self._q1.copy(), np.zeros_like(self._q1)
        s = max(s, 0.0)
        return self._q0 + s * (self._q1 - self._q0), (self._q1 - self._q0) / self.period
