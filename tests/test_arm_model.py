"""The MuJoCo model of the Panda with F/T sensor and spherical tool (robot_assets)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from avic import robot_assets as ra
from avic.core.errors import ConfigError
from avic.robot_assets import names as N

GRAVITY = 9.81


@pytest.fixture(scope="module")
def scene() -> tuple[mujoco.MjModel, mujoco.MjData]:
    return ra.compile_scene()


def test_urdf_is_found_and_stripped_of_the_hand() -> None:
    path = ra.panda_urdf_path()
    assert path.is_file()
    assert path.is_absolute()
    assert (ra.panda_mesh_dir() / "link7.stl").is_file()
    text = ra.arm_urdf_text()
    assert "panda_link8" in text
    for gone in ("panda_hand", "finger", "<visual", ".dae"):
        assert gone not in text


def test_scene_holds_home_for_two_seconds_without_warnings(
    scene: tuple[mujoco.MjModel, mujoco.MjData],
) -> None:
    model, _ = scene
    data = mujoco.MjData(model)
    ra.reset_home(model, data)
    sid = model.site(ra.SITE_TOOL).id
    p0 = data.site_xpos[sid].copy()
    assert data.ncon == 0  # no self-contact in the home posture
    max_dev = 0.0
    for _ in range(round(2.0 / model.opt.timestep)):
        mujoco.mj_step(model, data)
        max_dev = max(max_dev, float(np.linalg.norm(data.site_xpos[sid] - p0)))
    assert all(data.warning[i].number == 0 for i in range(len(data.warning)))
    assert ra.warning_counts(data) == {}
    ra.check_warnings(data)
    assert max_dev < 1e-3
    print(f"\nhome hold: max tool deviation over 2 s = {max_dev:.3g} m")


def test_tool_points_down_at_home(scene: tuple[mujoco.MjModel, mujoco.MjData]) -> None:
    model, data = scene
    ra.reset_home(model, data)
    R = data.site(ra.SITE_TOOL).xmat.reshape(3, 3)
    np.testing.assert_allclose(R[:, 2], [0.0, 0.0, -1.0], atol=1e-3)
    geo = ra.tool_geometry(ra.ArmConfig())
    p_flange = data.site(ra.SITE_FLANGE).xpos
    p_tip = data.site(ra.SITE_TOOL).xpos
    assert np.linalg.norm(p_tip - p_flange) == pytest.approx(geo.p_flange_tip[2], abs=1e-12)
    # the tip is the lowest point of the sphere
    p_sphere = data.geom(ra.GEOM_TOOL).xpos
    r = model.geom(ra.GEOM_TOOL).size[0]
    assert np.linalg.norm(p_tip - p_sphere) == pytest.approx(r, abs=1e-12)


def test_model_structure(scene: tuple[mujoco.MjModel, mujoco.MjData]) -> None:
    model, _ = scene
    cfg = ra.ArmConfig()
    assert (model.nq, model.nv, model.nu) == (7, 7, 7)
    for joint, act in zip(ra.JOINTS, ra.ACTUATORS, strict=True):
        a = model.actuator(act)
        assert a.trnid[0] == model.joint(joint).id
    np.testing.assert_array_equal(model.actuator_gainprm[:, 0], cfg.kp)
    np.testing.assert_array_equal(-model.actuator_biasprm[:, 1], cfg.kp)
    np.testing.assert_array_equal(-model.actuator_biasprm[:, 2], cfg.kv)
    np.testing.assert_array_equal(model.actuator_ctrlrange, model.jnt_range)
    np.testing.assert_array_equal(model.dof_armature, cfg.armature)
    np.testing.assert_array_equal(model.dof_damping, cfg.damping)
    np.testing.assert_array_equal(model.jnt_actfrcrange[:, 1], [87.0] * 4 + [12.0] * 3)
    for name in (ra.BODY_FLANGE, ra.BODY_SENSOR, ra.BODY_TOOL):
        assert model.body_gravcomp[model.body(name).id] == 1.0
    assert model.sensor(ra.SENSOR_FORCE).type[0] == mujoco.mjtSensor.mjSENS_FORCE
    assert model.sensor(ra.SENSOR_TORQUE).type[0] == mujoco.mjtSensor.mjSENS_TORQUE
    assert model.sensor(ra.SENSOR_FORCE).objid[0] == model.site(ra.SITE_FT).id
    assert model.site(ra.SITE_FT).bodyid[0] == model.body(ra.BODY_TOOL).id
    geo = ra.tool_geometry(cfg)
    assert model.body(ra.BODY_TOOL).mass[0] == pytest.approx(cfg.tool_mass, rel=1e-12)
    assert model.body(ra.BODY_SENSOR).mass[0] == pytest.approx(cfg.sensor_mass, rel=1e-12)
    np.testing.assert_allclose(model.body(ra.BODY_TOOL).ipos, geo.tool.com, atol=1e-15)
    assert model.geom(ra.GEOM_TOOL).type[0] == mujoco.mjtGeom.mjGEOM_SPHERE
    assert model.geom(ra.GEOM_TOOL).size[0] == cfg.tool_radius
    # menagerie-style geom classes
    for g in range(model.ngeom):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g)
        if name.endswith("_visual"):
            assert (model.geom_contype[g], model.geom_conaffinity[g]) == (0, 0)
            assert model.geom_group[g] == N.GROUP_VISUAL
        else:
            assert model.geom_group[g] == N.GROUP_COLLISION
            assert model.geom_contype[g] == N.CONTYPE_ARM
            assert model.geom_conaffinity[g] == N.CONAFFINITY_ARM
    key = model.key(ra.KEY_HOME)
    np.testing.assert_allclose(key.qpos, ra.HOME_Q)
    np.testing.assert_allclose(key.ctrl, ra.HOME_Q)


def test_ft_sensor_reads_tool_weight_and_pushing_force(
    scene: tuple[mujoco.MjModel, mujoco.MjData],
) -> None:
    """In the F/T site frame (z = tool axis) a push against the tool reads +F - m g."""
    model, _ = scene
    data = mujoco.MjData(model)
    ra.reset_home(model, data)
    m_tool = ra.ArmConfig().tool_mass
    f = data.sensor(ra.SENSOR_FORCE).data
    np.testing.assert_allclose(f, [0.0, 0.0, -m_tool * GRAVITY], atol=1e-3)
    sid = model.site(ra.SITE_TOOL).id
    bid = model.site_bodyid[sid]
    push = np.array([0.0, 0.0, 20.0])
    for _ in range(300):
        data.xfrc_applied[bid, :3] = push
        data.xfrc_applied[bid, 3:] = np.cross(data.site_xpos[sid] - data.xipos[bid], push)
        mujoco.mj_step(model, data)
    mujoco.mj_forward(model, data)
    f = data.sensor(ra.SENSOR_FORCE).data
    assert f[2] == pytest.approx(20.0 - m_tool * GRAVITY, abs=0.02)
    assert np.linalg.norm(f[:2]) < 0.05


def test_cartesian_stiffness_at_tool(scene: tuple[mujoco.MjModel, mujoco.MjData]) -> None:
    model, _ = scene
    data = mujoco.MjData(model)
    ra.reset_home(model, data)
    k_z = ra.measure_tool_stiffness(model, data, force=50.0)
    print(f"\nvertical Cartesian stiffness at the tool (home) = {k_z:.4g} N/m")
    assert k_z >= 5 * 18_000.0
    assert ra.warning_counts(data) == {}


def test_add_surface_callback(scene: tuple[mujoco.MjModel, mujoco.MjData]) -> None:
    model0, data0 = scene
    ra.reset_home(model0, data0)
    p_tip = data0.site(ra.SITE_TOOL).xpos.copy()
    top = p_tip[2] - 0.003

    def add_box(spec: mujoco.MjSpec) -> None:
        body = spec.worldbody.add_body(name="table", pos=[p_tip[0], p_tip[1], top - 0.02])
        body.add_geom(name="table_top", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.2, 0.2, 0.02])

    model, data = ra.compile_scene(add_surface=add_box)
    assert model.geom("table_top").id >= 0
    assert model.nq == 7
    assert data.ncon == 0
    # lower the tool by ~9 mm with the shoulder pitch: the sphere (and only it) touches
    for _ in range(300):
        data.ctrl[1] += 1e-4
        mujoco.mj_step(model, data)
    tool, table = model.geom(ra.GEOM_TOOL).id, model.geom("table_top").id
    pairs = {tuple(sorted((int(c.geom1), int(c.geom2)))) for c in data.contact[: data.ncon]}
    assert pairs == {tuple(sorted((tool, table)))}
    assert ra.warning_counts(data) == {}

    def add_slide_body(spec: mujoco.MjSpec) -> None:  # a surface on a spring mount
        body = spec.worldbody.add_body(name="mount", pos=[0.0, 0.0, -0.5])
        body.add_joint(name="mount_slide", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 0, 1])
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.1, 0.1, 0.01])

    model, data = ra.compile_scene(add_surface=add_slide_body)
    assert model.nq == 8
    assert [model.joint(i).name for i in range(7)] == list(ra.JOINTS)
    np.testing.assert_allclose(data.qpos[:7], ra.ArmConfig().home)
    assert data.qpos[7] == 0.0


def test_base_placement_moves_the_arm() -> None:
    cfg = ra.ArmConfig(base_pos=(0.5, -0.2, 0.1), base_yaw=math.pi / 2)
    _, data = ra.compile_scene(cfg)
    _, data0 = ra.compile_scene()
    p0 = data0.site(ra.SITE_TOOL).xpos
    p = data.site(ra.SITE_TOOL).xpos
    np.testing.assert_allclose(p, [0.5 - p0[1], -0.2 + p0[0], 0.1 + p0[2]], atol=1e-12)


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"kp": (1.0,) * 6}, "kp"),
        ({"kv": (-1.0,) * 7}, "kv[0]"),
        ({"home": (0.0,) * 7}, "home[3]"),
        ({"tool_radius": 0.0}, "tool_radius"),
        ({"stem_radius": 0.03}, "stem_radius"),
        ({"timestep": float("nan")}, "timestep"),
        ({"timestep": 3e-3}, "timestep"),  # servo would be unstable
    ],
)
def test_config_validation(changes: dict[str, object], field: str) -> None:
    with pytest.raises(ConfigError) as err:
        ra.ArmConfig(**changes)
    assert err.value.field == field


def test_servo_ctrl_feed_forward() -> None:
    cfg = ra.ArmConfig()
    q = np.array(ra.HOME_Q)
    qd = np.linspace(-1.0, 1.0, 7)
    u = ra.servo_ctrl(q, qd, cfg)
    np.testing.assert_allclose(u, q + np.array(cfg.kv) / np.array(cfg.kp) * qd)
    np.testing.assert_array_equal(ra.servo_ctrl(q, None, cfg), q)
