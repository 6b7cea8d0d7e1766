"""The MuJoCo model of the Panda with F/T sensor and spherical cleaning tool (MjSpec).

:func:`build_robot_spec` plays the role of mujoco_menagerie's ``panda.xml``: MuJoCo's own
URDF importer reads the arm URDF of :mod:`avic.robot_assets.urdf` (collision STL meshes, the
URDF inertials, joint ranges and effort limits); the hand-written part then adds the
``panda``/``visual``/``collision`` default classes, visual twins of the collision meshes, the
sensor and tool bodies, the F/T sensors, the position actuators and the ``home`` keyframe.
:func:`build_scene_spec` plays the role of ``scene.xml``: it starts from the robot spec (an
MjSpec counterpart of ``<include>``: same name space, no prefix) and adds physics options,
lighting and, through a callback, the surface. There is no floor.

Servo: MuJoCo joint-space ``position`` actuators (``kp``, ``kv`` per joint, control range =
joint range, force range = URDF effort limit when ``torque_limits``), integrated with the
``implicitfast`` integrator. Gravity is compensated ideally by MuJoCo body ``gravcomp=1`` on
every moving body, sensor and tool included; the compensation is a passive force
(``qfrc_gravcomp``), not routed through the actuators (joint ``actuatorgravcomp`` is off),
so it does not count against the torque limits. This mimics libfranka's internal gravity
compensation with a correctly configured end-effector load.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import mujoco
import numpy as np
from avic.core.errors import AssetError, SimulationError
from avic.robot_assets import names as N
from avic.robot_assets.config import ArmConfig
from avic.robot_assets.tool import BodyInertia, tool_geometry
from avic.robot_assets.urdf import ARM_LINKS, mujoco_urdf_text
from numpy.typing import NDArray

SurfaceCallback = Callable[[mujoco.MjSpec], None]

_RGBA_LINK = (0.95, 0.95, 0.95, 1.0)
_RGBA_DARK = (0.15, 0.15, 0.15, 1.0)
_RGBA_SENSOR = (0.55, 0.55, 0.6, 1.0)
_RGBA_TOOL = (0.2, 0.45, 0.85, 1.0)


def _add_defaults(spec: mujoco.MjSpec) -> tuple[mujoco.MjsDefault, mujoco.MjsDefault]:
    robot = spec.add_default(N.CLASS_ROBOT, spec.default)
    vis = spec.add_default(N.CLASS_VISUAL, robot)
    vis.geom.contype = 0
    vis.geom.conaffinity = 0
    vis.geom.group = N.GROUP_VISUAL
    vis.geom.density = 0.0
    col = spec.add_default(N.CLASS_COLLISION, robot)
    col.geom.contype = N.CONTYPE_ARM
    col.geom.conaffinity = N.CONAFFINITY_ARM
    col.geom.group = N.GROUP_COLLISION
    return vis, col


def _set_inertial(body: mujoco.MjsBody, inertia: BodyInertia) -> None:
    body.explicitinertial = True
    body.mass = inertia.mass
    body.ipos = inertia.com
    i = inertia.inertia
    body.fullinertia = [i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]]


def _classify_link_geoms(
    spec: mujoco.MjSpec, vis: mujoco.MjsDefault, col: mujoco.MjsDefault
) -> None:
    """Name the imported mesh geoms ``<link>_collision`` and give each a visual twin."""
    for link in ARM_LINKS:
        body = spec.body(link)
        if body is None:
            raise AssetError(f"MuJoCo's URDF import produced no body {link!r}")
        for k, geom in enumerate(list(body.geoms)):
            suffix = "" if k == 0 else f"_{k}"
            geom.name = f"{link}_collision{suffix}"
            geom.classname = col
            geom.contype = N.CONTYPE_ARM
            geom.conaffinity = N.CONAFFINITY_ARM
            geom.group = N.GROUP_COLLISION
            body.add_geom(
                default=vis,
                name=f"{link}_visual{suffix}",
                type=geom.type,
                meshname=geom.meshname,
                pos=geom.pos,
                quat=geom.quat,
                rgba=_RGBA_LINK,
            )


def _add_tool(
    spec: mujoco.MjSpec, cfg: ArmConfig, vis: mujoco.MjsDefault, col: mujoco.MjsDefault
) -> None:
    """Sensor body, tool body, their geoms, the three sites and the F/T sensors."""
    geo = tool_geometry(cfg)
    flange = spec.body(N.BODY_FLANGE)
    flange.add_site(name=N.SITE_FLANGE, size=[0.005, 0, 0], rgba=[1, 0, 0, 0.5])

    sensor = flange.add_body(name=N.BODY_SENSOR)
    _set_inertial(sensor, geo.sensor)
    half_h = 0.5 * geo.sensor_height
    size_s = [geo.sensor_radius, half_h, 0.0]
    kw_s = {"type": mujoco.mjtGeom.mjGEOM_CYLINDER, "size": size_s, "pos": [0, 0, half_h]}
    sensor.add_geom(default=col, name=N.GEOM_SENSOR, **kw_s)
    sensor.add_geom(default=vis, name=f"{N.GEOM_SENSOR}_visual", rgba=_RGBA_SENSOR, **kw_s)

    tool = sensor.add_body(name=N.BODY_TOOL, pos=geo.p_flange_ft)
    _set_inertial(tool, geo.tool)
    tool.add_site(name=N.SITE_FT, size=[0.004, 0, 0], rgba=[0, 1, 0, 0.5])
    tool.add_site(name=N.SITE_TOOL, pos=geo.p_ft_tip, size=[0.003, 0, 0], rgba=[1, 1, 0, 0.8])
    if geo.stem_length > 0.0:
        half_l = 0.5 * geo.stem_length
        kw_t = {
            "type": mujoco.mjtGeom.mjGEOM_CYLINDER,
            "size": [geo.stem_radius, half_l, 0.0],
            "pos": [0, 0, half_l],
        }
        tool.add_geom(default=col, name=N.GEOM_STEM, **kw_t)
        tool.add_geom(default=vis, name=f"{N.GEOM_STEM}_visual", rgba=_RGBA_DARK, **kw_t)
    kw_b = {
        "type": mujoco.mjtGeom.mjGEOM_SPHERE,
        "size": [geo.tool_radius, 0, 0],
        "pos": geo.p_ft_sphere,
    }
    tool.add_geom(default=col, name=N.GEOM_TOOL, **kw_b)
    tool.add_geom(default=vis, name=f"{N.GEOM_TOOL}_visual", rgba=_RGBA_TOOL, **kw_b)

    for name, kind in (
        (N.SENSOR_FORCE, mujoco.mjtSensor.mjSENS_FORCE),
        (N.SENSOR_TORQUE, mujoco.mjtSensor.mjSENS_TORQUE),
    ):
        spec.add_sensor(name=name, type=kind, objtype=mujoco.mjtObj.mjOBJ_SITE, objname=N.SITE_FT)


def build_robot_spec(cfg: ArmConfig | None = None) -> mujoco.MjSpec:
    """The arm with sensor, tool, actuators and ``home`` keyframe, as an editable MjSpec.

    Element names are the constants of :mod:`avic.robot_assets.names`. Inertias are the URDF
    inertials (mesh geoms carry no mass) plus the sensor/tool inertias of
    :func:`avic.robot_assets.tool.tool_geometry`.

    Raises:
        AssetError: the URDF or its meshes cannot be found or imported.
    """
    cfg = cfg or ArmConfig()
    try:
        spec = mujoco.MjSpec.from_string(mujoco_urdf_text())
    except Exception as e:  # mujoco raises ValueError for parse errors
        raise AssetError(f"MuJoCo cannot import the Panda URDF: {e}") from e
    spec.modelname = N.MODEL_NAME
    # The URDF importer defaults would drop contype=conaffinity=0 geoms and fuse welded
    # bodies at compile time; the visual twins and the flange/sensor/tool bodies must stay.
    spec.compiler.discardvisual = False
    spec.compiler.fusestatic = False
    vis, col = _add_defaults(spec)
    _classify_link_geoms(spec, vis, col)

    base = spec.body(N.BODY_BASE)
    base.pos = list(cfg.base_pos)
    base.quat = [math.cos(0.5 * cfg.base_yaw), 0.0, 0.0, math.sin(0.5 * cfg.base_yaw)]
    for link in ARM_LINKS[1:]:
        spec.body(link).gravcomp = 1.0 if cfg.gravcomp else 0.0

    joints = [spec.joint(name) for name in N.JOINTS]
    if any(j is None for j in joints) or len(spec.joints) != len(N.JOINTS):
        raise AssetError(f"expected exactly the joints {N.JOINTS} in the arm URDF")
    for i, joint in enumerate(joints):
        joint.armature = cfg.armature[i]
        joint.damping = [cfg.damping[i], 0.0, 0.0]  # linear term; no polynomial terms
        joint.frictionloss = 0.0
        joint.actgravcomp = False
        joint.actfrclimited = (
            mujoco.mjtLimited.mjLIMITED_TRUE
            if cfg.torque_limits
            else mujoco.mjtLimited.mjLIMITED_FALSE
        )

    _add_tool(spec, cfg, vis, col)
    if cfg.gravcomp:
        spec.body(N.BODY_SENSOR).gravcomp = 1.0
        spec.body(N.BODY_TOOL).gravcomp = 1.0

    for i, (name, joint) in enumerate(zip(N.ACTUATORS, joints, strict=True)):
        act = spec.add_actuator(name=name, target=joint.name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=cfg.kp[i], kv=cfg.kv[i])
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = list(joint.range)
        act.classname = spec.find_default(N.CLASS_ROBOT)

    spec.add_key(name=N.KEY_HOME, qpos=list(cfg.home), ctrl=list(cfg.home))
    return spec


def build_scene_spec(
    cfg: ArmConfig | None = None, add_surface: SurfaceCallback | None = None
) -> mujoco.MjSpec:
    """The simulation scene: the robot spec plus options, light and (optionally) a surface.

    Args:
        cfg: the arm; ``cfg.timestep`` sets the physics step.
        add_surface: called as ``add_surface(spec)`` after the arm is in place; it adds the
            surface bodies/geoms (and may add assets, contact pairs, sensors, and joints
            after the arm's, such as the surface's spring mount: the ``home`` keyframe sets
            the 7 arm joints and MuJoCo fills the rest with their rest values).

    Raises:
        AssetError: the callback added joints before the arm's.
    """
    cfg = cfg or ArmConfig()
    spec = build_robot_spec(cfg)
    opt = spec.option
    opt.timestep = cfg.timestep
    opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.stat.center = [0.45, 0.0, 0.35]
    spec.stat.extent = 1.2
    spec.visual.headlight.diffuse = [0.6, 0.6, 0.6]
    spec.visual.headlight.ambient = [0.3, 0.3, 0.3]
    spec.worldbody.add_light(name="top", pos=[0.4, 0.0, 2.0], dir=[0.0, 0.0, -1.0])
    if add_surface is not None:
        add_surface(spec)
        if [j.name for j in spec.joints[: len(N.JOINTS)]] != list(N.JOINTS):
            raise AssetError("add_surface must add its joints after the arm's: qpos[:7] is the arm")
    return spec


def compile_scene(
    cfg: ArmConfig | None = None, add_surface: SurfaceCallback | None = None
) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """Compile :func:`build_scene_spec` and return ``(model, data)`` reset to ``home``.

    Raises:
        AssetError: the scene does not compile.
    """
    spec = build_scene_spec(cfg, add_surface)
    try:
        model = spec.compile()
    except Exception as e:
        raise AssetError(f"the arm scene does not compile: {e}") from e
    data = mujoco.MjData(model)
    reset_home(model, data)
    return model, data


def reset_home(model: mujoco.MjModel, data: mujoco.MjData) -> None:
    """Reset ``data`` to the ``home`` keyframe (qpos, ctrl) and run forward kinematics."""
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, N.KEY_HOME)
    if key < 0:
        raise AssetError(f"the model has no {N.KEY_HOME!r} keyframe")
    mujoco.mj_resetDataKeyframe(model, data, key)
    mujoco.mj_forward(model, data)


def warning_counts(data: mujoco.MjData) -> dict[str, int]:
    """Non-zero MuJoCo warning counters of ``data``, by warning name."""
    out = {}
    for i, w in enumerate(data.warning):
        if w.number:
            out[mujoco.mjtWarning(i).name] = int(w.number)
    return out


def check_warnings(data: mujoco.MjData) -> None:
    """Raise :class:`SimulationError` if MuJoCo raised any warning since the last reset."""
    counts = warning_counts(data)
    if counts:
        raise SimulationError(f"MuJoCo warnings: {counts}", reason="mujoco_warning")


def _site_id(model: mujoco.MjModel, name: str) -> int:
    sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name)
    if sid < 0:
        raise AssetError(f"the model has no site {name!r}")
    return sid


def measure_tool_stiffness(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    *,
    force: float = 50.0,
    direction: tuple[float, float, float] = (0.0, 0.0, 1.0),
    settle: float = 0.5,
    hold: float = 1.0,
    site: str = N.SITE_TOOL,
    vel_tol: float = 1e-6,
) -> float:
    """Static Cartesian stiffness of the servoed arm at a site along a world direction [N/m].

    Works on a copy of ``data`` (``data`` is untouched): holds ``data.ctrl``, lets the arm
    settle for ``settle`` [s], records the site position, then applies the force
    ``force * direction`` [N] at the site (as ``xfrc_applied`` on the site's body with the
    matching moment about its centre of mass, refreshed every step, so that it loads the
    F/T sensor like a contact force) for ``hold`` [s] and returns ``force / displacement along direction``.
    Measure in a contact-free scene: contacts would add their own stiffness.

    Raises:
        SimulationError: the arm is still moving (joint speed > ``vel_tol`` [rad/s]) at the
            end of either phase, or the displacement has the wrong sign.
    """
    sid = _site_id(model, site)
    bid = int(model.site_bodyid[sid])
    u = np.asarray(direction, dtype=float)
    u = u / np.linalg.norm(u)
    d = mujoco.MjData(model)
    mujoco.mj_copyData(d, model, data)
    d.qfrc_applied[:] = 0.0
    d.xfrc_applied[:] = 0.0

    def run(duration: float, wrench: NDArray[np.float64] | None) -> NDArray[np.float64]:
        for _ in range(max(1, round(duration / model.opt.timestep))):
            if wrench is not None:  # the force acts at the site: add its moment about the COM
                d.xfrc_applied[bid, :3] = wrench
                d.xfrc_applied[bid, 3:] = np.cross(d.site_xpos[sid] - d.xipos[bid], wrench)
            mujoco.mj_step(model, d)
        mujoco.mj_forward(model, d)
        if float(np.max(np.abs(d.qvel))) > vel_tol:
            raise SimulationError(
                f"arm not at rest after {duration} s (|qvel| = {np.max(np.abs(d.qvel)):.3g})",
                reason="not_settled",
            )
        return d.site_xpos[sid].copy()

    p0 = run(settle, None)
    p1 = run(hold, force * u)
    dx = float((p1 - p0) @ u)
    if dx <= 0.0:
        raise SimulationError(f"displacement {dx:.3g} m opposes the applied force", reason="sign")
    return force / dx
