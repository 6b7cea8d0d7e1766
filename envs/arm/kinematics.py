"""Kinematics and rigid-body dynamics of the arm with Pinocchio.

The model is built from the same 7-DoF URDF text as the MuJoCo model
(:func:`avic.robot_assets.arm_urdf_text`: hand and fingers removed), with the same base
placement, the same joint armature and the sensor/tool inertias of
:func:`avic.robot_assets.tool_geometry` appended to joint 7 at the flange, so the mass matrix and
the gravity torques agree with MuJoCo's ``mj_fullM`` and ``qfrc_bias`` (to ~1e-13 in the
tests).

Joint damping is stored in ``model.damping`` for reference only: it is a velocity-dependent
passive torque in MuJoCo (``qfrc_passive = -damping * qdot``) and is not part of the mass
matrix, the gravity vector or Pinocchio's RNEA; add ``-damping * qdot`` yourself where a
full torque balance is needed.

Frames added on top of the URDF's (all parallel to ``panda_link8``; names as in MuJoCo):
``ft_sensor_body`` and ``tool`` (body frames), ``flange``, ``ft_sensor`` and ``tool_tip``
(operational frames).

Jacobians are 6x7 ``[v; w]`` in ``LOCAL_WORLD_ALIGNED``: the linear velocity of the frame
origin and the angular velocity, both in world axes (MuJoCo ``mj_jacSite`` order
``[jacp; jacr]``).
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pinocchio as pin
from avic.core.errors import AssetError
from avic.robot_assets import (
    BODY_FLANGE,
    BODY_SENSOR,
    BODY_TOOL,
    JOINTS,
    SITE_FLANGE,
    SITE_FT,
    SITE_TOOL,
    ArmConfig,
    arm_urdf_text,
    tool_geometry,
)
from avic.robot_assets.tool import BodyInertia
from numpy.typing import ArrayLike, NDArray

Vec = NDArray[np.float64]
Mat = NDArray[np.float64]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_LOCAL = pin.ReferenceFrame.LOCAL


def local_pass_pose(model: pin.Model, data: pin.Data, fid: int, q: ArrayLike) -> Vec | None:
    """Where one ``pin.computeFrameJacobian(model, data, q, fid, LOCAL)`` leaves the frame's
    world placement: a (12,) float view ``(R column-major (9), p (3))`` of ``data.iMf[0]``,
    or None where this Pinocchio does otherwise.

    The LOCAL Jacobian's backward pass ends with the frame's world placement in
    ``data.iMf[0]`` (Pinocchio 3-4; ``oMf`` is not updated), and an ``SE3``'s rotation
    (column-major) and translation are 12 consecutive doubles, so one ``tolist()`` of the
    view reads the whole pose (0.14 µs against 0.67 µs for ``updateFramePlacement(...)
    .homogeneous.tolist()``). Both are internals: checked here at ``q`` + 0.1 (away from
    the zeros of a home posture) against ``computeJointJacobians`` + ``getFrameJacobian``
    + ``updateFramePlacement`` to 1e-12 (other products, same formulas), the view against
    ``iMf[0]``'s own rotation and translation exactly. The view is valid while ``data``
    lives (the caller keeps it).
    """
    q1 = np.asarray(q, dtype=float) + 0.1
    ref = model.createData()
    pin.computeJointJacobians(model, ref, q1)
    J0 = pin.getFrameJacobian(model, ref, fid, _LOCAL)
    H0 = pin.updateFramePlacement(model, ref, fid).homogeneous
    J1 = pin.computeFrameJacobian(model, data, q1, fid, _LOCAL)
    M = data.iMf[0]
    R = M.rotation
    if R.dtype != np.float64 or R.strides != (8, 24):  # not a column-major 3×3 view
        return None
    view = np.lib.stride_tricks.as_strided(R, shape=(12,), strides=(8,), writeable=False)
    v = view.copy()
    if not (np.array_equal(v[:9], M.rotation.ravel(order="F"))
            and np.array_equal(v[9:], M.translation)):  # fmt: skip
        return None
    H1 = np.eye(4)
    H1[:3, :3] = v[:9].reshape(3, 3, order="F")
    H1[:3, 3] = v[9:]
    if not (np.allclose(J1, J0, rtol=0.0, atol=1e-12)
            and np.allclose(H1, H0, rtol=0.0, atol=1e-12)):  # fmt: skip
        return None
    return view


def _pin_inertia(b: BodyInertia) -> pin.Inertia:
    return pin.Inertia(b.mass, np.asarray(b.com, dtype=float), np.asarray(b.inertia, dtype=float))


def build_pin_model(cfg: ArmConfig | None = None) -> pin.Model:
    """The 7-DoF Pinocchio model matching :func:`avic.robot_assets.build_robot_spec` for ``cfg``.

    Raises:
        AssetError: the URDF does not yield the seven Panda joints.
    """
    cfg = cfg or ArmConfig()
    try:
        model = pin.buildModelFromXML(arm_urdf_text())
    except (RuntimeError, ValueError) as e:
        raise AssetError(f"Pinocchio cannot parse the arm URDF: {e}") from e
    names = tuple(model.names[1:])
    if model.nq != len(JOINTS) or names != JOINTS:
        raise AssetError(f"expected joints {JOINTS}, Pinocchio found {names}")

    # Base placement: world <- panda_link0, a translation and a yaw.
    c, s = math.cos(cfg.base_yaw), math.sin(cfg.base_yaw)
    T_world_base = pin.SE3(
        np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), np.array(cfg.base_pos, float)
    )
    model.jointPlacements[1] = T_world_base * model.jointPlacements[1]
    for fid in range(1, model.nframes):
        frame = model.frames[fid]
        if frame.parentJoint == 0:
            frame.placement = T_world_base * frame.placement
            model.frames[fid] = frame

    model.armature[:] = np.asarray(cfg.armature, dtype=float)
    model.damping[:] = np.asarray(cfg.damping, dtype=float)

    geo = tool_geometry(cfg)
    fid_flange = model.getFrameId(BODY_FLANGE)
    if fid_flange >= model.nframes:
        raise AssetError(f"the arm URDF has no frame {BODY_FLANGE!r}")
    flange = model.frames[fid_flange]
    jid = flange.parentJoint
    T_j_flange = flange.placement
    T_j_tool = T_j_flange * pin.SE3(np.eye(3), geo.p_flange_ft)

    model.appendBodyToJoint(jid, _pin_inertia(geo.sensor), T_j_flange)
    model.appendBodyToJoint(jid, _pin_inertia(geo.tool), T_j_tool)
    f_sensor = model.addBodyFrame(BODY_SENSOR, jid, T_j_flange, fid_flange)
    f_tool = model.addBodyFrame(BODY_TOOL, jid, T_j_tool, f_sensor)
    op = pin.FrameType.OP_FRAME
    model.addFrame(pin.Frame(SITE_FLANGE, jid, fid_flange, T_j_flange, op))
    model.addFrame(pin.Frame(SITE_FT, jid, f_tool, T_j_tool, op))
    T_j_tip = T_j_tool * pin.SE3(np.eye(3), geo.p_ft_tip)
    model.addFrame(pin.Frame(SITE_TOOL, jid, f_tool, T_j_tip, op))
    return model


@functools.lru_cache(maxsize=16)
def _shared_pin_model(cfg: ArmConfig) -> pin.Model:
    """:func:`build_pin_model`, once per configuration (a frozen, hashable dataclass): the
    URDF parse and the tool bodies cost about 0.5 ms, a copy of the result 5 µs."""
    return build_pin_model(cfg)


class ArmKinematics:
    """Tool pose, Jacobian, mass matrix and gravity of the arm for a joint vector ``q``.

    One :class:`pinocchio.Data` is reused by every call (not thread-safe; make one instance
    per thread). Every method recomputes what it needs from ``q`` (no hidden caching), at
    a cost of a few microseconds.

    Attributes:
        cfg: the arm configuration the model was built for.
        model, data: the Pinocchio model and its work data.
        q_lower, q_upper: joint limits [rad], shape (7,).
        q_home: home posture [rad], shape (7,).
    """

    def __init__(self, cfg: ArmConfig | None = None) -> None:
        self.cfg = cfg or ArmConfig()
        # a copy of the model built once per configuration: each instance may edit its own
        self.model = pin.Model(_shared_pin_model(self.cfg))
        self.data = self.model.createData()
        self.q_lower: Vec = self.model.lowerPositionLimit.copy()
        self.q_upper: Vec = self.model.upperPositionLimit.copy()
        self.q_home: Vec = np.array(self.cfg.home, dtype=float)
        self._lower = np.tril_indices(self.model.nv, -1)
        self.fid_tool = self.frame_id(SITE_TOOL)
        self.fid_ft = self.frame_id(SITE_FT)
        self.fid_flange = self.frame_id(SITE_FLANGE)

    @property
    def nq(self) -> int:
        """Number of joints (7)."""
        return int(self.model.nq)

    def frame_id(self, name: str) -> int:
        """Index of a Pinocchio frame by name.

        Raises:
            AssetError: no such frame.
        """
        if not self.model.existFrame(name):
            raise AssetError(f"the arm model has no frame {name!r}")
        return int(self.model.getFrameId(name))

    def frame_pose(self, q: ArrayLike, fid: int) -> tuple[Vec, Mat]:
        """``(p_world_frame (3,) [m], R_world_frame (3, 3))`` of frame ``fid``."""
        pin.forwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        T = pin.updateFramePlacement(self.model, self.data, fid)
        return T.translation.copy(), T.rotation.copy()

    def tool_pose(self, q: ArrayLike) -> tuple[Vec, Mat]:
        """``(p_world_tool (3,) [m], R_world_tool (3, 3))``; the tool axis is ``R[:, 2]``."""
        return self.frame_pose(q, self.fid_tool)

    def frame_jacobian(self, q: ArrayLike, fid: int) -> Mat:
        """6x7 Jacobian ``[v; w]`` of frame ``fid`` in world-aligned axes ([m/rad]; [1])."""
        return pin.computeFrameJacobian(self.model, self.data, np.asarray(q, float), fid, _LWA)

    def tool_jacobian(self, q: ArrayLike) -> Mat:
        """6x7 Jacobian ``J_tool = [v; w]`` of the tool tip, world-aligned axes."""
        return self.frame_jacobian(q, self.fid_tool)

    def tool_pose_jacobian(self, q: ArrayLike) -> tuple[Vec, Mat, Mat]:
        """``(p_world_tool, R_world_tool, J_tool)`` with a single kinematics pass."""
        J = pin.computeFrameJacobian(
            self.model, self.data, np.asarray(q, float), self.fid_tool, _LWA
        )
        T = self.data.oMf[self.fid_tool]
        return T.translation.copy(), T.rotation.copy(), J

    def mass_matrix(self, q: ArrayLike) -> Mat:
        """Joint-space mass matrix M(q) [kg m^2], 7x7 symmetric, armature included."""
        M = pin.crba(self.model, self.data, np.asarray(q, dtype=float)).copy()
        M[self._lower] = M.T[self._lower]  # crba fills the upper triangle only
        return M

    def gravity(self, q: ArrayLike) -> Vec:
        """Generalised gravity torques g(q) [N m] (the torque that holds the arm still)."""
        return pin.computeGeneralizedGravity(self.model, self.data, np.asarray(q, float)).copy()

    def clip_to_limits(self, q: ArrayLike, margin: float = 0.0) -> Vec:
        """``q`` clamped to the joint limits shrunk by ``margin`` [rad]."""
        return np.clip(np.asarray(q, float), self.q_lower + margin, self.q_upper - margin)

    def random_configuration(self, rng: np.random.Generator, margin: float = 0.0) -> Vec:
        """A uniformly random ``q`` within the joint limits shrunk by ``margin`` [rad]."""
        return rng.uniform(self.q_lower + margin, self.q_upper - margin)
