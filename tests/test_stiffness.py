"""Environment stiffness in N/m: the sprung surface mount and ground-truth contact forces.

A sphere "tool" on a slide joint along the surface's mount axis is pushed with a known
force; at steady state the tool displacement gives k = ΔF/Δx, which must match k_e.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from avic.core.errors import ConfigError
from avic.envs.arm.contact import contact_normal_force, contact_reading, tool_in_contact
from avic.envs.arm.mount import (
    MountConfig,
    contact_compliance,
    get_stiffness,
    mount_damping,
    set_stiffness,
    surface_displacement,
)
from avic.envs.arm.surface_mount import add_to_spec
from avic.geometry.surfaces import (
    PlaneSurface,
    SinusoidSurface,
    SlopeSurface,
    SurfaceConfig,
)

R_TOOL = 0.02
M_TOOL = 2.0
FORCES = (10.0, 20.0, 40.0)


def press_scene(
    cfg: SurfaceConfig, k_e: float, *, point_u: float = 0.0, mount: MountConfig | None = None
):
    """Surface at the origin and a tool on a slide joint along the mount axis, touching the
    surface at local (point_u, 0). Returns model, data, surface mount, handle, tool geom."""
    spec = mujoco.MjSpec()
    spec.option.timestep = 0.001
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    sm = add_to_spec(spec, cfg, center_xy=(0.0, 0.0), k_e=k_e, tool_radius=R_TOOL, mount=mount)
    geo = sm.surface
    axis = np.asarray(geo.mount_axis_world)
    x = math.cos(geo.yaw) * point_u
    y = math.sin(geo.yaw) * point_u
    n = geo.normal(x, y)
    p_contact = np.array([x, y, float(geo.height(x, y))])
    tool = spec.worldbody.add_body(
        name="tool",
        pos=list(p_contact + R_TOOL * n),
        mass=M_TOOL,
        inertia=[1e-3, 1e-3, 1e-3],
        explicitinertial=True,
        gravcomp=1.0,
    )
    j = tool.add_joint(name="tool_slide", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=list(axis))
    j.damping = [2.0 * math.sqrt(k_e * M_TOOL), 0.0, 0.0]  # about critical with the spring
    tool.add_geom(name="tool_geom", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[R_TOOL, 0, 0])
    act = spec.add_actuator(name="push", target="tool_slide", trntype=mujoco.mjtTrn.mjTRN_JOINT)
    act.gainprm[0] = 1.0
    model = spec.compile()
    data = mujoco.MjData(model)
    handle = sm.bind(model)
    tool_geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "tool_geom")
    return model, data, sm, handle, tool_geom


def settle(model: mujoco.MjModel, data: mujoco.MjData, force: float, seconds: float = 0.8) -> None:
    """Push the tool into the surface with ``force`` [N] and step ``seconds``."""
    data.ctrl[0] = -force
    for _ in range(round(seconds / model.opt.timestep)):
        mujoco.mj_step(model, data)


def measure_stiffness(model, data, handle) -> tuple[float, float]:
    """(k from the tool displacement, k from the spring deflection) [N/m]."""
    q_tool = model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "tool_slide")]
    xs, ys = [], []
    for f in FORCES:
        settle(model, data, f)
        assert abs(data.qvel).max() < 1e-6, "not at steady state"
        xs.append(data.qpos[q_tool])
        ys.append(surface_displacement(data, handle))
    k_tool = -np.polyfit(xs, FORCES, 1)[0]
    k_spring = -np.polyfit(ys, FORCES, 1)[0]
    return float(k_tool), float(k_spring)


SURFACES = {
    "plane": (PlaneSurface(z0=0.1), 0.0),
    "slope": (SlopeSurface(z0=0.1, angle=15.0, direction=30.0), 0.05),
    # crest of the wave (u = λ/4): local normal = mount axis
    "hfield": (SinusoidSurface(z0=0.1, amplitude=0.005, wavelength=0.1), 0.025),
}


@pytest.mark.parametrize("k_e", [5000.0, 10000.0, 18000.0])
@pytest.mark.parametrize("name", list(SURFACES))
def test_static_stiffness_within_5_percent(name: str, k_e: float) -> None:
    cfg, u = SURFACES[name]
    model, data, _, handle, _ = press_scene(cfg, k_e, point_u=u)
    k_tool, k_spring = measure_stiffness(model, data, handle)
    assert k_tool == pytest.approx(k_e, rel=0.05)
    assert k_spring == pytest.approx(k_e, rel=1e-3)
    residual = 1.0 / k_tool - 1.0 / k_spring  # contact compliance in series [m/N]
    assert 0.0 <= residual < 0.03 / 18000.0  # < 3 % of 1/k_e up to 18 000 N/m
    print(f"{name} k_e={k_e:.0f}: k_tool={k_tool:.1f} N/m, residual={residual:.2e} m/N")


@pytest.mark.parametrize("k_e", [10000.0, 50000.0])
def test_residual_contact_compliance_elliptic_cone(k_e: float) -> None:
    """With an elliptic cone the contact compliance is the largest; it matches the
    closed form of ``contact_compliance`` and keeps k within 5 % even at 50 000 N/m."""
    # the closed form is for a constant impedance: touch_impedance = contact_impedance turns
    # the default soft first touch off (it adds about 3.3e-7 m/N, docs/surfaces-and-sensor.md)
    hard = MountConfig(touch_impedance=MountConfig().contact_impedance)
    model, data, _, handle, tool = press_scene(PlaneSurface(friction=0.0), k_e, mount=hard)
    model.opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    k_tool, k_spring = measure_stiffness(model, data, handle)
    assert k_tool == pytest.approx(k_e, rel=0.05)
    residual = 1.0 / k_tool - 1.0 / k_spring
    tool_body = model.geom_bodyid[tool]
    assert residual == pytest.approx(contact_compliance(model, handle, tool_body), rel=0.05)
    print(f"elliptic k_e={k_e:.0f}: k_tool={k_tool:.1f} N/m, residual={residual:.3e} m/N")


def test_stiffness_change_mid_run() -> None:
    model, data, sm, handle, tool = press_scene(PlaneSurface(), 10000.0)
    settle(model, data, 20.0)
    y1 = surface_displacement(data, handle)
    assert -y1 == pytest.approx(20.0 / 10000.0, rel=1e-3)
    set_stiffness(model, handle, 18000.0)
    assert get_stiffness(model, handle) == 18000.0
    assert model.dof_damping[handle.dof_adr] == pytest.approx(
        mount_damping(18000.0, sm.mount.mass, sm.mount.damping_ratio)
    )
    settle(model, data, 20.0)
    y2 = surface_displacement(data, handle)
    assert -y2 == pytest.approx(20.0 / 18000.0, rel=1e-3)
    assert contact_normal_force(model, data, tool, handle.geom_ids) == pytest.approx(20.0, rel=1e-3)


def test_surface_rests_at_nominal_height_without_tool() -> None:
    spec = mujoco.MjSpec()
    spec.option.timestep = 0.001
    sm = add_to_spec(spec, PlaneSurface(z0=0.3), center_xy=(0.5, 0), k_e=5000.0, tool_radius=0.02)
    model = spec.compile()
    data = mujoco.MjData(model)
    h = sm.bind(model)
    for _ in range(500):
        mujoco.mj_step(model, data)
    assert abs(surface_displacement(data, h)) < 1e-12
    top = data.geom_xpos[h.geom_ids[0]][2] + model.geom_size[h.geom_ids[0]][2]
    assert top == pytest.approx(0.3, abs=1e-12)


def test_contact_force_ground_truth_and_flag() -> None:
    model, data, _, handle, tool = press_scene(PlaneSurface(), 10000.0)
    mujoco.mj_forward(model, data)
    assert not tool_in_contact(model, data, tool, handle.geom_ids)
    settle(model, data, 30.0)
    r = contact_reading(model, data, tool, handle.geom_ids)
    assert r.in_contact
    assert r.n_contacts == 1
    assert r.normal_force == pytest.approx(30.0, rel=1e-4)
    # the tool pushes the surface down: force on the surface along -z
    np.testing.assert_allclose(r.force_world, [0.0, 0.0, -30.0], atol=30.0 * 1e-4)
    n = np.array([0.0, 0.0, 2.0])  # any length
    f_n = contact_normal_force(model, data, tool, list(handle.geom_ids), n)
    assert f_n == pytest.approx(30.0, rel=1e-4)


def test_contact_force_on_height_field_sums_contacts() -> None:
    cfg = SinusoidSurface(amplitude=0.005, wavelength=0.1)
    model, data, _, handle, tool = press_scene(cfg, 10000.0, point_u=0.025)
    settle(model, data, 25.0)
    r = contact_reading(model, data, tool, handle.geom_ids)
    assert r.in_contact
    assert 1 <= r.n_contacts < mujoco.mjMAXCONPAIR
    assert r.normal_force == pytest.approx(25.0, rel=1e-3)


def test_bad_stiffness_values_are_config_errors() -> None:
    model, _, _, handle, _ = press_scene(PlaneSurface(), 10000.0)
    for bad in (0.0, -5.0, math.nan, math.inf):
        with pytest.raises(ConfigError) as e:
            set_stiffness(model, handle, bad)
        assert e.value.field == "k_e"
    # a spring too stiff for the body mass and time step
    with pytest.raises(ConfigError, match="ω_n·dt"):
        set_stiffness(model, handle, 5e6)


def test_contact_timeconst_below_two_steps_is_refused() -> None:
    spec = mujoco.MjSpec()
    spec.option.timestep = 0.002
    with pytest.raises(ConfigError) as e:
        add_to_spec(spec, PlaneSurface(), center_xy=(0, 0), k_e=1e4, tool_radius=0.02,
                    mount=MountConfig(contact_timeconst=0.003))  # fmt: skip
    assert e.value.field == "mount.contact_timeconst"
