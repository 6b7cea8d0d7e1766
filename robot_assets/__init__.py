"""The simulated robot: example-robot-data Panda + F/T sensor + spherical cleaning tool.

* :mod:`avic.robot_assets.urdf` locates the Panda URDF and derives the 7-DoF arm URDF;
* :mod:`avic.robot_assets.tool` holds the sensor/tool geometry and inertia;
* :mod:`avic.robot_assets.mujoco_model` builds the MuJoCo robot and scene (``MjSpec``);
* :mod:`avic.robot_assets.names` lists every element name.

The MuJoCo-dependent names (``build_robot_spec``, ``build_scene_spec``, ...) are imported
lazily, so that ``import robot_assets`` (e.g. for the Pinocchio model) does not load MuJoCo.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from avic.robot_assets.config import HOME_Q, PANDA_Q_LOWER, PANDA_Q_UPPER, ArmConfig
from avic.robot_assets.names import (
    ACTUATORS,
    BODY_BASE,
    BODY_FLANGE,
    BODY_SENSOR,
    BODY_TOOL,
    GEOM_SENSOR,
    GEOM_STEM,
    GEOM_TOOL,
    JOINTS,
    KEY_HOME,
    SENSOR_FORCE,
    SENSOR_TORQUE,
    SITE_FLANGE,
    SITE_FT,
    SITE_TOOL,
)
from avic.robot_assets.servo import servo_ctrl
from avic.robot_assets.tool import ToolGeometry, tool_geometry
from avic.robot_assets.urdf import arm_urdf_text, panda_mesh_dir, panda_urdf_path

if TYPE_CHECKING:
    from avic.robot_assets.mujoco_model import (
        build_robot_spec,
        build_scene_spec,
        check_warnings,
        compile_scene,
        measure_tool_stiffness,
        reset_home,
        warning_counts,
    )

_LAZY = {
    "build_robot_spec",
    "build_scene_spec",
    "check_warnings",
    "compile_scene",
    "measure_tool_stiffness",
    "reset_home",
    "warning_counts",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module("avic.robot_assets.mujoco_model"), name)
    raise AttributeError(f"module 'avic.robot_assets' has no attribute {name!r}")


__all__ = [
    "ACTUATORS",
    "BODY_BASE",
    "BODY_FLANGE",
    "BODY_SENSOR",
    "BODY_TOOL",
    "GEOM_SENSOR",
    "GEOM_STEM",
    "GEOM_TOOL",
    "HOME_Q",
    "JOINTS",
    "KEY_HOME",
    "PANDA_Q_LOWER",
    "PANDA_Q_UPPER",
    "SENSOR_FORCE",
    "SENSOR_TORQUE",
    "SITE_FLANGE",
    "SITE_FT",
    "SITE_TOOL",
    "ArmConfig",
    "ToolGeometry",
    "arm_urdf_text",
    "build_robot_spec",
    "build_scene_spec",
    "check_warnings",
    "compile_scene",
    "measure_tool_stiffness",
    "panda_mesh_dir",
    "panda_urdf_path",
    "reset_home",
    "servo_ctrl",
    "tool_geometry",
    "warning_counts",
]
