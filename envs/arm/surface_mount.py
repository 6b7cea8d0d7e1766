"""The MuJoCo build of a surface: the geometry of :mod:`avic.geometry.surfaces` on a spring
mount (:mod:`avic.envs.arm.mount`), as a tilted box (plane, slope) or a height field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from avic.core.errors import ConfigError
from avic.envs.arm.mount import (
    MountConfig,
    MountHandle,
    StiffnessMount,
    add_spring_body,
    check_k_e,
    style_surface_geom,
)
from avic.geometry.surfaces import (
    HFieldPlan,
    HFieldRule,
    Surface,
    SurfaceConfig,
    _check_radius,
    check_hfield_resolution,
    hfield_samples,
    make_surface,
)


@dataclass(frozen=True)
class SurfaceMount:
    """What :func:`add_to_spec` built.

    Attributes:
        surface: analytic world-frame geometry (ground truth of the undeflected surface).
        mount: names and constants of the spring mount; ``mount.bind(model)`` gives ids.
        hfield: the checked resolution for height-field kinds, else ``None``.
        hfield_name: name of the height-field asset ("" for plane/slope).
    """

    surface: Surface
    mount: StiffnessMount
    hfield: HFieldPlan | None
    hfield_name: str

    def bind(self, model: mujoco.MjModel) -> MountHandle:
        """Ids in the compiled model (see :class:`avic.envs.arm.mount.MountHandle`)."""
        return self.mount.bind(model)


def add_to_spec(
    spec: mujoco.MjSpec,
    surface: SurfaceConfig,
    *,
    center_xy: tuple[float, float],
    k_e: float,
    tool_radius: float,
    mount: MountConfig | None = None,
    rule: HFieldRule | None = None,
    name: str = "surface",
) -> SurfaceMount:
    """Build ``surface`` into ``spec`` on a spring mount of stiffness ``k_e`` [N/m].

    Creates, under the world body:

    * body ``{name}`` at ``(center_xy, surface.z0)`` in the world, yawed by the surface's
      ``direction``, mass ``mount.mass``, gravity-compensated;
    * slide joint ``{name}_slide`` along the mean outward normal, stiffness ``k_e``,
      damping ``2 ζ sqrt(k_e m)``, rest position 0 = the nominal surface;
    * geom ``{name}_geom``: a box whose top face is the plane / slope, or a height field
      over the asset ``{name}_hfield`` (plus an exclude of world-body contacts).

    Set ``spec.option.timestep`` before calling (the spring and contact time constant are
    checked against it). ``tool_radius`` [m] is the spherical tool's radius, used by the
    height-field resolution rule.
    """
    if not isinstance(surface, SurfaceConfig):
        raise ConfigError(f"expected a surface config, got {type(surface).__name__}", field="kind")
    mount = mount or MountConfig()
    rule = rule or HFieldRule()
    k = check_k_e(k_e)
    _check_radius(tool_radius)
    geo = make_surface(surface, center_xy)
    lu, lv = surface.size
    t = mount.thickness
    plan: HFieldPlan | None = None
    if surface.HFIELD:
        plan = check_hfield_resolution(geo, tool_radius=tool_radius, rule=rule)
    body = add_spring_body(
        spec,
        name=name,
        pos=geo.origin_world,
        quat=geo.quat_world_local,
        axis_local=geo.mount_axis_local,
        k_e=k,
        mount=mount,
        inertia_box=(lu / 2, lv / 2, t / 2),
    )
    geom_name = f"{name}_geom"
    hname = ""
    if plan is None:
        th = math.radians(getattr(surface, "angle", 0.0))
        n_local = geo.mount_axis_local
        geom = body.add_geom(
            name=geom_name,
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[lu / (2.0 * math.cos(th)), lv / 2.0, t],
            pos=[-t * n_local[0], -t * n_local[1], -t * n_local[2]],
            quat=[math.cos(-th / 2), 0.0, math.sin(-th / 2), 0.0],
        )
    else:
        hname = f"{name}_hfield"
        _, _, f = hfield_samples(geo, plan.nrow, plan.ncol)
        fmin, fmax = float(f.min()), float(f.max())
        span = fmax - fmin
        elevation = span if span > 1e-9 else 1e-9
        data = (f - fmin) / elevation if span > 1e-9 else np.zeros_like(f)
        hf = spec.add_hfield(
            name=hname, nrow=plan.nrow, ncol=plan.ncol, size=[lu / 2, lv / 2, elevation, t]
        )
        hf.userdata = data.astype(np.float32).ravel().tolist()
        geom = body.add_geom(
            name=geom_name,
            type=mujoco.mjtGeom.mjGEOM_HFIELD,
            hfieldname=hname,
            pos=[0.0, 0.0, fmin],
        )
    style_surface_geom(
        geom,
        mount.replace(contact_impedance=mount.hfield_contact_impedance)
        if surface.HFIELD
        else mount,
    )
    mount_rec = StiffnessMount(
        body_name=name,
        joint_name=f"{name}_slide",
        geom_names=(geom_name,),
        axis_world=geo.mount_axis_world,
        mass=mount.mass,
        damping_ratio=mount.damping_ratio,
        k_e=k,
    )
    return SurfaceMount(surface=geo, mount=mount_rec, hfield=plan, hfield_name=hname)
