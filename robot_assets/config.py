"""Configuration of the simulated arm: servo gains, joint dynamics, tool and base placement."""

from __future__ import annotations

import math
from dataclasses import dataclass

from avic.core.config import Config, param
from avic.core.errors import ConfigError

#: The Panda's usual "ready" posture [rad]; with it the tool points straight down.
HOME_Q: tuple[float, ...] = (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785)

#: Joint limits of the Panda [rad] as in the example-robot-data URDF (used for validation
#: only; the models read the limits from the URDF itself).
PANDA_Q_LOWER: tuple[float, ...] = (-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973)
PANDA_Q_UPPER: tuple[float, ...] = (2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973)

NJ = 7
#: Largest allowed bound on (fastest servo mode frequency x time step), see ArmConfig.check.
MAX_OMEGA_DT = 1.5


@dataclass(frozen=True, kw_only=True)
class ArmConfig(Config):
    """The 7-DoF Panda with F/T sensor and spherical cleaning tool, as simulated.

    The servo is MuJoCo's joint-space position actuator,
    ``tau_i = kp_i (ctrl_i - q_i) - kv_i qdot_i``, integrated with ``implicitfast`` so that the
    velocity term (and joint damping) is implicit. The defaults give a vertical Cartesian
    stiffness at the tool of about 1.8e5 N/m in the home posture (see
    :func:`avic.robot_assets.measure_tool_stiffness`); ``kv`` is close to critical damping of each
    joint with the home-posture joint inertia (armature included).
    """

    kp: tuple[float, ...] = param(
        (6.0e4, 6.0e4, 6.0e4, 6.0e4, 2.0e4, 2.0e4, 2.0e4),
        lo=0.0,
        lo_open=True,
        hi=1.0e6,
        unit="N m/rad",
        doc="joint servo stiffness per joint",
    )
    kv: tuple[float, ...] = param(
        (400.0, 600.0, 450.0, 450.0, 100.0, 100.0, 100.0),
        lo=0.0,
        hi=1.0e5,
        unit="N m s/rad",
        doc="joint servo damping per joint",
    )
    armature: tuple[float, ...] = param(
        (0.1,) * NJ,
        lo=0.0,
        hi=10.0,
        unit="kg m^2",
        doc="reflected rotor inertia per joint (same value in MuJoCo and Pinocchio)",
    )
    damping: tuple[float, ...] = param(
        (1.0,) * NJ,
        lo=0.0,
        hi=1.0e3,
        unit="N m s/rad",
        doc="viscous joint friction per joint (MuJoCo passive force; not in the mass matrix)",
    )
    torque_limits: bool = param(
        True, doc="clamp each joint's actuator torque to the URDF effort limit (87/12 N m)"
    )
    gravcomp: bool = param(
        True, doc="ideal gravity compensation of arm, sensor and tool (MuJoCo body gravcomp)"
    )
    tool_radius: float = param(
        0.02, lo=0.005, hi=0.08, unit="m", doc="radius of the spherical cleaning tool"
    )
    tool_mass: float = param(
        0.12, lo=0.001, hi=5.0, unit="kg", doc="mass of the tool below the sensor (stem + sphere)"
    )
    stem_length: float = param(
        0.05, lo=0.0, hi=0.3, unit="m", doc="length of the stem between sensor and sphere"
    )
    stem_radius: float = param(0.01, lo=0.001, hi=0.05, unit="m", doc="radius of the stem")
    sensor_mass: float = param(
        0.25, lo=0.0, hi=5.0, unit="kg", doc="mass of the F/T sensor housing (not measured by it)"
    )
    sensor_radius: float = param(0.04, lo=0.005, hi=0.1, unit="m", doc="F/T sensor radius")
    sensor_height: float = param(
        0.025, lo=0.001, hi=0.1, unit="m", doc="F/T sensor height (flange to measuring face)"
    )
    base_pos: tuple[float, float, float] = param(
        (0.0, 0.0, 0.0), lo=-10.0, hi=10.0, unit="m", doc="position of panda_link0 in the world"
    )
    base_yaw: float = param(
        0.0, lo=-math.pi, hi=math.pi, unit="rad", doc="rotation of panda_link0 about world z"
    )
    home: tuple[float, ...] = param(
        HOME_Q, lo=-math.pi, hi=math.pi, unit="rad", doc="joint posture of the 'home' keyframe"
    )
    timestep: float = param(
        1.0e-3, lo=1.0e-5, hi=5.0e-3, unit="s", doc="MuJoCo physics time step of the scene"
    )

    def check(self) -> None:
        for name in ("kp", "kv", "armature", "damping", "home"):
            if len(getattr(self, name)) != NJ:
                raise ConfigError(
                    f"expected {NJ} values, got {len(getattr(self, name))}", field=name
                )
        for i, (q, lo, hi) in enumerate(zip(self.home, PANDA_Q_LOWER, PANDA_Q_UPPER, strict=True)):
            if not lo <= q <= hi:
                raise ConfigError(
                    f"{q!r} is outside the joint range [{lo:g}, {hi:g}] rad", field=f"home[{i}]"
                )
        if min(self.armature) > 0.0:
            # M(q) >= diag(armature), so the fastest servo mode is bounded by
            # omega_max <= sqrt(max kp_i / armature_i); semi-implicit Euler needs omega dt < 2.
            bound = self.timestep * math.sqrt(
                max(k / a for k, a in zip(self.kp, self.armature, strict=True))
            )
            if bound > MAX_OMEGA_DT:
                raise ConfigError(
                    f"servo too stiff for the time step: timestep * sqrt(max kp/armature) = "
                    f"{bound:.3g} > {MAX_OMEGA_DT}; lower kp, raise armature or shorten timestep",
                    field="timestep",
                )
        if self.stem_radius > self.tool_radius:
            raise ConfigError(
                f"stem radius {self.stem_radius:g} m exceeds the tool radius "
                f"{self.tool_radius:g} m",
                field="stem_radius",
            )

    @property
    def tool_length(self) -> float:
        """Distance from the flange to the tool tip along the tool axis [m]."""
        return self.sensor_height + self.stem_length + 2.0 * self.tool_radius
