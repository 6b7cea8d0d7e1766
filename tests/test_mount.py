"""The surface's spring mount (avic.envs.arm.mount) by hand: the damping 2 ζ sqrt(k m), the
spring-step bound ω_n·dt <= 1 and its suggested k_e, the stiffness range, the contact
parameters a surface geom gets (solref, solimp, friction, condim, priority) and the sprung
body as MuJoCo compiles it (inertia, spring, damper, gravity compensation, exclusion)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from avic.core.errors import ConfigError
from avic.envs.arm.mount import (
    MountConfig,
    add_spring_body,
    check_k_e,
    check_spring_step,
    mount_damping,
    style_surface_geom,
)


def test_damping_is_two_zeta_sqrt_k_m() -> None:
    assert mount_damping(1e4, 2.0, 0.7) == pytest.approx(2 * 0.7 * math.sqrt(2e4), rel=1e-15)
    assert mount_damping(1e4, 2.0, 0.0) == 0.0


def test_spring_step_bound_and_its_message() -> None:
    """ω_n dt = sqrt(k/m) dt <= 1: at m = 0.25 kg and dt = 1 ms the largest k_e is
    (1/dt)² m = 250 000 N/m, which passes; above it the message says by how much."""
    check_spring_step(250000.0, 0.25, 0.001)
    with pytest.raises(ConfigError) as e:
        check_spring_step(260100.0, 0.25, 0.001, field="stiffness.values[1]")
    assert e.value.field == "stiffness.values[1]"
    assert str(e.value) == (
        "stiffness.values[1]: k_e = 260100 N/m on a 0.25 kg surface body gives ω_n·dt = 1.02 > "
        "1 at timestep 0.001 s; use k_e <= 250000 N/m, a heavier mount.mass or a smaller "
        "timestep"
    )
    check_spring_step(1e6, 1.0, 0.001)  # sqrt(1e6) * 1e-3 = 1: the bound itself
    with pytest.raises(ConfigError):
        check_spring_step(1e6, 0.99, 0.001)


@pytest.mark.parametrize("k", [1.0, 1e7, 10000, 5e3])
def test_stiffness_range_accepts_its_ends(k: float) -> None:
    got = check_k_e(k)
    assert got == float(k)
    assert type(got) is float


@pytest.mark.parametrize(
    ("k", "words"),
    [(0.999, "0.999 is out of range; allowed [1, 1e+07] N/m"),
     (1.0000001e7, "10000001.0 is out of range; allowed [1, 1e+07] N/m"),
     (math.nan, "nan is out of range; allowed [1, 1e+07] N/m"),
     (True, "expected a number, got True"), ("1e4", "expected a number, got '1e4'")],
)  # fmt: skip
def test_stiffness_refusals_name_the_field(k: object, words: str) -> None:
    with pytest.raises(ConfigError) as e:
        check_k_e(k, field="stiffness.values[0]")  # type: ignore[arg-type]
    assert e.value.field == "stiffness.values[0]"
    assert str(e.value) == f"stiffness.values[0]: {words}"


def test_solimp_hard_or_with_a_soft_first_touch() -> None:
    m = MountConfig()
    assert m.solref == (0.008, 1.0)
    assert m.solimp == (0.998, 0.998, 0.001, 0.5, 2.0)
    assert m.solimp_for(0.0) == m.solimp  # frictionless: constant impedance
    ramp = (0.1, 0.998, 5e-5, 0.5, 2.0)
    assert m.solimp_for(0.3) == ramp  # friction: from 0.1 at first touch over 50 µm
    assert m.solimp_for(0.0, soft_touch=True) == ramp
    hard = MountConfig(touch_impedance=0.999, contact_impedance=0.99)
    assert hard.solimp_for(0.3) == (0.99, 0.99, 5e-5, 0.5, 2.0)  # the touch never above d


@pytest.mark.parametrize(("mu", "condim"), [(0.0, 1), (0.3, 3)])
def test_a_surface_geom_gets_the_mounts_contact(mu: float, condim: int) -> None:
    spec = mujoco.MjSpec()
    g = spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.1, 0.1, 0.01])
    m = MountConfig()
    style_surface_geom(g, m, friction=mu)
    model = spec.compile()
    assert model.geom_priority[0] == 1
    assert model.geom_condim[0] == condim
    np.testing.assert_allclose(model.geom_friction[0], [mu, 0.005, 0.0001])
    np.testing.assert_allclose(model.geom_solref[0], [0.008, 1.0])
    np.testing.assert_allclose(model.geom_solimp[0], m.solimp_for(mu))


def test_the_sprung_body_as_compiled() -> None:
    """A 0.5 kg box body of half-sizes (0.1, 0.2, 0.03): inertia m (b² + c²)/3 etc., a slide
    spring k_e along the axis with rest 0 and damping 2 ζ sqrt(k m), gravity compensated,
    its contacts with the world body excluded."""
    spec = mujoco.MjSpec()
    spec.option.timestep = 0.001
    mount = MountConfig(mass=0.5, damping_ratio=0.8)
    add_spring_body(spec, name="surf", pos=(0.1, 0.0, 0.2), quat=(1.0, 0.0, 0.0, 0.0),
                    axis_local=(0.0, 0.0, 1.0), k_e=12000.0, mount=mount,
                    inertia_box=(0.1, 0.2, 0.03))  # fmt: skip
    model = spec.compile()
    b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "surf")
    j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "surf_slide")
    m, (a, bb, c) = 0.5, (0.1, 0.2, 0.03)
    want = sorted([m * (bb * bb + c * c) / 3, m * (a * a + c * c) / 3, m * (a * a + bb * bb) / 3])
    np.testing.assert_allclose(sorted(model.body_inertia[b]), want, rtol=1e-12)
    assert model.body_mass[b] == 0.5
    assert model.body_gravcomp[b] == 1.0
    assert model.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE
    assert model.jnt_stiffness[j] == 12000.0
    assert model.qpos_spring[model.jnt_qposadr[j]] == 0.0
    assert model.dof_damping[model.jnt_dofadr[j]] == pytest.approx(2 * 0.8 * math.sqrt(6000.0))
    assert model.nexclude == 1
    assert int(model.exclude_signature[0]) == (0 << 16) + b  # (world, surf)


def test_the_contact_time_constant_may_be_two_steps_and_not_less() -> None:
    for tc, ok in ((0.002, True), (0.0019, False)):
        spec = mujoco.MjSpec()
        spec.option.timestep = 0.001
        args = {"name": "s", "pos": (0.0, 0.0, 0.0), "quat": (1.0, 0.0, 0.0, 0.0),
                "axis_local": (0.0, 0.0, 1.0), "k_e": 1e4, "inertia_box": (0.1, 0.1, 0.01)}  # fmt: skip
        if ok:
            add_spring_body(spec, mount=MountConfig(contact_timeconst=tc), **args)
            continue
        with pytest.raises(ConfigError) as e:
            add_spring_body(spec, mount=MountConfig(contact_timeconst=tc), **args)
        assert e.value.field == "mount.contact_timeconst"
        assert str(e.value) == ("mount.contact_timeconst: 0.0019 s is below 2 x timestep "
                                "(0.001 s); MuJoCo would silently clamp it")  # fmt: skip
