"""Geometry and inertia of the F/T sensor and the spherical cleaning tool (pure math).

Both the MuJoCo model and the Pinocchio model take their sensor/tool numbers from
:func:`tool_geometry`, so the two agree exactly.

Layout along the flange z axis (the tool axis; it points away from the arm, i.e. down in
the home posture)::

    z = 0                 flange (panda_link8), sensor body origin
    0 .. h_s              F/T sensor housing, a solid cylinder (body "ft_sensor_body")
    z = h_s               measuring face = tool body origin = site "ft_sensor"
    h_s .. h_s+L          stem, a solid cylinder              (body "tool")
    h_s+L+r               sphere centre
    h_s+L+2r              tool tip = site "tool_tip" (lowest point of the sphere on the axis)

Why a sphere: its contact with MuJoCo planes, boxes and height fields is a robust analytic
(or convex) collision with a single, well-defined contact point whose normal is the surface
normal at that point, whatever the tool tilt; a flat disc or a cylinder end would switch
between edge and face contacts when tilted and make the normal force ill-defined.

The stem and the sphere have one uniform density chosen so that their total mass is
``ArmConfig.tool_mass``; the sensor housing is a uniform cylinder of mass ``sensor_mass``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from avic.robot_assets.config import ArmConfig
from numpy.typing import NDArray

Vec3 = NDArray[np.float64]
Mat3 = NDArray[np.float64]


@dataclass(frozen=True)
class BodyInertia:
    """Rigid-body inertia in a body frame.

    Attributes:
        mass: [kg].
        com: centre of mass in the body frame [m], shape (3,).
        inertia: rotational inertia about the centre of mass, body axes [kg m^2], (3, 3).
    """

    mass: float
    com: Vec3
    inertia: Mat3


@dataclass(frozen=True)
class ToolGeometry:
    """Sensor and tool placement (all frames are parallel to the flange frame).

    Attributes:
        p_flange_ft: origin of the tool body / F/T site in the flange frame [m].
        p_ft_sphere: sphere centre in the tool body frame [m].
        p_ft_tip: tool tip in the tool body frame [m].
        p_flange_tip: tool tip in the flange frame [m].
        sensor_radius, sensor_height, stem_radius, stem_length, tool_radius: [m].
        sensor: inertia of the sensor housing in the flange (= sensor body) frame.
        tool: inertia of stem + sphere in the tool body frame.
    """

    p_flange_ft: Vec3
    p_ft_sphere: Vec3
    p_ft_tip: Vec3
    p_flange_tip: Vec3
    sensor_radius: float
    sensor_height: float
    stem_radius: float
    stem_length: float
    tool_radius: float
    sensor: BodyInertia
    tool: BodyInertia


def cylinder_inertia(mass: float, radius: float, length: float) -> Mat3:
    """Inertia of a solid cylinder about its centre, axis along z [kg m^2]."""
    ixx = mass * (3.0 * radius**2 + length**2) / 12.0
    return np.diag([ixx, ixx, 0.5 * mass * radius**2])


def sphere_inertia(mass: float, radius: float) -> Mat3:
    """Inertia of a solid sphere about its centre [kg m^2]."""
    return np.eye(3) * (0.4 * mass * radius**2)


def combine(parts: list[tuple[float, Vec3, Mat3]]) -> BodyInertia:
    """Sum of point-located inertias ``(mass [kg], com [m], inertia about com)``.

    Uses the parallel-axis theorem about the combined centre of mass.
    """
    mass = sum(m for m, _, _ in parts)
    if mass <= 0.0:
        return BodyInertia(0.0, np.zeros(3), np.zeros((3, 3)))
    com = sum((m * c for m, c, _ in parts), np.zeros(3)) / mass
    inertia = np.zeros((3, 3))
    for m, c, i in parts:
        d = c - com
        inertia += i + m * (float(d @ d) * np.eye(3) - np.outer(d, d))
    return BodyInertia(float(mass), com, inertia)


def tool_geometry(cfg: ArmConfig) -> ToolGeometry:
    """Placement and inertia of the sensor and the tool for ``cfg``."""
    r, ls, rs = cfg.tool_radius, cfg.stem_length, cfg.stem_radius
    v_stem = math.pi * rs**2 * ls
    v_sphere = 4.0 / 3.0 * math.pi * r**3
    rho = cfg.tool_mass / (v_stem + v_sphere)
    m_stem, m_sphere = rho * v_stem, rho * v_sphere
    z = np.array([0.0, 0.0, 1.0])
    tool = combine(
        [
            (m_stem, 0.5 * ls * z, cylinder_inertia(m_stem, rs, ls)),
            (m_sphere, (ls + r) * z, sphere_inertia(m_sphere, r)),
        ]
    )
    h = cfg.sensor_height
    sensor = BodyInertia(
        cfg.sensor_mass, 0.5 * h * z, cylinder_inertia(cfg.sensor_mass, cfg.sensor_radius, h)
    )
    return ToolGeometry(
        p_flange_ft=h * z,
        p_ft_sphere=(ls + r) * z,
        p_ft_tip=(ls + 2.0 * r) * z,
        p_flange_tip=(h + ls + 2.0 * r) * z,
        sensor_radius=cfg.sensor_radius,
        sensor_height=h,
        stem_radius=rs,
        stem_length=ls,
        tool_radius=r,
        sensor=sensor,
        tool=tool,
    )
