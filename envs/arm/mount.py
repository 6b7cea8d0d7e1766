"""The spring mount of a surface: environment stiffness in N/m.

MuJoCo's contact ``solref`` stiffness is a mass-normalised reference acceleration, not a
spring constant, so a scenario's k_e [N/m] cannot be put into the contact itself. Instead
the surface body hangs on a **slide joint along the surface's mean normal** with a linear
joint spring of stiffness k_e [N/m] (rest position = the nominal surface), and the
tool-surface contact is made *hard* (small time constant, impedance close to 1), so that
the contact's own compliance, in series with the spring, is much smaller than 1/k_e::

    tool --[hard contact, c_c ≈ 1e-7 m/N]-- surface body (m_s) --[k_e, b]-- world

* Mass ``m_s`` (default 0.25 kg): sets the free surface mode ω_n = sqrt(k_e/m_s) =
  141..447 rad/s (22..71 Hz) for k_e = 5 000..50 000 N/m, well above a force loop's
  bandwidth (a few Hz) and with ω_n·dt ≤ 0.45 at dt = 1 ms (the joint spring is
  integrated explicitly; ω_n·dt > 1 is refused). A lighter body would raise the residual
  contact compliance, which scales with 1/m_s, and make the spring stiff for the step.
* Damping ``b = 2 ζ sqrt(k_e m_s)`` with ζ = 1 (critical): 71/100/134/224 N·s/m at
  k_e = 5 000/10 000/18 000/50 000 N/m. It acts on the *deflection rate* only (the shape
  moves with the body), adding ``2ζ/ω_n · dF/dt`` to the contact force.
* Gravity on the surface body is cancelled with ``gravcomp = 1``, so its rest position is
  the nominal surface.
* Contact: ``solref = (0.008 s, 1)``, ``solimp = (0.1, 0.998, 5e-5)`` (the soft first
  touch below) on the surface geoms with ``priority = 1``, so these values win over the
  tool's own contact parameters. Measured static compliance 2.1e-7 m/N with a 2 kg test
  tool (0.2 % of 1/k_e at 10 000 N/m, 0.6 % at 30 000); with a constant impedance it is
  ``(1 - d) d τ² w`` (:func:`contact_compliance`, w = the two bodies' ``invweight0``).
  Why τ = 8 physics steps (it was 3): a step of the normal load while sliding with
  friction (a stiffness switch of Eq. 34 at 15 cm/s) made the force ring with a period of
  3 steps at τ = 3 ms (5 N departures from the 20 ms median; 15 N at τ = 2 ms); at 8 ms
  the step response is the smooth one of an explicitly applied Coulomb force.
  d = 0.999 with a constant impedance oscillates at 50 000 N/m (0.998 does not).
* **Soft first touch on every surface** (boxes and the height-field proxy, with or
  without friction): the impedance *ramps* from ``touch_impedance`` (0.1) at first touch
  to ``contact_impedance`` at ``touch_width`` (50 µm) of penetration. Without it a
  frictionless box lost contact for one step 5 ms after each stiffness switch: a hard
  contact carries 20 N on 1.4 µm of penetration, the tool retracting after the force step
  opened that within a step, the unloaded surface body (0.25 kg under 28 N of spring)
  jumped 82 µm and hit the tool at 30 N.
* **Friction** (``surface.friction`` = μ, Coulomb): μ = 0 gives ``condim = 1``
  (frictionless). μ > 0 gives ``condim = 3`` in MuJoCo's elliptic cone. Why the soft
  first touch matters most here: the friction rows of
  a soft contact are a velocity damper, and in the sliding zone they push the tool *up*
  by about ``μ b v / k_ref = 2 d τ μ v`` (0.48 mm at μ = 0.3, 10 cm/s, τ = 8 ms) while a hard contact
  penetrates only ``R f / k_ref`` (about 1.3 µm at 20 N): the equilibrium lies above the
  surface and a dragged tool chatters (measured 10-47 % of steps out of contact). The soft
  first touch makes R large over the first tens of µm, so the sliding equilibrium exists
  13-38 µm inside the surface while deeper contact stays hard (3.3e-7 m/N). Measured figures
  and the alternatives tried: docs/surfaces-and-sensor.md, "Friction".

:func:`set_stiffness` changes k_e (and the damping) of a compiled model at run time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import mujoco
import numpy as np
from avic.core.config import Config, param
from avic.core.errors import ConfigError
from numpy.typing import NDArray

Vec3 = NDArray[np.float64]

K_E_RANGE: tuple[float, float] = (1.0, 1e7)
"""Accepted environment stiffness [N/m]."""

MAX_OMEGA_DT: float = 1.0
"""Largest accepted ω_n·timestep of the surface spring (explicitly integrated)."""


@dataclass(frozen=True, kw_only=True)
class MountConfig(Config):
    """How a surface is mounted in MuJoCo: spring body and hard contact parameters."""

    mass: float = param(0.25, lo=0.01, hi=100.0, unit="kg", doc="mass of the sprung surface body")
    damping_ratio: float = param(
        1.0, lo=0.0, hi=10.0, doc="damping of the surface spring relative to critical"
    )
    contact_timeconst: float = param(
        0.008,
        lo=1e-4,
        hi=0.1,
        unit="s",
        doc="solref[0] of the tool-surface contact (8 physics steps: a load step with friction "
        "rang at 3 ms; docs/surfaces-and-sensor.md)",
    )
    contact_impedance: float = param(
        0.998, lo=0.5, hi=0.9999, doc="solimp dmin = dmax of the tool-surface contact"
    )
    hfield_contact_impedance: float = param(
        0.9,
        lo=0.5,
        hi=0.9999,
        doc="the same on height fields touched directly (hfield_contact = hfield): 0.9 "
        "removes the single-step contact drops where the tool rolls over a grid vertex, at "
        "1.35e-6 m/N of compliance (2.4 % of 1/k_e at 18 000 N/m)",
    )
    touch_impedance: float = param(
        0.1,
        lo=0.01,
        hi=0.9999,
        doc="solimp d at first touch, rising to contact_impedance over touch_width (a soft first "
        "touch keeps a dragged frictional tool in contact and a retracting tool on a "
        "frictionless one; docs/surfaces-and-sensor.md, Friction); = contact_impedance: a hard "
        "contact",
    )
    touch_width: float = param(
        5e-5,
        lo=1e-6,
        hi=0.01,
        unit="m",
        doc="penetration over which the impedance rises from touch_impedance to contact_impedance",
    )
    thickness: float = param(
        0.02, lo=0.001, hi=1.0, unit="m", doc="box thickness / height-field base depth"
    )
    hfield_contact: Literal["proxy", "hfield"] = param(
        "proxy",
        choices=("proxy", "hfield"),
        doc="height-field kinds: the tool touches a tangent-plane proxy of the analytic "
        "surface, moved under the tool every step (proxy; the height field is then only "
        "drawn), or the height field itself (hfield; single-step force artefacts where the "
        "sphere crosses grid edges)",
    )

    @property
    def solref(self) -> tuple[float, float]:
        """MuJoCo ``solref`` of the surface geoms (time constant [s], damping ratio)."""
        return (self.contact_timeconst, 1.0)

    @property
    def solimp(self) -> tuple[float, float, float, float, float]:
        """MuJoCo ``solimp`` of a frictionless surface geom (constant impedance)."""
        d = self.contact_impedance
        return (d, d, 0.001, 0.5, 2.0)

    def solimp_for(
        self, friction: float, soft_touch: bool = False
    ) -> tuple[float, float, float, float, float]:
        """MuJoCo ``solimp`` for a surface of Coulomb coefficient ``friction``: constant
        (:attr:`solimp`) when frictionless (unless ``soft_touch``), else the soft-first-touch
        ramp from ``touch_impedance`` to ``contact_impedance`` over ``touch_width`` [m]."""
        if friction <= 0.0 and not soft_touch:
            return self.solimp
        d = self.contact_impedance
        return (min(self.touch_impedance, d), d, self.touch_width, 0.5, 2.0)


def check_k_e(k_e: float, *, field: str = "k_e") -> float:
    """Validate an environment stiffness [N/m] and return it as a float."""
    if isinstance(k_e, bool) or not isinstance(k_e, (int, float)):
        raise ConfigError(f"expected a number, got {k_e!r}", field=field)
    k = float(k_e)
    lo, hi = K_E_RANGE
    if not (lo <= k <= hi):  # also rejects NaN
        raise ConfigError(f"{k_e!r} is out of range; allowed [{lo:g}, {hi:g}] N/m", field=field)
    return k


def mount_damping(k_e: float, mass: float, damping_ratio: float) -> float:
    """Joint damping ``b = 2 ζ sqrt(k_e m)`` [N·s/m] of the surface spring."""
    return 2.0 * damping_ratio * math.sqrt(k_e * mass)


def check_spring_step(k_e: float, mass: float, timestep: float, *, field: str = "k_e") -> None:
    """Refuse a surface spring too stiff for the time step (ω_n·dt > ``MAX_OMEGA_DT``)."""
    w_dt = math.sqrt(k_e / mass) * timestep
    if w_dt > MAX_OMEGA_DT:
        k_max = (MAX_OMEGA_DT / timestep) ** 2 * mass
        raise ConfigError(
            f"k_e = {k_e:g} N/m on a {mass:g} kg surface body gives ω_n·dt = {w_dt:.2f} "
            f"> {MAX_OMEGA_DT:g} at timestep {timestep:g} s; use k_e <= {k_max:.0f} N/m, "
            "a heavier mount.mass or a smaller timestep",
            field=field,
        )


@dataclass(frozen=True)
class StiffnessMount:
    """Names and constants of a sprung surface in an ``MjSpec`` (before compilation).

    Attributes:
        body_name, joint_name: the surface body and its slide joint.
        geom_names: the surface's collision geoms.
        axis_world: unit joint axis in the world frame (the surface's mean normal).
        mass: surface body mass [kg]; damping_ratio: ζ of the spring.
        k_e: stiffness the spec was built with [N/m].
    """

    body_name: str
    joint_name: str
    geom_names: tuple[str, ...]
    axis_world: tuple[float, float, float]
    mass: float
    damping_ratio: float
    k_e: float

    def bind(self, model: mujoco.MjModel) -> MountHandle:
        """Resolve the names in a compiled model."""
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, self.joint_name)
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, self.body_name)
        if jid < 0 or bid < 0:
            raise KeyError(f"surface {self.body_name!r}/{self.joint_name!r} not in the model")
        gids = tuple(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in self.geom_names)
        if min(gids) < 0:
            raise KeyError(f"surface geoms {self.geom_names!r} not all in the model")
        return MountHandle(
            body_id=bid,
            joint_id=jid,
            dof_adr=int(model.jnt_dofadr[jid]),
            qpos_adr=int(model.jnt_qposadr[jid]),
            geom_ids=gids,
            axis_world=np.asarray(self.axis_world, dtype=float),
            mass=self.mass,
            damping_ratio=self.damping_ratio,
        )


@dataclass(frozen=True, eq=False)
class MountHandle:
    """Ids of a sprung surface in a compiled model (from :meth:`StiffnessMount.bind`)."""

    body_id: int
    joint_id: int
    dof_adr: int
    qpos_adr: int
    geom_ids: tuple[int, ...]
    axis_world: Vec3
    mass: float
    damping_ratio: float


def add_spring_body(
    spec: mujoco.MjSpec,
    *,
    name: str,
    pos: tuple[float, float, float],
    quat: tuple[float, float, float, float],
    axis_local: tuple[float, float, float],
    k_e: float,
    mount: MountConfig,
    inertia_box: tuple[float, float, float],
) -> mujoco.MjsBody:
    """Add the sprung surface body ``name`` with slide joint ``name + '_slide'`` to the world.

    The joint spring has stiffness ``k_e`` [N/m] and rest position 0 (the body at ``pos``);
    the body's weight is compensated; contacts between the world body's own geoms (floor,
    table) and the surface body are excluded so that nothing but the tool loads the spring.
    ``inertia_box`` gives half-sizes [m] used for a nominal rotational inertia (unused by
    the slide joint, but MuJoCo wants a positive one).
    """
    k = check_k_e(k_e)
    check_spring_step(k, mount.mass, spec.option.timestep)
    if mount.contact_timeconst < 2.0 * spec.option.timestep:
        raise ConfigError(
            f"{mount.contact_timeconst:g} s is below 2 x timestep ({spec.option.timestep:g} s); "
            "MuJoCo would silently clamp it",
            field="mount.contact_timeconst",
        )
    a, b, c = inertia_box
    m = mount.mass
    body = spec.worldbody.add_body(
        name=name,
        pos=list(pos),
        quat=list(quat),
        mass=m,
        inertia=[m * (b * b + c * c) / 3.0, m * (a * a + c * c) / 3.0, m * (a * a + b * b) / 3.0],
        explicitinertial=True,
        gravcomp=1.0,
    )
    joint = body.add_joint(
        name=f"{name}_slide", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=list(axis_local)
    )
    joint.stiffness = [k, 0.0, 0.0]
    joint.damping = [mount_damping(k, m, mount.damping_ratio), 0.0, 0.0]
    joint.springref = 0.0
    spec.add_exclude(name=f"{name}_world_exclude", bodyname1="world", bodyname2=name)
    return body


def style_surface_geom(
    geom: mujoco.MjsGeom, mount: MountConfig, friction: float = 0.0, soft_touch: bool = False
) -> None:
    """Give a surface geom the hard-contact parameters and contact priority.

    ``friction`` is the Coulomb coefficient μ of the tool on this surface: 0 gives a
    frictionless contact (``condim = 1``); μ > 0 gives ``condim = 3`` (sliding friction in
    MuJoCo's elliptic cone) with the soft-first-touch impedance of
    :meth:`MountConfig.solimp_for` (also frictionless with ``soft_touch``: the height fields'
    tangent-plane proxy). The surface geom's ``priority = 1`` makes its values the
    contact's (the tool's own friction and solver parameters are not used).
    """
    mu = float(friction)
    geom.priority = 1
    geom.solref = list(mount.solref)
    geom.solimp = list(mount.solimp_for(mu, soft_touch))
    geom.friction = [mu, 0.005, 0.0001]
    geom.condim = 3 if mu > 0.0 else 1
    geom.rgba = [0.55, 0.62, 0.70, 1.0]


# ----------------------------------------------------------------------------------------
# run time


def set_stiffness(model: mujoco.MjModel, handle: MountHandle, k_e: float) -> None:
    """Change the environment stiffness of a compiled model [N/m], effective next step.

    Sets ``jnt_stiffness`` to ``k_e`` and ``dof_damping`` to ``2 ζ sqrt(k_e m_s)``. The
    rest position is unchanged, so at a constant force the surface settles at ``F/k_e``.
    """
    k = check_k_e(k_e)
    check_spring_step(k, handle.mass, float(model.opt.timestep))
    model.jnt_stiffness[handle.joint_id] = k
    model.dof_damping[handle.dof_adr] = mount_damping(k, handle.mass, handle.damping_ratio)


def contact_compliance(model: mujoco.MjModel, handle: MountHandle, tool_body_id: int) -> float:
    """Static compliance of one tool-surface contact [m/N], in series with 1/k_e.

    MuJoCo's soft contact settles where ``R f = k_ref r``, with regulariser
    ``R = (1 - d)/d · w``, ``w`` the sum of the two bodies' translational ``invweight0``
    [1/kg] and ``k_ref = 1/(d² τ²)`` (solref time constant τ, damping ratio 1), so
    ``r / f = (1 - d) d τ² w``. Exact for ``condim = 1`` and elliptic cones (measured
    6.8e-8 .. 1.9e-7 m/N for a 2 kg test tool on the default mount, depending on
    MuJoCo's ``invweight0``); pyramidal cones with friction μ < 1 are stiffer (about
    20x at μ = 0.3). Several height-field contacts share the load and are stiffer still.
    """
    g = handle.geom_ids[0]
    tau = float(model.geom_solref[g, 0])
    d = float(model.geom_solimp[g, 1])
    tau = max(tau, 2.0 * float(model.opt.timestep))  # MuJoCo's refsafe clamp
    w = float(model.body_invweight0[handle.body_id, 0] + model.body_invweight0[tool_body_id, 0])
    return (1.0 - d) * d * tau * tau * w


def get_stiffness(model: mujoco.MjModel, handle: MountHandle) -> float:
    """Current environment stiffness [N/m]."""
    return float(model.jnt_stiffness[handle.joint_id])


def surface_displacement(data: mujoco.MjData, handle: MountHandle) -> float:
    """Deflection of the surface along its outward mount axis [m] (negative: pushed in)."""
    return float(data.qpos[handle.qpos_adr])
