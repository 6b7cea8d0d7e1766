"""Pinocchio kinematics vs MuJoCo, Jacobian vs finite differences, differential IK."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from avic import robot_assets as ra
from avic.core.errors import ConfigError
from avic.envs.arm.ik import (
    CommandInterpolator,
    DiffIK,
    DiffIKConfig,
    dls_solve,
    frame_from_axis,
    tilt_error,
)
from avic.envs.arm.kinematics import ArmKinematics, local_pass_pose

TOL = 1e-9
CONFIGS = {
    "default": ra.ArmConfig(),
    "moved_base": ra.ArmConfig(base_pos=(0.3, -0.2, 0.75), base_yaw=0.6, tool_mass=0.4),
}


@pytest.fixture(scope="module")
def kin() -> ArmKinematics:
    return ArmKinematics()


@pytest.mark.parametrize("which", sorted(CONFIGS))
def test_pinocchio_matches_mujoco(which: str) -> None:
    """Tool pose, tool Jacobian, mass matrix and gravity at 100 random postures."""
    cfg = CONFIGS[which]
    kin = ArmKinematics(cfg)
    model, data = ra.compile_scene(cfg)
    sid = model.site(ra.SITE_TOOL).id
    nv = model.nv
    jacp, jacr, M = np.zeros((3, nv)), np.zeros((3, nv)), np.zeros((nv, nv))
    rng = np.random.default_rng(42)
    worst = dict.fromkeys(("p", "R", "Jv", "Jw", "M", "g", "gravcomp"), 0.0)
    for _ in range(100):
        q = kin.random_configuration(rng)
        data.qpos[:] = q
        data.qvel[:] = 0.0
        mujoco.mj_forward(model, data)
        p, R = kin.tool_pose(q)
        J = kin.tool_jacobian(q)
        mujoco.mj_jacSite(model, data, jacp, jacr, sid)
        mujoco.mj_fullM(model, data, M)
        g = kin.gravity(q)
        errs = {
            "p": np.abs(p - data.site_xpos[sid]).max(),
            "R": np.abs(R - data.site_xmat[sid].reshape(3, 3)).max(),
            "Jv": np.abs(J[:3] - jacp).max(),
            "Jw": np.abs(J[3:] - jacr).max(),
            "M": np.abs(kin.mass_matrix(q) - M).max(),
            # qfrc_bias at zero velocity is gravity only; gravcomp is a separate passive term
            "g": np.abs(g - data.qfrc_bias).max(),
            "gravcomp": np.abs(g - data.qfrc_gravcomp).max(),
        }
        worst = {k: max(worst[k], float(v)) for k, v in errs.items()}
    print(
        f"\n[{which}] worst |pin - mujoco|: " + ", ".join(f"{k} {v:.1e}" for k, v in worst.items())
    )
    for key, value in worst.items():
        assert value < TOL, key


def test_frames_match_mujoco_sites(kin: ArmKinematics) -> None:
    _, data = ra.compile_scene()
    for name in (ra.SITE_FLANGE, ra.SITE_FT, ra.SITE_TOOL):
        p, R = kin.frame_pose(kin.q_home, kin.frame_id(name))
        np.testing.assert_allclose(p, data.site(name).xpos, atol=1e-12)
        np.testing.assert_allclose(R.ravel(), data.site(name).xmat, atol=1e-12)


def test_one_call_pass_pose_is_mujocos_site_pose() -> None:
    """local_pass_pose's view after one computeFrameJacobian (LOCAL) at random postures is
    the tool tip's pose as MuJoCo computes it for the same q (the other library; as
    test_pinocchio_matches_mujoco), and the Jacobian is the world-aligned one rotated into
    the tool axes."""
    kin = ArmKinematics()
    model, data = ra.compile_scene()
    sid = model.site(ra.SITE_TOOL).id
    view = local_pass_pose(kin.model, kin.data, kin.fid_tool, kin.q_home)
    assert view is not None  # this Pinocchio: the placement is where the view reads
    rng = np.random.default_rng(11)
    for _ in range(50):
        q = kin.random_configuration(rng)
        J = pin.computeFrameJacobian(kin.model, kin.data, q, kin.fid_tool, pin.LOCAL)
        v = view.copy()
        R, p = v[:9].reshape(3, 3, order="F"), v[9:]
        data.qpos[:7] = q
        mujoco.mj_kinematics(model, data)
        np.testing.assert_allclose(p, data.site_xpos[sid], rtol=0, atol=TOL)
        np.testing.assert_allclose(R.ravel(), data.site_xmat[sid], rtol=0, atol=TOL)
        J_lwa = kin.tool_jacobian(q)  # [v; w] in world axes
        np.testing.assert_allclose(J[:3], R.T @ J_lwa[:3], rtol=0, atol=1e-12)
        np.testing.assert_allclose(J[3:], R.T @ J_lwa[3:], rtol=0, atol=1e-12)


def test_jacobian_matches_finite_differences(kin: ArmKinematics) -> None:
    rng = np.random.default_rng(7)
    h = 1e-6
    worst = 0.0
    for _ in range(20):
        q = kin.random_configuration(rng, margin=1e-3)
        J = kin.tool_jacobian(q)
        J_fd = np.zeros((6, 7))
        for i in range(7):
            dq = np.zeros(7)
            dq[i] = h
            p1, R1 = kin.tool_pose(q + dq)
            p0, R0 = kin.tool_pose(q - dq)
            J_fd[:3, i] = (p1 - p0) / (2 * h)
            J_fd[3:, i] = pin.log3(R1 @ R0.T) / (2 * h)  # world-frame angular velocity
        worst = max(worst, float(np.abs(J - J_fd).max()))
    print(f"\nworst |J - J_fd| = {worst:.1e}")
    assert worst < 1e-6


def test_pose_jacobian_combined_and_mass_matrix_properties(kin: ArmKinematics) -> None:
    q = kin.random_configuration(np.random.default_rng(3))
    p, R, J = kin.tool_pose_jacobian(q)
    p2, R2 = kin.tool_pose(q)
    # atol 1e-14: one Pinocchio pass against two separate calls (same formulas, other order)
    np.testing.assert_allclose(p, p2, rtol=0, atol=1e-14)
    np.testing.assert_allclose(R, R2, rtol=0, atol=1e-14)
    np.testing.assert_allclose(J, kin.tool_jacobian(q), rtol=0, atol=1e-13)
    M = kin.mass_matrix(q)
    np.testing.assert_array_equal(M, M.T)
    assert np.linalg.eigvalsh(M).min() > 0.0
    assert kin.nq == 7


# ----------------------------------------------------------------------------------------
# IK


def test_tilt_error_and_frame_from_axis() -> None:
    R = np.eye(3)
    z_t = np.array([math.sin(0.3), 0.0, math.cos(0.3)])
    e = tilt_error(R, z_t)
    np.testing.assert_allclose(e, [0.0, 0.3, 0.0], atol=1e-15)
    np.testing.assert_allclose(pin.exp3(e) @ R[:, 2], z_t, atol=1e-15)
    np.testing.assert_allclose(tilt_error(R, np.array([0.0, 0.0, -1.0])), [math.pi, 0, 0])
    np.testing.assert_array_equal(tilt_error(R, np.array([0.0, 0.0, 1.0])), np.zeros(3))
    F = frame_from_axis(np.array([0.0, 0.0, -1.0]), np.array([1.0, 1.0, 5.0]))
    np.testing.assert_allclose(F @ F.T, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(F[:, 0], [math.sqrt(0.5), math.sqrt(0.5), 0.0])
    assert np.linalg.det(F) == pytest.approx(1.0)


def test_dls_solve_is_exact_for_well_conditioned_tasks() -> None:
    rng = np.random.default_rng(0)
    J = rng.normal(size=(5, 7))
    e = rng.normal(size=5)
    dq, V_r = dls_solve(J, e, damping=0.0, damping_max=0.05, threshold=1e-6)
    np.testing.assert_allclose(J @ dq, e, atol=1e-12)
    assert V_r.shape == (7, 5)
    np.testing.assert_allclose(J @ (np.eye(7) - V_r @ V_r.T), 0.0, atol=1e-12)


@pytest.mark.parametrize("heading", ["free", "hold"])
def test_ik_converges_on_static_target(kin: ArmKinematics, heading: str) -> None:
    ik = DiffIK(kin, DiffIKConfig(heading=heading))
    ik.reset(kin.q_home)
    p0, R0 = kin.tool_pose(kin.q_home)
    p_t = p0 + np.array([0.12, -0.08, -0.1])
    z_t = np.array([0.25, -0.15, -1.0])
    z_t /= np.linalg.norm(z_t)
    q = kin.q_home
    for _ in range(300):
        q = ik.step(q, p_t, z_t, 0.005)
    p, R = kin.tool_pose(q)
    assert np.linalg.norm(p - p_t) < 1e-7
    assert np.linalg.norm(np.cross(R[:, 2], z_t)) < 1e-7
    assert np.all(q >= kin.q_lower)
    assert np.all(q <= kin.q_upper)
    if heading == "hold":  # heading kept: x axis closest to the initial one
        np.testing.assert_allclose(R, frame_from_axis(z_t, R0[:, 0]), atol=1e-7)


def test_ik_respects_joint_limits_and_speed(kin: ArmKinematics) -> None:
    cfg = DiffIKConfig()
    ik = DiffIK(kin, cfg)
    q = kin.q_home
    dt = 0.005
    qd_max = cfg.velocity_scale * kin.model.velocityLimit
    for _ in range(400):  # far out of reach
        q_prev = q
        q = ik.step(q, np.array([2.0, 0.0, 0.3]), np.array([0.0, 0.0, -1.0]), dt)
        assert np.all(np.abs(q - q_prev) <= qd_max * dt + 1e-12)
    assert np.all(q >= kin.q_lower + cfg.joint_margin - 1e-12)
    assert np.all(q <= kin.q_upper - cfg.joint_margin + 1e-12)
    with pytest.raises(ConfigError, match="z_target"):
        ik.step(q, np.zeros(3), np.zeros(3), dt)
    with pytest.raises(ConfigError, match="dt"):
        ik.step(q, np.zeros(3), np.array([0.0, 0.0, -1.0]), 0.0)


def test_command_interpolator() -> None:
    it = CommandInterpolator(np.zeros(7), 0.005)
    it.set(np.ones(7), 0.0)
    q, qd = it.at(0.002)
    np.testing.assert_allclose(q, 0.4)
    np.testing.assert_allclose(qd, 200.0)
    q, qd = it.at(0.006)
    np.testing.assert_allclose(q, 1.0)
    np.testing.assert_array_equal(qd, 0.0)


def test_free_motion_line_tracking(kin: ArmKinematics) -> None:
    """10 cm line at 0.1 m/s: IK at 200 Hz, servo + physics at 1 kHz, tool axis down."""
    cfg = ra.ArmConfig()
    model, data = ra.compile_scene(cfg)
    sid = model.site(ra.SITE_TOOL).id
    dt = model.opt.timestep
    t_ik = 0.005
    n_sub = round(t_ik / dt)
    ik = DiffIK(kin)
    ik.reset(data.qpos)
    interp = CommandInterpolator(data.qpos, t_ik)
    p0, _ = kin.tool_pose(data.qpos)
    u = np.array([0.0, 1.0, 0.0])
    speed, length, t_start = 0.1, 0.1, 0.1
    z_down = np.array([0.0, 0.0, -1.0])

    def ref(t: float) -> np.ndarray:
        return p0 + u * min(max(t - t_start, 0.0) * speed, length)

    worst = 0.0
    for n in range(round(1.5 / dt)):
        t = data.time
        worst = max(worst, float(np.linalg.norm(data.site_xpos[sid] - ref(t))))
        if n % n_sub == 0:
            interp.set(ik.step(data.qpos, ref(t + t_ik), z_down, t_ik), t)
        q_ref, qd_ref = interp.at(t)
        data.ctrl[:] = ra.servo_ctrl(q_ref, qd_ref, cfg)
        mujoco.mj_step(model, data)
        mujoco.mj_kinematics(model, data)  # site_xpos at the new time
    print(f"\nline tracking: worst tool position error = {worst * 1e3:.3f} mm")
    assert np.linalg.norm(data.site_xpos[sid] - (p0 + u * length)) < 1e-5
    assert worst <= 0.5e-3
    assert ra.warning_counts(data) == {}
