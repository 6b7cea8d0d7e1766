"""World poses of the scene's bodies from recorded joint positions (MuJoCo forward
kinematics on a private MjData), for replaying a run in the viewer.
"""

from __future__ import annotations

import mujoco
import numpy as np
from avic.core.errors import AssetError
from avic.recorder.meshes import Array
from avic.robot_assets.names import JOINTS


class BodyPoses:
    """World poses of the model's bodies for joint positions of the 7 arm joints.

    Args:
        model: the compiled scene; must have the joints :data:`avic.robot_assets.names.JOINTS`.

    Raises:
        AssetError: a joint is missing or is not a hinge or slide joint.
    """

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        adr, driven_joints = [], []
        for name in JOINTS:
            j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
            if j < 0:
                raise AssetError(f"the model has no joint {name!r}")
            if int(model.jnt_type[j]) not in (
                int(mujoco.mjtJoint.mjJNT_HINGE),
                int(mujoco.mjtJoint.mjJNT_SLIDE),
            ):
                raise AssetError(f"joint {name!r} is not a 1-DoF joint")
            adr.append(int(model.jnt_qposadr[j]))
            driven_joints.append(j)
        self.qpos_adr = np.asarray(adr, dtype=np.int64)
        driven = np.zeros(model.nbody, dtype=bool)
        driven[model.jnt_bodyid[driven_joints]] = True
        for b in range(1, model.nbody):  # parents come before children in MuJoCo
            driven[b] |= driven[model.body_parentid[b]]
        #: Ids of the bodies that move with the arm joints.
        self.moving = np.flatnonzero(driven)
        #: Ids of the other bodies (the world body excluded).
        self.static = np.flatnonzero(~driven)[1:]
        self.data.qpos[:] = model.qpos0
        mujoco.mj_kinematics(model, self.data)
        #: Poses at ``qpos0``: (nbody, 3) positions [m], (nbody, 4) quaternions (w, x, y, z).
        self.xpos0 = self.data.xpos.copy()
        self.xquat0 = self.data.xquat.copy()

    def poses(self, q: Array) -> tuple[Array, Array]:
        """Positions (f, b, 3) [m] and quaternions (f, b, 4) **(x, y, z, w)** of the moving
        bodies for joint positions ``q`` (f, 7) [rad]."""
        m, d = self.model, self.data
        q = np.asarray(q, dtype=np.float64)
        pos = np.empty((q.shape[0], self.moving.size, 3))
        quat = np.empty((q.shape[0], self.moving.size, 4))
        d.qpos[:] = m.qpos0
        for i in range(q.shape[0]):
            d.qpos[self.qpos_adr] = q[i]
            mujoco.mj_kinematics(m, d)
            pos[i] = d.xpos[self.moving]
            quat[i] = d.xquat[self.moving]
        return pos, quat[..., [1, 2, 3, 0]]
