"""The MuJoCo build of a surface: the geometry of :mod:`avic.geometry.surfaces` on a spring
mount (:mod:`avic.envs.arm.mount`), as a tilted box (plane, slope) or a height field.

Height-field kinds touch the tool through a **tangent-plane proxy** by default
(``mount.hfield_contact = "proxy"``): a small box on the surface body, invisible (group 3),
whose top face :class:`ContactProxy` moves every physics step to the tangent plane of the
*analytic* surface at the foot of the sphere centre's normal. For a sphere of radius R on
a surface whose valleys are wider than the sphere (R κ < 1, checked by the height-field
rule), the distance from the centre to that plane is the exact distance to the surface and
its normal the exact normal, so the contact is one smooth plane contact: no grid edges, no
contact-set changes, no single-step force artefacts, and friction behaves as on the plane.
The height field is kept for drawing only (``contype = conaffinity = 0``). The plane's error
from the one-step-old tool position is κ d²/2 (d the distance moved in a step: 4e-8 m at
10 cm/s on a 5 mm, 15 cm sinusoid), against the grid's ``max_interp_error`` of 1e-4 m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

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

HFIELD_TIMECONST = 0.003
"""solref time constant [s] of a height field touched directly (``hfield_contact = "hfield"``):
the setting its ``hfield_contact_impedance`` was measured with."""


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
    proxy_name: str = ""
    proxy_half_thickness: float = 0.0

    def bind(self, model: mujoco.MjModel) -> MountHandle:
        """Ids in the compiled model (see :class:`avic.envs.arm.mount.MountHandle`)."""
        return self.mount.bind(model)

    def bind_proxy(self, model: mujoco.MjModel, tool_geom: int) -> ContactProxy | None:
        """The run-time :class:`ContactProxy` of a height field built with a proxy, else None."""
        if not self.proxy_name:
            return None
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, self.proxy_name)
        if bid < 0:
            raise KeyError(f"proxy body {self.proxy_name!r} not in the model")
        return ContactProxy(self.surface, bid, int(model.body_parentid[bid]), tool_geom,
                            self.proxy_half_thickness)  # fmt: skip


@dataclass(eq=False)
class ContactProxy:
    """Moves the tangent-plane proxy geom under the tool (module docstring).

    Call :meth:`update` before every ``mj_step`` (:meth:`step` does both). The foot point is
    found in the surface body's frame, where the surface is ``z = f(u, v)``, by the
    fixed-point iteration ``(u, v) <- c_uv - ((c - p)·n) n_uv`` from the last foot, until
    the foot moves less than ``tol`` [m] (it contracts by about R κ per iteration: R κ < 1
    is the height-field rule's first condition). A foot off by δ puts the plane only
    κ δ²/2 off the surface (second order): δ = 1e-7 m gives 1e-13 m at κ = 20 1/m.

    Attributes:
        surface: the analytic geometry (its ``local_height_at``).
        body_id: the proxy body (a joint-less child of the surface body: its pose is
            ``body_pos``/``body_quat``, read by MuJoCo's kinematics every step; a geom moved
            inside a multi-geom body would not be, since the body's collision BVH is built
            at compile time); parent_id: the surface body; tool_geom: the tool sphere.
        half_thickness: the proxy box's half thickness [m].
        far: sphere-centre distance [m] beyond which the foot is not refined (no contact
            possible; the iteration need not converge that far out, where d κ may exceed 1).
        foot_local: the last foot point (u, v, f) [m] in the body frame.
        normal_world: the proxy plane's outward normal in world axes, the normal of the
            contacts of the last step (``None`` before the first update): the direction of
            the true normal force at the contact point (the tool tip's own xy is R sin α
            away from it when the tool is tilted by α).
    """

    surface: Surface
    body_id: int
    parent_id: int
    tool_geom: int
    half_thickness: float
    far: float = 0.05
    tol: float = 1e-7
    max_iter: int = 30
    foot_local: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    normal_world: tuple[float, float, float] | None = None
    _last: tuple[float, float, float] | None = field(default=None, repr=False)
    _last_time: float = field(default=-1.0, repr=False)
    _foot_prev: tuple[float, float] = field(default=(0.0, 0.0), repr=False)

    def reset(self) -> None:
        """Forget the last tool position and foot (after a reset of MjData): the next run
        starts as on a freshly built scene."""
        self._last = None
        self._last_time = -1.0
        self.foot_local = [0.0, 0.0, 0.0]
        self._foot_prev = (0.0, 0.0)
        self.normal_world = None

    def update(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Place the proxy's top face on the tangent plane under the tool's sphere centre."""
        cx, cy, cz = data.geom_xpos[self.tool_geom].tolist()
        bx, by, bz = data.xpos[self.parent_id].tolist()
        r = data.xmat[self.parent_id].tolist()  # row-major R_world_body
        dx, dy, dz = cx - bx, cy - by, cz - bz
        cu = r[0] * dx + r[3] * dy + r[6] * dz  # R^T (c - p_body)
        cv = r[1] * dx + r[4] * dy + r[7] * dz
        cw = r[2] * dx + r[5] * dy + r[8] * dz
        # MjData's poses are those of the last step's start; the collision of the coming step
        # uses the state after it: extrapolate one step (error ~ a dt², < 1e-9 m here)
        last = self._last
        self._last = (cu, cv, cw)
        if last is not None and data.time > self._last_time:
            cu, cv, cw = 2.0 * cu - last[0], 2.0 * cv - last[1], 2.0 * cw - last[2]
        self._last_time = data.time
        lu, lv = self.surface.config.size
        hu, hv = 0.5 * lu, 0.5 * lv
        height = self.surface.local_height_at
        fl = self.foot_local
        if last is None:
            u, v = cu, cv
        else:  # warm start: the last foot moved on by its last step
            u, v = 2.0 * fl[0] - self._foot_prev[0], 2.0 * fl[1] - self._foot_prev[1]
        self._foot_prev = (fl[0], fl[1])
        far = self.far
        f = nu = nv = 0.0
        nw = 1.0
        for _ in range(self.max_iter):
            u = min(hu, max(-hu, u))
            v = min(hv, max(-hv, v))
            f, fu, fv = height(u, v)
            inv = 1.0 / math.sqrt(1.0 + fu * fu + fv * fv)
            nu, nv, nw = -fu * inv, -fv * inv, inv
            d = (cu - u) * nu + (cv - v) * nv + (cw - f) * nw
            un, vn = cu - d * nu, cv - d * nv
            if abs(un - u) + abs(vn - v) < self.tol or d > far:
                break  # converged (the plane at (u, v): off by κ tol²/2), or far above
            u, v = un, vn
        t = self.half_thickness
        b = self.body_id
        model.body_pos[b] = (u - t * nu, v - t * nv, f - t * nw)
        # the rotation taking +z to n: q = (1 + n_z, z × n) normalised = (1 + nw, -nv, nu, 0)
        qn = 1.0 / math.sqrt(2.0 * (1.0 + nw))
        model.body_quat[b] = ((1.0 + nw) * qn, -nv * qn, nu * qn, 0.0)
        self.foot_local = [u, v, f]
        self.normal_world = (
            r[0] * nu + r[1] * nv + r[2] * nw,
            r[3] * nu + r[4] * nv + r[5] * nw,
            r[6] * nu + r[7] * nv + r[8] * nw,
        )

    def step(self, model: mujoco.MjModel, data: mujoco.MjData, nstep: int = 1) -> None:
        """``nstep`` physics steps, the proxy updated before each."""
        for _ in range(nstep):
            self.update(model, data)
            mujoco.mj_step(model, data)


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
    proxy = ""
    proxy_t = 0.0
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
    contact_geom = geom
    if plan is not None and mount.hfield_contact == "proxy":
        geom.contype = 0  # drawn only: the tool touches the proxy
        geom.conaffinity = 0
        proxy = f"{name}_contact"
        proxy_t = min(t, 0.25 * tool_radius)
        half = 2.0 * tool_radius  # wider than any contact patch of the sphere
        pbody = body.add_body(
            name=proxy, pos=[0.0, 0.0, float(geo.local_height_at(0.0, 0.0)[0]) - proxy_t]
        )
        contact_geom = pbody.add_geom(
            name=proxy, type=mujoco.mjtGeom.mjGEOM_BOX, size=[half, half, proxy_t], group=3
        )
    hard = plan is None or mount.hfield_contact == "proxy"
    direct = mount.replace(
        contact_impedance=mount.hfield_contact_impedance, contact_timeconst=HFIELD_TIMECONST
    )
    style_surface_geom(
        contact_geom,
        mount if hard else direct,
        friction=surface.friction,
        soft_touch=hard,
    )
    if contact_geom is not geom:
        geom.rgba = list(contact_geom.rgba)
        contact_geom.rgba = [0.9, 0.3, 0.2, 0.0]
    mount_rec = StiffnessMount(
        body_name=name,
        joint_name=f"{name}_slide",
        geom_names=(proxy or geom_name,),
        axis_world=geo.mount_axis_world,
        mass=mount.mass,
        damping_ratio=mount.damping_ratio,
        k_e=k,
    )
    return SurfaceMount(surface=geo, mount=mount_rec, hfield=plan, hfield_name=hname,
                        proxy_name=proxy, proxy_half_thickness=proxy_t)  # fmt: skip
