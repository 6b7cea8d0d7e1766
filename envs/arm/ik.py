"""Damped-least-squares differential inverse kinematics for the tool tip.

Task: the tool-tip position ``p_target`` [m] and the tool axis ``z_target`` (unit vector;
the caller passes ``-n`` for a surface normal estimate ``n``). The rotation about the tool
axis is either free (``heading="free"``: a 5-D task, position + two tilt angles) or held to
a reference heading (``heading="hold"``: a full 6-D pose task).

One :meth:`DiffIK.step` does:

1. task error ``e`` at the base posture (the last command, or the measured ``q``), with the
   position part limited to ``max_speed * dt`` and the rotation part to
   ``max_angular_speed * dt`` (so a far target is approached at bounded speed);
2. ``dq_task = J^T (J J^T + lambda^2 I)^-1 (gain * e)`` for the weighted task Jacobian,
   with damping ``lambda`` raised smoothly near singularities;
3. a posture step toward the home posture, ``posture_gain * dt * (q_home - q)``, projected
   on the exact null space of the task Jacobian (so it does not disturb the task to first
   order and the iteration converges to the target exactly);
4. uniform scaling of the step to the joint speed limits, then clamping of the result to
   the joint limits shrunk by ``joint_margin``.

Iterated on a static target it converges to ~1e-12 m (quadratically while far from the
limits and singularities).

Cost (:class:`LeanDLS`): steps 2 and 3 need ``(J J^T + lambda^2 I)^-1 e`` and the projector
``I - J^T (J J^T)^-1 J``, so one Cholesky factorisation of a block-diagonal matrix
``diag(G - t^2 I, G + damping^2 I, G)`` with ``G = J J^T`` (5×5 or 6×6; MuJoCo's
``mju_cholFactor``) gives both solves, and its first block is the singularity test: it is
positive definite exactly when the smallest singular value exceeds ``t =
singular_threshold``, where the damping is the constant ``damping``. Only below it are the
singular values computed (LAPACK ``dgesdd``, values only) for the raised damping, and only
below ``LEAN_MIN_SINGULAR`` does the step fall back to the SVD of :func:`dls_solve`. The
result equals the SVD formulation to rounding (``tests/test_fastpaths.py``); a step costs
about 15 µs instead of about 60 µs.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import Any, Literal, cast

import mujoco
import numpy as np
import pinocchio as pin
from avic.core.config import Config, param
from avic.core.errors import ConfigError
from avic.envs.arm.kinematics import ArmKinematics, local_pass_pose
from numpy.lib.stride_tricks import as_strided
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import lapack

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


def unit_axes(z: ArrayLike) -> Vec:
    """The tool axes ``z`` (n, 3) normalised as :meth:`DiffIK.step_fast` normalises its axis
    (``z / sqrt((zx zx + zy zy) + zz zz)``, the same operations element-wise: the same
    floats), to be passed with ``unit_axis=True``: the arm loop's planned axes, once per plan
    instead of every step (0.11 µs a step).

    Raises:
        ConfigError: a row is zero or not finite.
    """
    a = np.asarray(z, dtype=float).reshape(-1, 3)
    x, y, w = a[:, 0], a[:, 1], a[:, 2]
    nz = np.sqrt(x * x + y * y + w * w)
    if not (np.all(np.isfinite(nz)) and np.all(nz >= 1e-12)):
        raise ConfigError("must be finite non-zero 3-vectors", field="z_target")
    return a / nz[:, None]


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


LEAN_MIN_SINGULAR = 1e-3
"""Smallest singular value [m] of the task Jacobian down to which :class:`LeanDLS` solves by
Cholesky (the normal equations square the condition number); below it, the SVD."""

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
# np.clip's ufunc without the Python wrapper (np.clip costs ~4 µs on a 7-vector, this ~0.7)
_clip = (getattr(np, "_core", None) or np.core).umath.clip
_CLIP_NEAR = 16  # step_fast: steps clamped without a new _clip_free near a joint limit
_LOCAL = pin.ReferenceFrame.LOCAL
_MINDIAG = 1e-300  # a Cholesky pivot below this counts as "not positive definite"


class LeanDLS:
    """Damped least squares with a null-space posture term, without an SVD in the common case.

    For a task Jacobian ``A = diag(weights) @ A_hat`` (m × n) and task error
    ``e = diag(weights) @ e_hat``, ``solve(A_hat, e_hat, dq_post)`` returns
    ``A^T (A A^T + lambda^2 I)^-1 e + (I - A^T (A A^T)^-1 A) dq_post``, what
    ``dq, V_r = dls_solve(A, e, ...); dq + dq_post - V_r V_r^T dq_post`` gives (the same
    damping law), to rounding. The weights (the rotation weight of the angular rows) are
    folded into the solve: ``A^T (A A^T + lambda^2 I)^-1 e = A_hat^T (G + lambda^2 W^-2)^-1
    e_hat`` with ``G = A_hat A_hat^T``, and the projector does not depend on them, so
    ``A_hat`` can be Pinocchio's Jacobian rows as they are. See the module docstring for the
    method. Not thread-safe (scratch buffers).

    Attributes:
        damped: number of solves near a singularity (raised damping, singular values computed).
        fallbacks: number of solves that used the SVD of :func:`dls_solve`.
    """

    def __init__(
        self, m: int, n: int, damping: float, damping_max: float, threshold: float,
        weights: ArrayLike | None = None, rank_tol: float = 1e-9,
    ) -> None:  # fmt: skip
        self.m, self.n = m, n
        self.damping, self.damping_max, self.threshold = damping, damping_max, threshold
        self.rank_tol = rank_tol
        self.weights = np.ones(m) if weights is None else np.asarray(weights, dtype=float)
        self._winv2 = np.diag(1.0 / self.weights**2)  # W^-2
        self._G = np.zeros((m, m))
        self._M = np.zeros((3 * m, 3 * m))
        d = self._M.itemsize
        # the three diagonal blocks of _M as one (3, m, m) view: filled by one numpy call
        self._blocks = as_strided(
            self._M, shape=(3, m, m), strides=((3 * m + 1) * m * d, 3 * m * d, d)
        )
        w2 = self._winv2
        self._shift = np.stack([-(threshold**2) * w2, damping**2 * w2, 0.0 * w2])
        # the shifts are diagonal (W⁻² is): the blocks are G where they are off the diagonal
        # (G + ±0.0 is G: a Gram entry is never -0.0) and G + the shift on it, so G is copied
        # into the three blocks (one assignment) and the first 2m of _M's diagonal (a 1-D
        # view, stride 3m + 1) get the shifts: 0.18 + 0.26 µs against 0.92 µs for the 3-D
        # broadcast add (its iterator over non-contiguous views); the same floats
        self._diag2 = as_strided(self._M, shape=(2 * m,), strides=((3 * m + 1) * d,))
        self._shift2 = np.concatenate([np.diagonal(self._shift[0]), np.diagonal(self._shift[1])])
        self._M2 = np.zeros((2 * m, 2 * m))
        self._blocks2 = as_strided(
            self._M2, shape=(2, m, m), strides=((2 * m + 1) * m * d, 2 * m * d, d)
        )
        self._rhs = np.zeros(3 * m)
        self._x = np.zeros(3 * m)
        # views made once (a view costs a call): rhs and x by block
        self._rhs_e, self._rhs_post = self._rhs[m : 2 * m], self._rhs[2 * m :]
        self._x_e, self._x_post = self._x[m : 2 * m], self._x[2 * m :]
        self._u = np.zeros(m)
        self._dq = np.zeros(n)
        # solve_rows: the Gram matrix of [Â; dq_postᵀ], [[G, b], [bᵀ, c]] (m+1, m+1) with
        # b = Â dq_post, in one buffer whose floats m² - m .. m² + 2m are the right-hand side
        # [0; ê; b] of the block solve: b is its row m as computed, the rows of G it overlaps
        # are read (into _M) before 0 and ê are written over them
        self._buf = np.zeros((m + 1) ** 2)
        self._Gp = self._buf.reshape(m + 1, m + 1)
        self._Gp_G = self._Gp[:m, :m]
        self._rhs_p = self._buf[m * m - m : m * m + 2 * m]
        # [0; ê] written by one C call (a numpy slice assignment from a tuple: 0.5 against
        # 0.2 µs), at the right-hand side's byte offset in the buffer; the zeros as pad bytes
        # (0.0 is all zero bytes; struct writes pads as zeros: no tuple of zeros joined to ê)
        self._pack_rhs = struct.Struct(f"{8 * m}x{m}d").pack_into
        self._buf_bytes = memoryview(cast(Any, self._buf)).cast("B")
        self._rhs_off = (m * m - m) * self._buf.itemsize
        self._u1 = np.ones(m + 1)  # [u; 1]: Jpᵀ [u; 1] = Âᵀ u + dq_post
        self._u1_head = self._u1[:m]
        self.damped = 0
        self.fallbacks = 0

    def solve_rows(self, Jp: Mat, e_hat: tuple[float, ...]) -> Vec:
        """:meth:`solve` with the posture step as an extra row: ``Jp`` (m+1, n) is ``Â``
        with ``dq_post`` below it (C-contiguous, e.g. Pinocchio's 6×7 Jacobian whose unused
        last row was overwritten). Seven calls instead of ten: one Gram matrix gives G and
        ``Â dq_post``, one product ``Jpᵀ [u; 1]`` gives ``Âᵀ u + dq_post``; the same
        operations on the same numbers as :meth:`solve` (``tests/test_fastpaths.py``).

        Args:
            Jp: the rows of Â (m) and the posture step [rad] (1), (m+1, n).
            e_hat: the unweighted task error, a tuple of m floats.

        Returns:
            A scratch buffer (n,), overwritten by the next call.
        """
        mujoco.mju_mulMatMatT(self._Gp, Jp, Jp)
        self._blocks[...] = self._Gp_G  # diag(G - t² W⁻², G + d² W⁻², G): G, then the shifts
        np.add(self._diag2, self._shift2, self._diag2)
        self._pack_rhs(self._buf_bytes, self._rhs_off, *e_hat)  # [0; ê]; b follows
        m = self.m
        if mujoco.mju_cholFactor(self._M, _MINDIAG) != 3 * m:  # near a singularity
            return self.solve(Jp[:m], e_hat, Jp[m].copy())
        mujoco.mju_cholSolve(self._x, self._M, self._rhs_p)
        np.subtract(self._x_e, self._x_post, self._u1_head)
        self._u1.dot(Jp, self._dq)  # Jpᵀ [u; 1] (numpy's call: 0.38 µs, mju_mulMatTVec 0.61)
        return self._dq

    def solve(self, A_hat: Mat, e_hat: ArrayLike, dq_post: Vec) -> Vec:
        """The joint step [rad] (n,).

        Args:
            A_hat: the unweighted task Jacobian (m, n), C-contiguous (a view is fine).
            e_hat: the unweighted task error (m floats): ``e / weights``.
            dq_post: the posture step (n,) [rad], projected on the null space.

        Returns:
            A scratch buffer (n,), overwritten by the next call.
        """
        m = self.m
        G = self._G
        mujoco.mju_mulMatMatT(G, A_hat, A_hat)  # G = Â Âᵀ
        rhs = self._rhs
        self._rhs_e[:] = e_hat
        mujoco.mju_mulMatVec(self._rhs_post, A_hat, dq_post)
        self._blocks[...] = G  # diag(G - t² W⁻², G + damping² W⁻², G): G, then the shifts
        np.add(self._diag2, self._shift2, self._diag2)
        x = self._x
        if mujoco.mju_cholFactor(self._M, _MINDIAG) == 3 * m:
            mujoco.mju_cholSolve(x, self._M, rhs)  # first block: x = 0
        else:  # smallest singular value <= threshold: damping raised
            A = self.weights[:, None] * A_hat
            _, sv, _, info = lapack.dgesdd(A, compute_uv=0)
            s_min = float(sv[-1])
            if info != 0 or s_min < LEAN_MIN_SINGULAR or s_min <= self.rank_tol:
                return self._svd(A, e_hat, dq_post)
            self.damped += 1
            lam2 = self.damping**2
            if s_min < self.threshold:
                lam2 += (1.0 - (s_min / self.threshold) ** 2) * self.damping_max**2
            blocks2 = self._blocks2
            blocks2[0] = G
            blocks2[1] = G
            blocks2[0] += lam2 * self._winv2
            if mujoco.mju_cholFactor(self._M2, _MINDIAG) != 2 * m:
                return self._svd(A, e_hat, dq_post)
            mujoco.mju_cholSolve(x[m:], self._M2, rhs[m:])
        u = self._u
        np.subtract(self._x_e, self._x_post, out=u)  # (G + λ²W⁻²)⁻¹ ê - G⁻¹ Â dq_post
        dq = self._dq
        mujoco.mju_mulMatTVec(dq, A_hat, u)
        dq += dq_post
        return dq

    def _svd(self, A: Mat, e_hat: ArrayLike, dq_post: Vec) -> Vec:
        self.fallbacks += 1
        e = self.weights * np.asarray(e_hat, dtype=float)
        dq, V_r = dls_solve(A, e, self.damping, self.damping_max, self.threshold, self.rank_tol)
        dq += dq_post - V_r @ (V_r.T @ dq_post)
        self._dq[:] = dq
        return self._dq


# ----------------------------------------------------------------------------------------


class DiffIK:
    """Stateful differential IK: integrates joint commands toward a moving tool target.

    Attributes:
        kin: the arm kinematics.
        cfg: the parameters.
        q_cmd: last joint command [rad] (7,).
        qdot_cmd: ``(q_cmd - previous q_cmd) / dt`` [rad/s] (7,), for servo feed-forward
            (after :meth:`step_fast`, computed when read).
        x_ref: reference tool x axis (world) for ``heading="hold"``.
        error: last task error before the step ``(|e_p| [m], tilt/rotation angle [rad])``.
    """

    def __init__(self, kin: ArmKinematics, cfg: DiffIKConfig | None = None) -> None:
        self.kin = kin
        self.cfg = c = cfg or DiffIKConfig()
        self._qdot_max = c.velocity_scale * np.asarray(kin.model.velocityLimit, float)
        self._lo = kin.q_lower + c.joint_margin
        self._hi = kin.q_upper - c.joint_margin
        self.q_cmd: Vec = kin.q_home.copy()
        self.x_ref: Vec = np.array([1.0, 0.0, 0.0])
        self.error: tuple[float, float] = (0.0, 0.0)
        nq = kin.nq
        w = c.rotation_weight
        m = 5 if c.heading == "free" else 6
        self._dls = LeanDLS(
            m, nq, c.damping, c.damping_max, c.singular_threshold, (1.0, 1.0, 1.0) + (w,) * (m - 3)
        )
        self._tmp = np.zeros(nq)
        # step_fast's commands: the last and the new one in the two rows of one buffer, in
        # turn (row _par holds q_cmd), so that one product gives the servo command
        # [row 0; row 1; 1] (2 nq + 1): the trailing 1 lets one product add a constant (the
        # posture step's c q_home)
        self._QQ1 = np.zeros(2 * nq + 1)
        self._QQ1[-1] = 1.0
        self._QQ_flat = self._QQ1[: 2 * nq]
        self._QQ = self._QQ_flat.reshape(2, nq)
        self._Qrow = (self._QQ[0], self._QQ[1])
        self._par = 0
        self._q_prev: Vec = self._QQ[1]  # the command before q_cmd (step_fast's qdot_cmd)
        self._qd_dt = 1.0
        self._qdot: Vec | None = np.zeros(nq)  # qdot_cmd once known (None: to compute)
        # per IK period dt: _period_constants
        self._per_dt: tuple = (math.nan,)
        # what step_fast reads per call, in one tuple
        self._free = c.heading == "free"
        # the tool frame's LOCAL Jacobian and placement in one Pinocchio call where this
        # Pinocchio leaves the placement where local_pass_pose found it (else three calls)
        pose = local_pass_pose(kin.model, kin.data, kin.fid_tool, kin.q_home)
        self._fast = (kin.model, kin.data, kin.fid_tool, self._dls.solve_rows, self._lo,
                      self._hi, self._Qrow, c.use_measured, pose)  # fmt: skip
        # per (dt, ff) of step_fast's servo command: (dt, ff, K for q_cmd in row 0, row 1)
        self._servo: tuple = (0.0, None, None, None)
        self._noclip = 0  # step_fast's next steps that need no clamp (> 0; _clip_free)
        self.reset(kin.q_home)

    @property
    def qdot_cmd(self) -> Vec:
        """``(q_cmd - previous q_cmd) / dt`` [rad/s] (7,)."""
        qd = self._qdot
        if qd is None:
            qd = self._qdot = (self.q_cmd - self._q_prev) / self._qd_dt
        return qd

    @qdot_cmd.setter
    def qdot_cmd(self, value: Vec) -> None:
        self._qdot = value

    def reset(self, q: ArrayLike, x_ref: ArrayLike | None = None) -> None:
        """Start from posture ``q`` [rad]; hold heading ``x_ref`` (default: current x axis)."""
        self.q_cmd = np.asarray(q, dtype=float).copy()
        self.qdot_cmd = np.zeros(self.kin.nq)
        _, R = self.kin.tool_pose(self.q_cmd)
        self.x_ref = R[:, 0].copy() if x_ref is None else unit(x_ref, field="x_ref")
        self.error = (0.0, 0.0)

    @property
    def lean_stats(self) -> tuple[int, int]:
        """``(damped, fallbacks)`` of the DLS solver since construction (see :class:`LeanDLS`)."""
        return self._dls.damped, self._dls.fallbacks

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
        z_t = unit(z_target, field="z_target")
        if cfg.heading == "free":
            px, py, pz = np.asarray(p_target, dtype=float).reshape(3).tolist()
            zx, zy, zz = z_t.tolist()
            self.step_fast(np.asarray(q, dtype=float), px, py, pz, zx, zy, zz, dt, unit_axis=True)
            qdot = self.qdot_cmd
            self.q_cmd = self.q_cmd.copy()
            self.qdot_cmd = qdot
            return self.q_cmd.copy()
        q0 = np.asarray(q, dtype=float) if cfg.use_measured else self.q_cmd
        p, R, J = self.kin.tool_pose_jacobian(q0)
        e_p = np.asarray(p_target, dtype=float) - p
        e_w = pin.log3(frame_from_axis(z_t, self.x_ref) @ R.T)
        rot = clip_norm(e_w, cfg.max_angular_speed * dt)
        self.error = (norm3(e_p), norm3(e_w))
        # task [J_v; w J_w], error [e_p; w rot]: the weight w is folded into the solve
        e_hat = np.concatenate([clip_norm(e_p, cfg.max_speed * dt), rot])
        dq_post = (cfg.posture_gain * dt) * (self.kin.q_home - q0)
        dq = self._dls.solve(J, cfg.gain * e_hat, dq_post).copy()
        dq = scale_to_speed(dq, self._qdot_max * dt)
        q_new = np.clip(q0 + dq, self._lo, self._hi)
        self.qdot_cmd = (q_new - self.q_cmd) / dt
        self.q_cmd = q_new
        return q_new.copy()

    def step_fast(
        self, q: Vec, px: float, py: float, pz: float, zx: float, zy: float, zz: float,
        dt: float, ctrl: Vec | None = None, ff: Vec | None = None, unit_axis: bool = False,
    ) -> None:  # fmt: skip
        """:meth:`step` for the control loop: the target as plain floats, no copies, and
        optionally the servo command.

        :attr:`q_cmd` is one of two buffers used in turn (a reference held across calls
        sees it overwritten two steps later); :attr:`qdot_cmd` is computed when read.
        ``heading="hold"`` goes through :meth:`step`.

        Args:
            q: measured joint positions [rad] (7,) (read when ``cfg.use_measured``).
            px, py, pz: tool-tip target in the world [m].
            zx, zy, zz: desired tool axis (non-zero; normalised here).
            dt: IK period [s] (> 0).
            ctrl: if given, ``q_cmd + ff * qdot_cmd`` is written into it (7,)
                (:func:`avic.robot_assets.servo_ctrl`'s command, as ``(1 + ff/dt) q_cmd -
                (ff/dt) q_prev`` in one product: rounding differs by ~1e-15 rad).
            ff: the servo's velocity feed-forward gains ``kv / kp`` (7,), with ``ctrl``;
                read once per (``dt``, array object): do not modify it in place.
            unit_axis: the axis is unit already (:meth:`step`'s, :func:`unit_axes`'): not
                normalised again (free heading; ``heading="hold"`` normalises in :meth:`step`).
        """
        if not self._free:
            self.step(q, np.array([px, py, pz]), np.array([zx, zy, zz]), dt)
            if ctrl is not None:
                if ff is None:
                    raise ConfigError("a servo command needs ff", field="ff")
                np.multiply(ff, self.qdot_cmd, out=ctrl)
                ctrl += self.q_cmd
            return
        per_dt = self._per_dt
        if per_dt[0] != dt:  # the constants of this IK period
            per_dt = self._per_dt = self._period_constants(dt)
            self._noclip = 0
        if not unit_axis:
            nz = math.sqrt(zx * zx + zy * zy + zz * zz)
            if not math.isfinite(nz) or nz < 1e-12:
                raise ConfigError(f"must be a finite non-zero 3-vector, got {(zx, zy, zz)!r}",
                                  field="z_target")  # fmt: skip
            zx, zy, zz = zx / nz, zy / nz, zz / nz
        _, lim_p, lim_w, g, dq_max, dq_min, c_qhome, m_c, post = per_dt
        model, data, fid, solve_rows, lo, hi, rows, measured, pose = self._fast
        # the new command goes into the other row of the command buffer, then is q_cmd
        a = self._par
        qc = rows[a]
        if self.q_cmd is not qc:  # set from outside (reset, step): into the buffer
            qc[:] = self.q_cmd
            self.q_cmd = qc
            self._noclip = 0
        q0 = np.asarray(q, dtype=float) if measured else qc
        # one kinematics pass (joint Jacobians, tool placement), then the Jacobian in the tool
        # frame (LOCAL): rows 0-2 the tip velocity in tool axes, rows 3-4 the angular
        # velocity about the tool's x and y axes, B^T J_w: the 5-D task in tool axes (a
        # rotation of the world-axes task: the same step); row 5 (about the tool axis, free)
        # is overwritten with the posture step
        if pose is not None:  # one call: the placement is left in pose's view (local_pass_pose)
            J = pin.computeFrameJacobian(model, data, q0, fid, _LOCAL)
            r00, r10, r20, r01, r11, r21, r02, r12, r22, p0, p1, p2 = pose.tolist()
        else:
            pin.computeJointJacobians(model, data, q0)
            J = pin.getFrameJacobian(model, data, fid, _LOCAL)
            (r00, r01, r02, p0), (r10, r11, r12, p1), (r20, r21, r22, p2), _ = (
                pin.updateFramePlacement(model, data, fid).homogeneous.tolist()
            )
        # position error, limited to max_speed * dt
        ex, ey, ez = px - p0, py - p1, pz - p2
        n_p = math.sqrt(ex * ex + ey * ey + ez * ez)
        if n_p > lim_p:
            k = lim_p / n_p
            ex, ey, ez = ex * k, ey * k, ez * k
        # tilt error (tilt_error): rotation vector turning the tool axis R[:, 2] onto z
        ax = r12 * zz - r22 * zy
        ay = r22 * zx - r02 * zz
        az = r02 * zy - r12 * zx
        s = math.sqrt(ax * ax + ay * ay + az * az)
        c = r02 * zx + r12 * zy + r22 * zz
        if s < 1e-12:
            wx, wy, wz = (
                (0.0, 0.0, 0.0) if c > 0.0 else (math.pi * r00, math.pi * r10, math.pi * r20)
            )
        else:
            k = math.atan2(s, c) / s
            wx, wy, wz = ax * k, ay * k, az * k
        n_w = math.sqrt(wx * wx + wy * wy + wz * wz)
        self.error = (n_p, n_w)
        if n_w > lim_w:
            k = lim_w / n_w
            wx, wy, wz = wx * k, wy * k, wz * k
        # the errors in tool axes: R^T e_p, and the tilt about x and y, B^T e_w (unweighted:
        # the rotation weight is in the solver)
        e = (
            g * (r00 * ex + r10 * ey + r20 * ez),
            g * (r01 * ex + r11 * ey + r21 * ez),
            g * (r02 * ex + r12 * ey + r22 * ez),
            g * (r00 * wx + r10 * wy + r20 * wz),
            g * (r01 * wx + r11 * wy + r21 * wz),
        )
        # posture step c (q_home - q0), as c q_home - c q0 in one call, into row 5: from the
        # command buffer, -c q_cmd + c q_home · 1 in one product (numpy's call: 0.3 µs against
        # mju_addScl's 0.5)
        if measured:
            mujoco.mju_addScl(J[5], c_qhome, q0, m_c)
        else:
            post[a].dot(self._QQ1, J[5])
        dq = solve_rows(J, e)
        # scale to the joint speed limits (scale_to_speed), then clamp to the joint limits;
        # |dq| <= min(dq_max) (|dq|_2 first: one call) means every ratio <= 1
        if mujoco.mju_norm(dq) > dq_min and max(map(abs, dq.tolist())) > dq_min:
            tmp = self._tmp
            np.abs(dq, out=tmp)
            np.divide(tmp, dq_max, out=tmp)
            ratio = float(np.max(tmp))
            if not ratio <= 1.0:
                dq /= ratio
        qn = rows[1 - a]
        np.add(q0, dq, qn)
        k = self._noclip
        if k > 0:  # no joint can have reached its limit since the last clamp (_clip_free)
            self._noclip = k - 1
        else:
            _clip(qn, lo, hi, qn)
            if k < 0:
                self._noclip = k + 1
            elif not measured:
                self._noclip = self._clip_free(qn, dq_max)
        self._q_prev = qc
        self._qd_dt = dt
        self._qdot = None
        self.q_cmd = qn
        self._par = a = 1 - a
        if ctrl is not None:
            sv = self._servo
            if sv[0] != dt or sv[1] is not ff:
                sv = self._servo = self._servo_matrices(dt, ff)
            sv[2 + a].dot(self._QQ_flat, ctrl)

    def _clip_free(self, q: Vec, dq_max: Vec) -> int:
        """How many of :meth:`step_fast`'s next commands need no clamp to the joint limits:
        from the command ``q`` [rad] (7,) (clamped) each step moves joint i by at most
        ``dq_max[i]`` (its speed limit; |dq| <= min(dq_max) or scaled to it), so a joint
        ``d`` from its nearest limit cannot pass it within ``d / dq_max[i] - 1`` steps
        (one step of margin for rounding): the clamp of those steps is the identity, and
        skipping it gives the same bits. Near a limit (fewer than ``_CLIP_NEAR`` steps)
        -``_CLIP_NEAR``: clamp that many steps before measuring again. The base posture is
        the last command (``use_measured`` false: the measured q would be a jump)."""
        room = np.minimum(q - self._lo, self._hi - q)  # (7,) [rad]
        n = math.floor(float(np.min(room / dq_max))) - 1
        return n if n >= _CLIP_NEAR else -_CLIP_NEAR

    def _period_constants(self, dt: float) -> tuple:
        """``(dt, max_speed dt, max_angular_speed dt, gain, dq_max, min(dq_max), c q_home,
        -c, (P_0, P_1))`` with ``c = posture_gain dt``, for :meth:`step_fast`; ``P_r`` (n,
        2n + 1) gives the posture step ``c (q_home - q_cmd)`` from the command buffer with
        ``q_cmd`` in its row r."""
        if not dt > 0.0:
            raise ConfigError(f"must be positive, got {dt!r}", field="dt")
        cfg = self.cfg
        c_post = cfg.posture_gain * dt
        dq_max = self._qdot_max * dt
        c_qhome = c_post * self.kin.q_home
        # P_r [row 0; row 1; 1] = c q_home - c q_cmd with q_cmd in row r (n, 2n + 1)
        n = self.kin.nq
        post = np.zeros((2, n, 2 * n + 1))
        for r in (0, 1):
            post[r, :, r * n : (r + 1) * n] = np.diag(np.full(n, -c_post))
            post[r, :, -1] = c_qhome
        return (dt, cfg.max_speed * dt, cfg.max_angular_speed * dt, cfg.gain, dq_max,
                float(np.min(dq_max)), c_qhome, -c_post, (post[0], post[1]))  # fmt: skip

    def _servo_matrices(self, dt: float, ff: ArrayLike | None) -> tuple:
        """``(dt, ff, K0, K1)``: ``K_r [q_row0; q_row1] = (1 + f) q_cmd - f q_prev`` with
        ``f = ff / dt`` and q_cmd in row r of the command buffer (7, 14)."""
        if ff is None:
            raise ConfigError("a servo command needs ff", field="ff")
        f = np.asarray(ff, dtype=float) / dt
        n = self.kin.nq
        K0 = np.zeros((n, 2 * n))
        K0[:, :n] = np.diag(1.0 + f)
        K0[:, n:] = np.diag(-f)
        K1 = np.ascontiguousarray(np.roll(K0, n, axis=1))
        return (dt, ff, K0, K1)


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
