"""Commands for the joint-space position servo (pure functions, no MuJoCo)."""

from __future__ import annotations

import numpy as np
from avic.robot_assets.config import ArmConfig
from numpy.typing import ArrayLike, NDArray


def servo_ctrl(q_cmd: ArrayLike, qdot_cmd: ArrayLike | None, cfg: ArmConfig) -> NDArray[np.float64]:
    """Actuator controls that make the position servo track ``q_cmd`` moving at ``qdot_cmd``.

    MuJoCo's position actuator applies ``kp (ctrl - q) - kv qdot``; with
    ``ctrl = q_cmd + (kv / kp) qdot_cmd`` that equals ``kp (q_cmd - q) + kv (qdot_cmd - qdot)``,
    a PD servo with velocity feed-forward, which removes the ``kv/kp * qdot`` tracking lag.

    Args:
        q_cmd: joint position command [rad], shape (7,).
        qdot_cmd: joint velocity of the command [rad/s], shape (7,), or ``None`` (zero).
        cfg: the arm (servo gains).
    """
    q = np.asarray(q_cmd, dtype=float)
    if qdot_cmd is None:
        return q.copy()
    kp = np.asarray(cfg.kp)
    kv = np.asarray(cfg.kv)
    return q + (kv / kp) * np.asarray(qdot_cmd, dtype=float)
