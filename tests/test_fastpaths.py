"""The fast paths of the hot loops give what the reference code gives (docs/performance.md).

Each optimisation keeps a slow, plain implementation next to it; these tests pin the two
together: bit for bit where the arithmetic is the same, to rounding (1e-12 relative) where
it is reordered (the damped least squares by Cholesky instead of SVD, the scalar surface).
"""

from __future__ import annotations

import itertools
import math
import pickle

import mujoco
import numpy as np
import pytest
from avic import paper
from avic.controllers import PIDPAVICConfig, build
from avic.envs.arm import run as arm_run
from avic.envs.arm.contact import contact_force_total, contact_normal_along, contact_reading
from avic.envs.arm.faults import FaultConfig
from avic.envs.arm.ik import LEAN_MIN_SINGULAR, DiffIK, DiffIKConfig, LeanDLS, dls_solve
from avic.envs.arm.kinematics import ArmKinematics
from avic.envs.arm.run import LoopProfile, build_scene, simulate_arm
from avic.envs.arm.sensor import FTSensor, FTSensorConfig
from avic.envs.oned import simulate
from avic.geometry.profiles import ForceProfile
from avic.geometry.surfaces import (
    ComplexSurface,
    FreeformSurface,
    PlaneSurface,
    SinusoidSurface,
    SlopeSurface,
    Surface,
)
from avic.reproduce import controller_config
from avic.runner import read_trace_columns, write_trace
from avic.scenario import arm_scenarios

ARM = arm_scenarios()

SURFACES = [
    PlaneSurface(z0=0.1),
    SlopeSurface(angle=10.0, direction=30.0, z0=0.02),
    SinusoidSurface(amplitude=0.004, wavelength=0.12, phase=20.0, direction=45.0),
    ComplexSurface(direction=-20.0),
    FreeformSurface(seed=3),
]


@pytest.mark.parametrize("cfg", SURFACES, ids=lambda c: c.KIND)
def test_scalar_surface_equals_the_vectorised_one(cfg) -> None:
    s = Surface(cfg, (0.5, 0.1))
    for surf in (s, pickle.loads(pickle.dumps(s))):  # the scratch buffers are rebuilt
        rng = np.random.default_rng(0)
        xy = rng.uniform((0.25, -0.15), (0.75, 0.3), size=(200, 2))
        fast = np.array([surf.height_normal_at(float(x), float(y)) for x, y in xy])
        z = surf.height(xy[:, 0], xy[:, 1])
        n = surf.normal(xy[:, 0], xy[:, 1])
        np.testing.assert_allclose(fast[:, 0], z, rtol=0, atol=1e-15)
        np.testing.assert_allclose(fast[:, 1:], n, rtol=0, atol=1e-14)


@pytest.mark.parametrize("cfg", [*SURFACES, PlaneSurface(z0=0.0), PlaneSurface(z0=-0.0),
                                 SlopeSurface(angle=1e-3, z0=0.05)], ids=lambda c: c.KIND)  # fmt: skip
def test_constant_height_normal_is_the_scalar_surface_everywhere(cfg) -> None:
    """A level plane's constant (the loop's, instead of one call a tick) is the scalar fast
    path's floats at every point, yaws and centres included; every other surface has none
    (a slope of 0.001°, the waves, freeform, and the level plane at z0 = -0.0, whose height
    is +0.0 or -0.0 by the point)."""
    rng = np.random.default_rng(1)
    for centre in ((0.5, 0.1), (-0.3, 2.0)):
        surf = Surface(cfg, centre)
        got = surf.constant_height_normal()
        xy = rng.uniform(-3.0, 3.0, size=(2000, 2))
        xy[:5] = [(0.0, 0.0), centre, (-0.0, -0.0), (1e-300, -1e-300), (1e6, -1e6)]
        pts = [surf.height_normal_at(float(x), float(y)) for x, y in xy]
        level = cfg.KIND == "plane" and math.copysign(1.0, cfg.z0) > 0.0
        if not level:
            assert got is None
            if cfg.KIND == "plane":  # z0 = -0.0: the height's zero has both signs
                assert len({repr(p) for p in pts}) == 2
            continue
        assert got is not None
        # the same floats, signs of zero included (repr tells -0.0 from 0.0)
        assert all(repr(p) == repr(got) for p in pts), next(p for p in pts if repr(p) != repr(got))
    if cfg == PlaneSurface(z0=0.1):  # the level plane's own height and normal
        assert Surface(cfg, (0.5, 0.1)).constant_height_normal() == (0.1, 0.0, 0.0, 1.0)


class _ContactCheck:
    """An observer comparing the fast contact sum with contact_reading at each update."""

    def __init__(self, scene) -> None:
        self.scene = scene
        self.buf = np.zeros(6)
        self.ncon: list[int] = []

    def start(self, info) -> None:
        pass

    def update(self, trace, i0, i1) -> None:
        sc = self.scene
        model, data = sc.model, sc.data
        n = np.array(sc.surface.normal(*data.site_xpos[sc.site_tool][:2]))
        ref = contact_reading(model, data, sc.tool_geom, sc.surface_geoms, n)
        f, c = contact_normal_along(
            model, data, sc.tool_geom, frozenset(sc.surface_geoms), *n.tolist(), self.buf
        )
        assert f == pytest.approx(ref.normal_force, rel=1e-12, abs=1e-12)
        assert c == ref.in_contact
        # the loop's path: MuJoCo's own sum on the surface bodies (cfrc_ext); 1e-12: MuJoCo
        # sums the same contact forces in C, maybe in another order
        bodies = sorted({int(model.geom_bodyid[g]) for g in sc.surface_geoms})
        fc = [x for b in bodies for x in data.cfrc_ext[b, 3:6].tolist()]
        *fw, count = contact_force_total(model, data, sc.tool_geom, frozenset(sc.surface_geoms),
                                         fc, self.buf)  # fmt: skip
        np.testing.assert_allclose(fw, ref.force_world, rtol=1e-12, atol=1e-12)
        assert count == ref.n_contacts
        # the surface's force split over two bodies sums to the same (1e-12: one rounding)
        two = [fc[0] - 1.0, fc[1] + 2.0, fc[2] - 3.0, 1.0, -2.0, 3.0] if len(fc) == 3 else fc
        *f2, _ = contact_force_total(model, data, sc.tool_geom, frozenset(sc.surface_geoms),
                                     two, self.buf)  # fmt: skip
        np.testing.assert_allclose(f2, ref.force_world, rtol=1e-12, atol=1e-12)
        if ref.n_contacts:  # another contact (here: not with these geoms) is not in cfrc_ext's sum
            other = frozenset({-5})
            *f0, n0 = contact_force_total(model, data, sc.tool_geom, other, fc, self.buf)
            assert (f0, n0) == ([0.0, 0.0, 0.0], 0)
        self.ncon.append(data.ncon)

    def finish(self, trace) -> None:
        pass


@pytest.mark.parametrize("name", ["arm-plane", "arm-freeform"])
def test_fast_contact_force_equals_contact_reading(name: str) -> None:
    """Along whole runs on a box and on a height field (several contacts per step)."""
    scn = ARM[name].replace(duration=1.5)
    scene = build_scene(scn)
    check = _ContactCheck(scene)
    simulate_arm(scn, observer=check, scene=scene)
    assert max(check.ncon) >= 1  # it was in contact


def test_sensor_update_values_equals_update() -> None:
    cfg = FTSensorConfig(tool_mass=1.2, tool_com=(0.01, -0.02, 0.05), noise_force_std=0.3,
                         noise_torque_std=0.01, filter_coefficient=0.4, delay_samples=3,
                         bias_force=(0.5, 0.0, -1.0), seed=4)  # fmt: skip
    a, b = FTSensor(cfg), FTSensor(cfg)
    rng = np.random.default_rng(1)
    R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    for k in range(300):
        t = k * 0.0007  # several sensor samples per call now and then
        f, tau = rng.normal(size=3), rng.normal(size=3)
        wa = a.update(t, f, tau, R)
        wb = b.update_values(t, f.tolist(), tau.tolist(), R.ravel().tolist())
        # rtol 1e-12: the same model, numpy arrays against plain floats (another summation order)
        np.testing.assert_allclose(wa, np.array(wb), rtol=1e-12, atol=1e-12)


def _reference_dls(A, e, dq_post, cfg):
    dq, V_r = dls_solve(A, e, cfg.damping, cfg.damping_max, cfg.singular_threshold)
    return dq + dq_post - V_r @ (V_r.T @ dq_post)


def test_lean_dls_equals_the_svd_formulation() -> None:
    cfg = DiffIKConfig()
    w = np.array([1.0, 1.0, 1.0, 0.2, 0.2])
    dls = LeanDLS(5, 7, cfg.damping, cfg.damping_max, cfg.singular_threshold, w)
    rng = np.random.default_rng(2)
    regimes = set()
    for k in range(300):
        U = np.linalg.qr(rng.normal(size=(5, 5)))[0]
        V = np.linalg.qr(rng.normal(size=(7, 7)))[0][:5]
        s = np.sort(rng.uniform(0.05, 1.5, 5))[::-1]
        s[-1] = [0.5, 0.02, 0.004, 1e-5, 0.0][k % 5]  # far, damped, damped, SVD, rank-deficient
        A = U @ np.diag(s) @ V  # the weighted task Jacobian
        A_hat = A / w[:, None]
        e = rng.normal(size=5) * 1e-3
        dq_post = rng.normal(size=7) * 1e-3
        before = (dls.damped, dls.fallbacks)
        got = dls.solve(A_hat, (e / w).tolist(), dq_post).copy()
        regimes.add((dls.damped - before[0], dls.fallbacks - before[1]))
        ref = _reference_dls(A, e, dq_post, cfg)
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12 * max(1.0, np.abs(ref).max()))
    assert regimes == {(0, 0), (1, 0), (0, 1)}  # every path was taken
    assert cfg.singular_threshold > LEAN_MIN_SINGULAR


def test_lean_dls_rows_equals_the_svd_formulation() -> None:
    """solve_rows (posture step as the last row of the Jacobian, one Gram matrix) against
    the SVD formulation, in the far, damped and SVD regimes; and the buffer it shares with
    its right-hand side leaves no trace from one call to the next."""
    cfg = DiffIKConfig()
    w = np.array([1.0, 1.0, 1.0, 0.2, 0.2])
    dls = LeanDLS(5, 7, cfg.damping, cfg.damping_max, cfg.singular_threshold, w)
    rng = np.random.default_rng(5)
    regimes = set()
    for k in range(300):
        U = np.linalg.qr(rng.normal(size=(5, 5)))[0]
        V = np.linalg.qr(rng.normal(size=(7, 7)))[0][:5]
        s = np.sort(rng.uniform(0.05, 1.5, 5))[::-1]
        s[-1] = [0.5, 0.02, 0.004, 1e-5, 0.0][k % 5]
        A = U @ np.diag(s) @ V
        e = rng.normal(size=5) * 1e-3
        dq_post = rng.normal(size=7) * 1e-3
        Jp = np.vstack([A / w[:, None], dq_post])  # (6, 7)
        before = (dls.damped, dls.fallbacks)
        got = dls.solve_rows(Jp, tuple((e / w).tolist())).copy()
        regimes.add((dls.damped - before[0], dls.fallbacks - before[1]))
        ref = _reference_dls(A, e, dq_post, cfg)
        # 1e-12: Cholesky of the normal equations against the SVD (as solve's test)
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12 * max(1.0, np.abs(ref).max()))
    assert regimes == {(0, 0), (1, 0), (0, 1)}


def test_diffik_servo_command_is_servo_ctrl() -> None:
    """step_fast's servo command (one product of the last two commands) is servo_ctrl of
    its q_cmd and qdot_cmd, also when q_cmd was set from outside between two steps."""
    from avic.robot_assets import servo_ctrl

    robot = ARM["arm-plane"].arm.robot
    kin = ArmKinematics(robot)
    ik = DiffIK(kin)
    ff = np.asarray(robot.kv, dtype=float) / np.asarray(robot.kp, dtype=float)
    ctrl = np.zeros(7)
    p0, _ = kin.tool_pose(kin.q_home)
    for k in range(60):
        dt = 0.005 if k < 30 else 0.001  # the period's constants are renewed
        if k == 40:
            ik.reset(kin.q_home + 0.01)
        p = p0 + 0.05 * np.sin(0.05 * k + np.arange(3.0))
        ik.step_fast(kin.q_home, *p.tolist(), 0.1, 0.0, -1.0, dt, ctrl, ff)
        ref = servo_ctrl(ik.q_cmd, ik.qdot_cmd, robot)
        # (1 + ff/dt) q - (ff/dt) q_prev against q + ff (q - q_prev)/dt: a few ulps of |q|
        np.testing.assert_allclose(ctrl, ref, rtol=0, atol=1e-14)
        if k == 40:  # the step from the posture set by reset
            np.testing.assert_allclose(ik.qdot_cmd, (ik.q_cmd - (kin.q_home + 0.01)) / dt,
                                       rtol=0, atol=1e-12)  # fmt: skip


def test_diffik_one_call_kinematics_equals_the_three_calls() -> None:
    """step_fast with Pinocchio's one computeFrameJacobian and the placement read from its
    view (kinematics.local_pass_pose) against the three-call pass it replaces
    (computeJointJacobians, getFrameJacobian, updateFramePlacement), along a moving target
    with a tilting axis."""
    kin = ArmKinematics()
    a, b = DiffIK(kin), DiffIK(ArmKinematics())
    assert a._fast[-1] is not None  # this Pinocchio: the one-call pass
    b._fast = (*b._fast[:-1], None)  # the three calls
    p0, _ = kin.tool_pose(kin.q_home)
    for k in range(300):
        p = p0 + 0.08 * np.sin(0.02 * k + np.arange(3.0))
        z = (0.3 * math.sin(0.03 * k), 0.1, -1.0)
        a.step_fast(kin.q_home, *p.tolist(), *z, 0.005)
        b.step_fast(kin.q_home, *p.tolist(), *z, 0.005)
        # 1e-12: other products in Pinocchio (the same formulas), amplified by 300 steps
        np.testing.assert_allclose(a.q_cmd, b.q_cmd, rtol=0, atol=1e-12)
        np.testing.assert_allclose(a.error, b.error, rtol=0, atol=1e-13)


def test_diffik_measured_base_posture_is_the_command_reset_to_it() -> None:
    """use_measured: the step starts from the measured q (the posture step by mju_addScl,
    the clamp every step) against the default IK reset to that q before each step (the
    posture step from the command buffer): the same law on the same numbers, near the
    joint limits too (the clamp acts)."""
    kin = ArmKinematics()
    a = DiffIK(kin, DiffIKConfig(use_measured=True))
    b = DiffIK(ArmKinematics())
    rng = np.random.default_rng(4)
    p0, _ = kin.tool_pose(kin.q_home)
    clamped = 0
    for k in range(200):
        q = kin.q_home + rng.normal(0.0, 0.05, 7)
        j = k % 7  # a joint a hair inside a limit
        q[j] = b._hi[j] - 1e-6 if k % 2 else b._lo[j] + 1e-6
        p = p0 + 0.3 * rng.normal(size=3)  # far: the speed limits bind
        z = (0.2 * math.sin(0.1 * k), 0.1, -1.0)
        a.step_fast(q, *p.tolist(), *z, 0.005)
        b.reset(q)
        b.step_fast(q, *p.tolist(), *z, 0.005)
        # 1e-15: c q_home - c q by mju_addScl against one product (other rounding)
        np.testing.assert_allclose(a.q_cmd, b.q_cmd, rtol=0, atol=1e-15)
        clamped += bool(np.any((a.q_cmd == b._hi) | (a.q_cmd == b._lo)))
    assert clamped > 10


def test_diffik_skipped_clamps_are_the_clamps() -> None:
    """step_fast clamps to the joint limits only when a joint can have reached one
    (DiffIK._clip_free): against the same IK clamping every step, bit for bit (a skipped
    clamp is the identity), on targets that drive joints into their limits and back, across
    a period change and a reset; and the commands never leave the limits."""
    kin = ArmKinematics()
    a, b = DiffIK(kin), DiffIK(ArmKinematics())
    b._clip_free = lambda q, dq_max: 0  # type: ignore[method-assign]  # clamp every step
    lo, hi = a._lo, a._hi
    p0, _ = kin.tool_pose(kin.q_home)
    skipped = clamped = 0
    counted: list[tuple[int, int]] = []  # (step, what _clip_free returned)
    count = a._clip_free
    a._clip_free = lambda q, dq_max: counted.append((k, count(q, dq_max))) or counted[-1][1]  # type: ignore[method-assign]
    for k in range(1500):
        dt = 0.005 if k < 900 else 0.001
        if k == 1200:
            a.reset(kin.q_home + 0.02)
            b.reset(kin.q_home + 0.02)
        # far targets (the speed limits bind), swinging wide: joints run into their limits
        p = p0 + np.array([0.6 * math.sin(0.004 * k), 0.7 * math.sin(0.003 * k + 1.0), 0.3])
        z = (math.sin(0.005 * k), 0.2, -0.5)
        noclip = a._noclip
        a.step_fast(kin.q_home, *p.tolist(), *z, dt)
        b.step_fast(kin.q_home, *p.tolist(), *z, dt)
        skipped += noclip > 0
        np.testing.assert_array_equal(a.q_cmd, b.q_cmd)
        at_limit = bool(np.any((a.q_cmd == lo) | (a.q_cmd == hi)))
        clamped += at_limit
        assert np.all(a.q_cmd >= lo)
        assert np.all(a.q_cmd <= hi)
    assert skipped > 300  # both regimes taken
    # the cadence: n > 0 skips the next n clamps, -16 clamps 16 steps before counting again
    # (a period change at step 900 and a reset at 1200 start a new count at once)
    seen = set()
    for (k0, n), (k1, _) in itertools.pairwise(counted):
        if not k0 < 900 <= k1 and not k0 < 1200 <= k1:
            assert k1 - k0 == (n + 1 if n > 0 else 17), (k0, n, k1)
            seen.add(n > 0)
    assert seen == {True, False}  # both kinds of count, each followed by the next
    assert clamped > 50
    # a command set from outside, or a longer period, renews the count: from far (a long
    # count) to a posture a hair inside the upper limits, then a period 50× longer
    for change in ("reset", "period"):
        ik = DiffIK(ArmKinematics())
        ik.reset(kin.q_home if change == "reset" else hi - 0.2)
        for _ in range(5):
            ik.step_fast(kin.q_home, *p0.tolist(), 0.0, 0.0, -1.0, 0.001)
        assert ik._noclip > 20
        if change == "reset":
            ik.reset(hi - 1e-9)
        for k in range(40):
            target = p0 + np.array([0.0, 0.0, 0.3]) if change == "reset" else p0 + 2.0
            ik.step_fast(kin.q_home, *target.tolist(), 1.0, 0.0, -1.0,
                         0.001 if change == "reset" else 0.05)  # fmt: skip
            assert np.all(ik.q_cmd >= lo), (change, k)
            assert np.all(ik.q_cmd <= hi), (change, k)
        assert np.any(ik.q_cmd == hi) or np.any(ik.q_cmd == lo), change  # a clamp acted
    # the count by hand: joint 3 is 20.5 steps from its upper limit, the others far
    ik = DiffIK(ArmKinematics())
    dq_max = np.full(7, 0.01)
    q = 0.5 * (lo + hi)
    q[3] = hi[3] - 20.5 * 0.01
    assert ik._clip_free(q, dq_max) == 19  # floor(20.5) - 1 (one step of margin)
    q[3] = hi[3] - 17.5 * 0.01
    assert ik._clip_free(q, dq_max) == 16  # the fewest steps counted (_CLIP_NEAR)
    q[3] = hi[3] - 12.5 * 0.01
    assert ik._clip_free(q, dq_max) == -16  # near a limit: clamp 16 steps, then count


@pytest.mark.parametrize("heading", ["free", "hold"])
def test_diffik_fast_step_equals_step(heading: str) -> None:
    kin = ArmKinematics()
    a = DiffIK(kin, DiffIKConfig(heading=heading))
    b = DiffIK(kin, DiffIKConfig(heading=heading))
    p0, _ = kin.tool_pose(kin.q_home)
    for k in range(200):
        p = p0 + 0.08 * np.sin(0.02 * k + np.arange(3.0))
        z = np.array([0.3 * np.sin(0.03 * k), 0.1, -1.0])
        qa = a.step(kin.q_home, p, z, 0.005)
        b.step_fast(kin.q_home, *p.tolist(), *z.tolist(), 0.005)
        # atol 1e-12: the same law, numpy's `v @ v` against hand-written x*x + y*y + z*z
        np.testing.assert_allclose(qa, b.q_cmd, rtol=0, atol=1e-12)
        np.testing.assert_allclose(a.qdot_cmd, b.qdot_cmd, rtol=0, atol=1e-9)
        np.testing.assert_allclose(a.error, b.error, rtol=1e-9, atol=1e-15)


def test_fused_1d_loop_is_bitwise_the_controller_step() -> None:
    cases = paper.table_cases()
    configs = [(cases[0].config, n) for n in ("aic", "avic", "pid_p_avic", "pid_p_anfis_avic")]
    configs += [(cases[4].config, "pid_p_avic")]  # stiffness changes
    for cfg, name in configs:
        c1 = build(controller_config(name, cfg.dt))
        c2 = build(controller_config(name, cfg.dt))
        # rtol 1e-12: the same law inlined (same operations; a tolerance all the same, so
        # that a reordering by a later edit of either path is not a failure)
        assert simulate(cfg, c1, fused=True).allclose(simulate(cfg, c2, fused=False)), name
        for attr in ("_tick", "_capped"):
            assert getattr(c1, attr) == getattr(c2, attr), attr
        for attr in ("integral", "u", "delta_f", "_fe_prev", "_fe_dot", "e", "e_dot"):
            assert getattr(c1, attr) == pytest.approx(getattr(c2, attr), rel=1e-12, abs=1e-12)
    # the speed cap binding on the approach, in contact and on the retreat after f_d drops
    # to 0 N at 0.3 s (each phase checked below, so that the case cannot go vacuous)
    cfg = cases[0].config.replace(
        duration=0.5, record_every=1, force=ForceProfile(offset=(20.0, 0.0), times=(0.3,))
    )
    for kw in ({"max_rate": 0.05}, {"max_rate": 0.1, "derivative_cutoff": 30.0}):
        a = simulate(cfg, build(PIDPAVICConfig(dt=cfg.dt, **kw)), fused=True)
        b = simulate(cfg, build(PIDPAVICConfig(dt=cfg.dt, **kw)), fused=False)
        speed = np.diff(b.e_hat) / cfg.dt  # [m/s]
        vmax = kw["max_rate"] * (1.0 - 1e-9)
        assert b.contact.mean() > 0.2, kw
        assert (speed > vmax).mean() > 0.1, kw  # capped towards the surface
        assert (speed < -vmax).mean() > 0.05, kw  # and away from it
        assert (np.abs(speed) < 0.5 * vmax).mean() > 0.2, kw  # and free in between
        assert a.allclose(b), kw
    # a diverging run (σ = 5 is far past the Routh bound) stops at the same step with the
    # same reason, and leaves the controller in the same state
    wild = PIDPAVICConfig(dt=cfg.dt, sigma=5.0, k_p=50.0, allow_unstable=True)
    c1, c2 = build(wild), build(wild)
    a = simulate(cfg, c1, fused=True)
    b = simulate(cfg, c2, fused=False)
    assert b.stop_reason.startswith("diverged at t = "), b.stop_reason
    assert 0 < len(b) < round(cfg.duration / cfg.dt)
    assert a.allclose(b)  # the stop reason included
    assert len(a) == len(b)
    assert (c1._tick, c1._first, c1._capped) == (c2._tick, c2._first, c2._capped)
    for attr in ("integral", "u", "e", "e_dot"):
        assert getattr(c1, attr) == pytest.approx(getattr(c2, attr), rel=1e-12), attr


@pytest.mark.parametrize(
    "faults", [FaultConfig(), FaultConfig(dropout=((0.3, 0.31),), spikes=(0.45,))]
)
def test_profiled_arm_loop_gives_the_same_trace(faults: FaultConfig) -> None:
    scn = ARM["arm-freeform"].replace(duration=0.6)
    scn = scn.replace(arm=scn.arm.replace(faults=faults))
    calls: dict[str, list] = {"plain": [], "profiled": []}

    def observer(key):
        class Obs:
            def start(self, info):
                calls[key].append("start")

            def update(self, trace, i0, i1):
                calls[key].append((i0, i1, float(trace.f_true[i1 - 1])))

            def finish(self, trace):
                calls[key].append(("finish", len(trace)))

        return Obs()

    plain = simulate_arm(scn, observer=observer("plain"))
    prof = LoopProfile()
    timed = simulate_arm(scn, observer=observer("profiled"), profile=prof)
    assert plain.equals(timed)
    assert calls["plain"] == calls["profiled"]
    assert prof.ticks == round(scn.duration / scn.arm.control_dt)
    per = prof.per_tick_us()
    assert set(per) == {*LoopProfile.STATIONS, "total"}
    assert sum(per[s] for s in LoopProfile.STATIONS) == pytest.approx(per["total"], rel=1e-9)


def _bitwise(a, b) -> bool:
    """Trace.equals, with NaN equal to NaN (a blind sensor's readings)."""
    import dataclasses

    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, dict):
            if x.keys() != y.keys():
                return False
            pairs = [(x[k], y[k]) for k in x]
        elif isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            pairs = [(x, y)]
        else:
            if x != y:
                return False
            continue
        for u, v in pairs:
            if u is None or v is None or u.shape != v.shape or u.dtype != v.dtype:
                return False
            if not np.array_equal(u, v, equal_nan=u.dtype.kind == "f"):
                return False
    return True


def _controller_state(c) -> tuple:
    """Every float, int and bool of a scalar controller, its NTD and filter, as bits."""
    vals = {k: v for k, v in vars(c).items() if type(v) in (float, int, bool)}
    if c._ntd is not None:
        vals["ntd"] = (c._ntd.v1, c._ntd.v2)
    vals["filter"] = (c._filter.e, c._filter.e_dot)
    return tuple(sorted((k, repr(v), type(v).__name__) for k, v in vals.items()))


def _lean_cases():
    plane = ARM["arm-plane"].replace(duration=0.5)
    yield "freeform-faults", ARM["arm-freeform"].replace(duration=0.6).replace(
        arm=ARM["arm-freeform"].arm.replace(
            faults=FaultConfig(dropout=((0.3, 0.31),), spikes=(0.45,), bias_jump_time=0.2,
                               bias_jump_force=2.0)))  # fmt: skip
    sin = ARM["arm-sinusoid"].replace(duration=0.4)  # height field: the contact proxy
    yield "sinusoid-1khz-every3", sin.replace(arm=sin.arm.replace(control_dt=0.001, record_every=3))
    yield "shift", plane.replace(arm=plane.arm.replace(
        faults=FaultConfig(surface_shift=((0.2, 0.3, 0.002),))))  # fmt: skip
    yield "blind-stop", plane.replace(arm=plane.arm.replace(faults=FaultConfig(nan=((0.25, 0.5),))))
    yield "force-stop", plane.replace(duration=0.8, arm=plane.arm.replace(force_limit=15.0))
    yield "stiffness", ARM["arm-stiffness-change"].replace(duration=1.2)
    # the sensor's short path inline: a new noise block at sample 1024 (one sample a tick),
    # ticks without a sample (a 500 Hz sensor), no noise; and the sensor's own update_row
    # (a filter and a delay)
    ms = plane.replace(duration=1.1, arm=plane.arm.replace(control_dt=0.001))
    yield "1khz-noise-block", ms
    yield "sensor-500hz", ms.replace(duration=0.3, arm=ms.arm.replace(
        sensor=ms.arm.sensor.replace(rate_hz=500.0)))  # fmt: skip
    yield "noiseless", plane.replace(arm=plane.arm.replace(sensor=plane.arm.sensor.replace(
        noise_force_std=0.0, noise_torque_std=0.0)))  # fmt: skip
    yield "filtered", plane.replace(arm=plane.arm.replace(sensor=plane.arm.sensor.replace(
        filter_coefficient=0.4, delay_samples=2)))  # fmt: skip
    yield "plane-z0-3cm", plane.replace(surface=plane.surface.replace(z0=0.03))
    # the controller's fast stepper (ImpedanceController.fast_stepper): the speed cap binding on the
    # approach, the other kinds (no NTD; σ from the ANFIS), adapting every fifth tick
    yield "capped", plane.replace(controller=plane.controller.replace(max_rate=0.004))
    yield "aic-1khz", plane.with_controller("aic").replace(
        duration=0.3, arm=plane.arm.replace(control_dt=0.001))  # fmt: skip
    yield "anfis", plane.with_controller("pid_p_anfis_avic")


@pytest.mark.parametrize(
    ("name", "scn"), list(_lean_cases()), ids=lambda v: v if isinstance(v, str) else ""
)
def test_lean_loop_is_the_env_loop(name: str, scn, monkeypatch) -> None:
    """simulate_arm's fused loop against the loop over ArmEnv._tick: the same operations in
    the same order, so bit for bit: the trace, what the observer is given, the stop, the
    profile's tick count, the scene, the sensor and the controller as the run leaves them."""
    sensors: list[FTSensor] = []

    class Sensor(FTSensor):
        def __init__(self, config) -> None:
            super().__init__(config)
            sensors.append(self)

    monkeypatch.setattr(arm_run, "FTSensor", Sensor)

    def sensor_state(s: FTSensor) -> tuple:
        return (s._k, s._noise_j, s._noise_n, s._noise.tobytes(), s._out, s._y, s._line,
                s._head, s._last_time, s.n_samples, s._block)  # fmt: skip

    def run(lean: bool):
        monkeypatch.setattr(arm_run, "_LEAN", lean)
        calls: list = []

        class Obs:
            def start(self, info):
                calls.append("start")

            def update(self, trace, i0, i1):
                calls.append((i0, i1, float(trace.f_true[i1 - 1]), float(trace.e_hat[i1 - 1])))

            def finish(self, trace):
                calls.append(("finish", len(trace), trace.stop_reason))

        scene = build_scene(scn)
        prof = LoopProfile()
        ctl = build(arm_run.arm_controller_config(scn))
        assert ctl.fast_stepper() is not None  # the lean loop's fast stepper is what is tested
        tr = simulate_arm(scn, ctl, observer=Obs(), scene=scene, profile=prof)
        state = (scene.data.qpos.copy(), scene.model.geom_contype.copy(), _controller_state(ctl))
        if lean and not tr.stop_reason:  # the env loop senses the end too (its last Obs)
            take, idx, _ = arm_run.scene_row_reader(scene)
            row = np.empty(len(idx))
            take(idx, None, row)
            n = round(scn.duration / scn.arm.control_dt)
            sensors[-1].update_row(n * scn.arm.control_dt, row.tolist())
        return tr, calls, prof.ticks, state, sensor_state(sensors[-1])

    ref, ref_calls, ref_ticks, ref_state, ref_sensor = run(False)
    got, got_calls, got_ticks, got_state, got_sensor = run(True)
    assert repr(got_sensor) == repr(ref_sensor)  # (repr: NaN equal to NaN)
    assert _bitwise(got, ref)
    assert got_calls == ref_calls
    assert got_ticks == ref_ticks
    np.testing.assert_array_equal(got_state[0], ref_state[0])
    np.testing.assert_array_equal(got_state[1], ref_state[1])
    assert got_state[2] == ref_state[2]
    if name == "capped":  # (the case binds: the cap held the filter at some tick)
        assert np.any(np.abs(np.diff(got.e_hat)) >= 0.004 * scn.arm.control_dt * (1 - 1e-9))
    if name.endswith("stop"):
        assert got.stop_reason
        assert got.stop_reason == ref.stop_reason


def test_lean_loop_contact_fallback_is_the_env_loop(monkeypatch) -> None:
    """With the stem taken for the tool, the sphere's contacts are "another contact": the
    lean loop's inline contact sum must fall back to contact_force_total as the env loop
    does (bit for bit), and the fallback sums the stem's contacts only (none: no force)."""
    scn = ARM["arm-plane"].replace(duration=0.8)  # (the sphere touches at 0.52 s)

    def run(lean: bool):
        monkeypatch.setattr(arm_run, "_LEAN", lean)
        scene = build_scene(scn)
        scene.tool_geom = mujoco.mj_name2id(scene.model, mujoco.mjtObj.mjOBJ_GEOM, "tool_stem")
        ncon: list[int] = []

        class Obs:
            def start(self, info):
                pass

            def update(self, trace, i0, i1):
                ncon.append(scene.data.ncon)

            def finish(self, trace):
                pass

        return simulate_arm(scn, observer=Obs(), scene=scene), ncon

    (ref, _), (got, ncon) = run(False), run(True)
    assert _bitwise(got, ref)
    assert max(ncon) > 0  # the sphere touched the surface ...
    assert not np.any(got.f_true)  # ... and is not counted
    assert not np.any(got.contact)


def test_lean_loop_stops_on_a_non_finite_command_and_turns_the_guard_on(monkeypatch) -> None:
    """A controller that returns NaN stops both loops at the same tick; a guard margin wider
    than the arm's distance turns the links' collisions on in both."""
    scn = ARM["arm-plane"].replace(duration=0.3)
    monkeypatch.setattr(arm_run, "GUARD_MARGIN", 0.5)

    def run(lean: bool):
        monkeypatch.setattr(arm_run, "_LEAN", lean)
        ctl = build(arm_run.arm_controller_config(scn))
        step = ctl.step
        count = [0]

        def bad_step(f_d, f):
            count[0] += 1
            return math.nan if count[0] == 40 else step(f_d, f)

        ctl.step = bad_step
        return simulate_arm(scn, controller=ctl, scene=build_scene(scn))

    ref, got = run(False), run(True)
    assert got.stop_reason.startswith("the controller returned nan")
    assert got.equals(ref)
    assert got.arm_clearance == ref.arm_clearance < 0.5


def test_trace_file_float32_roundtrip(tmp_path) -> None:
    tr = simulate_arm(ARM["arm-plane"].replace(duration=0.3))
    path = tmp_path / "trace.parquet"
    write_trace(path, tr)
    cols = read_trace_columns(path)
    mem = tr.columns()
    assert cols.keys() == mem.keys()
    np.testing.assert_array_equal(cols["t"], tr.t)  # time is kept in float64
    for k, v in mem.items():
        assert cols[k].dtype == np.asarray(v).dtype, k
        if cols[k].dtype.kind == "f":
            np.testing.assert_allclose(cols[k], v, rtol=2**-24, atol=0.0, err_msg=k)
        else:
            np.testing.assert_array_equal(cols[k], v, err_msg=k)


def test_warning_counters_are_a_live_view() -> None:
    """The loop checks MuJoCo's warnings through a view taken once (``warning_bytes``): it
    flags each counter alone, as ``any`` of the counters does, and nothing after a reset."""
    scene = build_scene(ARM["arm-plane"])
    data = scene.data
    view, clear = arm_run.warning_bytes(data)
    number = data.warning.number
    assert len(number) == len(mujoco.mjtWarning.__members__) - 1  # (mjNWARNING) every counter
    for k in range(len(number)):
        mujoco.mj_resetData(scene.model, data)
        assert not any(number.tolist())
        assert view.tobytes() == clear
        data.warning[k].number = 3
        assert any(number.tolist())
        assert view.tobytes() != clear, mujoco.mjtWarning(k).name


def test_lean_loop_stops_on_a_mujoco_warning(monkeypatch) -> None:
    """A MuJoCo warning raised in the middle of a run (its counter set after a step, as
    ``mj_warning`` does) stops both loops after that tick's physics, with the same trace and
    the warning named."""
    scn = ARM["arm-plane"].replace(duration=0.3)
    real = mujoco.mj_step

    def run(lean: bool):
        monkeypatch.setattr(arm_run, "_LEAN", lean)
        calls = [0]

        def step(m, d, nstep=1):
            real(m, d, nstep)
            calls[0] += 1
            if calls[0] == 50:
                d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number += 1

        monkeypatch.setattr(mujoco, "mj_step", step)
        return simulate_arm(scn, scene=build_scene(scn))

    ref, got = run(False), run(True)
    assert "diverged" in got.stop_reason
    assert "mjWARN_BADQACC" in got.stop_reason
    assert 0 < len(got) < round(scn.duration / scn.arm.control_dt)
    assert got.equals(ref)


def test_contact_list_is_a_live_view() -> None:
    """``data.contact`` taken once follows ncon and the contacts of later steps (the lean
    loop holds it)."""
    scn = ARM["arm-plane"].replace(duration=0.8)
    scene = build_scene(scn)
    held = scene.data.contact
    seen = []
    for _ in range(2):
        simulate_arm(scn, scene=scene)
        seen.append(scene.data.ncon)
        assert held.geom.shape == (scene.data.ncon, 2)
        np.testing.assert_array_equal(held.geom, scene.data.contact.geom)
        np.testing.assert_array_equal(held.dist, scene.data.contact.dist)
    assert max(seen) > 0
    mujoco.mj_resetData(scene.model, scene.data)
    assert held.geom.shape == (0, 2)


def test_row_reader_reads_the_tick_row_as_it_moves() -> None:
    """The row a tick reads in one ``take`` is the arrays it stands for, one after the
    other (ROW_* offsets), after steps move them; where the parts do not allow a flat view
    (a strided part), the concatenation is read instead."""
    scene = build_scene(ARM["arm-sinusoid"])  # a height field: its proxy among the bodies
    model, data = scene.model, scene.data
    take, idx, n_bodies = arm_run.scene_row_reader(scene)
    assert arm_run.scene_row_reader(scene)[0] is take  # once per scene
    bodies = sorted({int(model.geom_bodyid[g]) for g in scene.surface_geoms})
    assert n_bodies == len(bodies)
    rng = np.random.default_rng(0)
    out = np.empty(len(idx))
    for _ in range(3):
        data.qpos[:7] += 0.05 * rng.standard_normal(7)
        data.ctrl[:7] = data.qpos[:7]
        mujoco.mj_step(model, data, 3)
        take(idx, None, out)
        sd = data.sensordata
        f, tau = (
            sd[scene.adr_force : scene.adr_force + 3],
            sd[scene.adr_torque : scene.adr_torque + 3],
        )
        np.testing.assert_array_equal(
            out[arm_run.ROW_R : arm_run.ROW_F], data.site_xmat[scene.site_ft]
        )
        np.testing.assert_array_equal(out[arm_run.ROW_F : arm_run.ROW_TAU], f)
        np.testing.assert_array_equal(out[arm_run.ROW_TAU : arm_run.ROW_TIP], tau)
        np.testing.assert_array_equal(
            out[arm_run.ROW_TIP : arm_run.ROW_Q], data.site_xpos[scene.site_tool]
        )
        np.testing.assert_array_equal(out[arm_run.ROW_Q : arm_run.ROW_FC], data.qpos[:7])
        for k, b in enumerate(bodies):
            o = arm_run.ROW_FC + 3 * k
            np.testing.assert_array_equal(out[o : o + 3], data.cfrc_ext[b, 3:6])
    assert len(idx) == arm_run.ROW_FC + 3 * len(bodies)
    # a part that is not contiguous: read through the concatenation
    parts = (data.qpos[:7:2], data.site_xpos[scene.site_tool])
    take2, idx2 = arm_run.row_reader(parts)
    got = np.empty(len(idx2))
    take2(idx2, None, got)
    np.testing.assert_array_equal(
        got, np.concatenate([data.qpos[:7:2], data.site_xpos[scene.site_tool]])
    )


@pytest.mark.parametrize("lean", [True, False])
def test_sensor_stage_on_the_last_substep_only_is_plain_mj_step(lean: bool, monkeypatch) -> None:
    """ArmEnv's physics (the F/T sensor's stage off on a tick's first substeps, on for the
    last, whose sensordata and cfrc_ext the tick reads) against plain mj_step(nstep) every
    tick: MuJoCo's dynamics do not read the sensors, so the trajectory is the same bit for
    bit, with faults, a stop and a stiffness change; and the run leaves the model's flags
    as compiled (also when the run fails)."""
    monkeypatch.setattr(arm_run, "_LEAN", lean)
    plane = ARM["arm-plane"].replace(duration=0.8)
    plane = plane.replace(arm=plane.arm.replace(control_dt=0.005))
    cases = [
        plane,
        plane.replace(arm=plane.arm.replace(force_limit=15.0)),  # the force stop
        ARM["arm-stiffness-change"].replace(duration=1.2),
        ARM["arm-freeform"]
        .replace(duration=0.6)
        .replace(
            arm=ARM["arm-freeform"].arm.replace(
                faults=FaultConfig(dropout=((0.3, 0.31),), spikes=(0.45,))
            )
        ),
    ]
    for scn in cases:
        scn = scn.replace(arm=scn.arm.replace(control_dt=0.005))  # 5 substeps a tick
        scene = build_scene(scn)
        flags = scene.model.opt.disableflags
        got = simulate_arm(scn, scene=scene)
        assert scene.model.opt.disableflags == flags
        monkeypatch.setattr(arm_run, "_SENSORS_LAST_ONLY", False)
        ref = simulate_arm(scn, scene=build_scene(scn))
        monkeypatch.setattr(arm_run, "_SENSORS_LAST_ONLY", True)
        assert _bitwise(got, ref), scn.name
        assert np.any(got.f_meas != 0.0)
    # MuJoCo failing inside the first substeps (the sensor stage off): the flags are
    # restored all the same
    real = mujoco.mj_step
    calls = [0]

    def failing(m, d, nstep=1):
        calls[0] += 1
        if calls[0] > 40 and m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_SENSOR:
            raise mujoco.FatalError("boom")
        real(m, d, nstep)

    monkeypatch.setattr(mujoco, "mj_step", failing)
    scene = build_scene(plane)
    flags = scene.model.opt.disableflags
    with pytest.raises(mujoco.FatalError, match="boom"):
        simulate_arm(plane, scene=scene)
    assert scene.model.opt.disableflags == flags


def test_runs_with_mujoco_s_timer_off_and_put_back(monkeypatch) -> None:
    """simulate_arm turns MuJoCo's profiling clock (``mjcb_time``, which the bindings set)
    off for the run and puts it back whatever happens: the run's ``MjData.timer`` durations
    stay 0 while their counts follow the steps (a run with the clock on fills them), a
    plain ``mj_step`` after the run is timed again, the trajectory is the one with the clock
    on bit for bit, and a failing run puts the clock back too."""
    slot = arm_run.mujoco_timer_slot()
    assert slot is not None  # (Linux: the library the bindings loaded)
    clock = slot.value
    assert clock  # the bindings' clock, or the test would not see the switch
    scn = ARM["arm-plane"].replace(duration=0.1)
    scn = scn.replace(arm=scn.arm.replace(control_dt=0.005))
    step = mujoco.mjtTimer.mjTIMER_STEP
    scene = build_scene(scn)
    got = simulate_arm(scn, scene=scene)
    assert slot.value == clock
    assert scene.data.timer[step].number == 100  # 20 ticks of 5 substeps
    assert scene.data.timer[step].duration == 0.0
    mujoco.mj_step(scene.model, scene.data)
    assert scene.data.timer[step].duration > 0.0
    monkeypatch.setattr(arm_run, "_TIMERS_OFF", False)
    ref = simulate_arm(scn, scene=build_scene(scn))
    assert _bitwise(got, ref)
    monkeypatch.setattr(arm_run, "_TIMERS_OFF", True)

    def failing(m, d, nstep=1):
        assert slot.value is None  # off inside the run
        raise mujoco.FatalError("boom")

    monkeypatch.setattr(mujoco, "mj_step", failing)
    with pytest.raises(mujoco.FatalError, match="boom"):
        simulate_arm(scn, scene=scene)
    assert slot.value == clock
    monkeypatch.undo()
    from avic.envs.arm.lockstep import simulate_lockstep

    (tr,) = simulate_lockstep([scn])  # (its batch steps with the clock off too)
    assert not tr.stop_reason
    assert slot.value == clock
    # overlapping runs (threads, nesting): the last one out puts the clock back
    a, b = arm_run.mujoco_timer_off(), arm_run.mujoco_timer_off()
    a.__enter__()
    b.__enter__()
    a.__exit__(None, None, None)
    assert slot.value is None  # b still inside
    b.__exit__(None, None, None)
    assert slot.value == clock
