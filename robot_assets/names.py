"""Names of the elements of the MuJoCo arm model (and of the matching Pinocchio frames).

Other modules must refer to model elements through these constants only.
"""

from __future__ import annotations

from avic.robot_assets.urdf import ARM_JOINTS, FLANGE_LINK

MODEL_NAME = "panda"

#: Hinge joints, base to wrist (same names in MuJoCo and Pinocchio).
JOINTS: tuple[str, ...] = ARM_JOINTS
#: Joint-space position actuators, one per joint, same order as :data:`JOINTS`.
ACTUATORS: tuple[str, ...] = tuple(f"actuator{i}" for i in range(1, 8))

#: Fixed base link of the arm.
BODY_BASE = "panda_link0"
#: Flange body (zero mass, 0.107 m beyond joint 7); the sensor is welded to it.
BODY_FLANGE = FLANGE_LINK
#: F/T sensor housing, welded to the flange.
BODY_SENSOR = "ft_sensor_body"
#: Cleaning tool (stem + sphere), welded to the sensor's measuring face.
BODY_TOOL = "tool"

#: Site at the flange origin, axes of ``panda_link8``.
SITE_FLANGE = "flange"
#: F/T measuring frame: origin of the tool body, on the sensor's measuring face.
SITE_FT = "ft_sensor"
#: Tool tip: the lowest point of the sphere along the tool axis (site z = tool axis).
SITE_TOOL = "tool_tip"

#: MuJoCo ``force`` sensor at :data:`SITE_FT` (3 values, site frame) [N].
SENSOR_FORCE = "ft_force"
#: MuJoCo ``torque`` sensor at :data:`SITE_FT` (3 values, site frame) [N m].
SENSOR_TORQUE = "ft_torque"

#: The sphere that touches the surface.
GEOM_TOOL = "tool_sphere"
#: Collision cylinder of the stem.
GEOM_STEM = "tool_stem"
#: Collision cylinder of the sensor housing.
GEOM_SENSOR = "ft_sensor_housing"

#: Keyframe of the home posture (qpos and ctrl).
KEY_HOME = "home"

#: Default classes (mujoco_menagerie conventions).
CLASS_ROBOT = "panda"
CLASS_VISUAL = "visual"
CLASS_COLLISION = "collision"
#: Geom groups of visual and collision geoms.
GROUP_VISUAL = 2
GROUP_COLLISION = 3
#: Collision bits of every arm/tool collision geom: they collide with any geom whose
#: ``conaffinity`` has bit 0 set (MuJoCo's default), never with each other.
CONTYPE_ARM = 1
CONAFFINITY_ARM = 0
