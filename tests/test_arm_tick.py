"""The arm tick's speed-ups keep its results (docs/performance.md, issue 15).

Nothing here is timed (speed targets live in scripts/benchmark.py). Each test pins a
shortcut to what it replaces: a scene reused for many runs gives each run the trace a
freshly built scene gives, the start posture remembered is the one computed.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from avic.core.errors import ConfigError
from avic.envs.arm import run as arm_run
from avic.envs.arm.faults import FaultConfig
from avic.envs.arm.ik import DiffIK
from avic.envs.arm.kinematics import ArmKinematics
from avic.envs.arm.run import build_scene, simulate_arm
from avic.scenario import arm_scenarios

ARM = arm_scenarios()


@pytest.mark.parametrize(
    ("name", "control_dt", "shift"),
    [
        ("arm-sinusoid", 0.001, False),  # height field: the contact proxy's state and pose
        ("arm-plane", 0.005, True),  # a surface-shift fault moves the spring's rest position
    ],
)
def test_a_reused_scene_runs_as_a_fresh_one(name: str, control_dt: float, shift: bool) -> None:
    """Same code, same inputs: bit for bit. A run on a scene an earlier run left behind
    (another seed, a shifted spring, the proxy moved) equals the run on a new scene."""
    scn = ARM[name].replace(duration=1.0)
    scn = scn.replace(arm=scn.arm.replace(control_dt=control_dt))
    if shift:  # the earlier run ends with the surface lifted by 2 mm
        faults = FaultConfig(surface_shift=((0.6, 10.0, 0.002),))
        first = scn.replace(arm=scn.arm.replace(faults=faults), seed=3)
    else:
        first = scn.replace(seed=3)
    scene = build_scene(scn)
    simulate_arm(first, scene=scene)
    reused = simulate_arm(scn, scene=scene)
    fresh = simulate_arm(scn)
    assert reused.equals(fresh)


def test_start_posture_is_remembered_exactly() -> None:
    """The remembered posture is the iteration's result, for the exact target only."""
    scn = ARM["arm-plane"]
    kin = ArmKinematics(scn.arm.robot)
    q0 = np.asarray(scn.arm.robot.home, dtype=float)
    p = np.array([0.42, 0.03, 0.11])
    z = np.array([0.0, 0.0, -1.0])
    arm_run._START_POSTURES.clear()
    q1 = arm_run._start_posture(kin, DiffIK(kin), q0, p, z)
    assert len(arm_run._START_POSTURES) == 1
    q2 = arm_run._start_posture(kin, DiffIK(kin), q0, p, z)  # remembered
    np.testing.assert_array_equal(q1, q2)
    np.testing.assert_array_equal(
        q1, arm_run._solve_start_posture(kin, DiffIK(kin), q0, p, z, 1e-7)
    )
    p_tool, R = kin.tool_pose(q1)
    np.testing.assert_allclose(p_tool, p, atol=1e-6)  # the tool is there (the tolerance: 1e-7 m)
    assert R[:, 2] @ z > np.cos(np.radians(0.5))
    q3 = arm_run._start_posture(
        kin, DiffIK(kin), q0, p + np.array([1e-9, 0.0, 0.0]), z
    )  # another key
    assert len(arm_run._START_POSTURES) == 2
    assert not np.array_equal(q1, q3)


@pytest.mark.parametrize(("name", "control_dt"), [("arm-plane", 0.005), ("arm-freeform", 0.001)])
def test_tool_only_collision_is_the_full_collision_run(name: str, control_dt: float) -> None:
    """With the links far from the surface (the guard's default), filtering them out of
    collisions changes nothing: MuJoCo finds no link contact either way, and the remaining
    contacts are the same, in the same order."""
    scn = ARM[name].replace(duration=1.2)
    scn = scn.replace(arm=scn.arm.replace(control_dt=control_dt))
    scene = build_scene(scn)
    tool = simulate_arm(scn, scene=scene)
    full = simulate_arm(scn, scene=scene, collision="full")
    assert full.equals(tool)
    assert tool.arm_clearance is not None
    assert 0.0 < tool.arm_clearance <= arm_run.GUARD_MARGIN
    # the run leaves the compiled model's collisions behind
    assert [int(scene.model.geom_contype[g]) for g in scene.link_geoms] == list(scene.link_contype)
    assert len(scene.link_geoms) == 8  # panda_link0..7; not the tool sphere, stem or housing


def test_guard_turns_the_links_collisions_on_when_near(monkeypatch) -> None:
    """A link nearer than the margin (here: a margin wider than the arm's distance to the
    surface) turns the links' collisions on for the rest of the run: then the run is the
    full-collision one, and the clearance is what MuJoCo measures."""
    import mujoco

    scn = ARM["arm-plane"].replace(duration=0.3)
    scene = build_scene(scn)
    seen: list[list[int]] = []

    class Watch:
        def start(self, info) -> None:
            pass

        def update(self, trace, i0, i1) -> None:
            seen.append([int(scene.model.geom_contype[g]) for g in scene.link_geoms])

        def finish(self, trace) -> None:
            pass

    monkeypatch.setattr(arm_run, "GUARD_MARGIN", 0.5)
    env = arm_run.ArmEnv(scene=scene)
    env.reset(scn)
    assert all(scene.model.geom_contype[g] == 0 for g in scene.link_geoms)  # tool only
    m, d = scene.model, scene.data  # the state the first probe sees (before any step)
    nearest = min(mujoco.mj_geomDistance(m, d, g, s, 0.5, None)
                  for g in scene.link_geoms for s in scene.guard_geoms)  # fmt: skip
    env.step(env.e0)
    assert env.guard_time == 0.0  # the first probe, before the first physics step
    assert env.clearance == nearest < 0.5
    tr = simulate_arm(scn, scene=scene, observer=Watch())
    assert seen
    assert all(row == list(scene.link_contype) for row in seen)
    assert tr.equals(simulate_arm(scn, scene=scene, collision="full"))


def test_health_flags_an_arm_link_near_the_surface() -> None:
    import dataclasses

    from avic.health import assess

    tr = simulate_arm(ARM["arm-plane"].replace(duration=0.6))
    ok = {f.check: f for f in assess(tr, "arm").findings}["arm_clearance"]
    assert not ok.suspect
    assert ok.value == tr.arm_clearance
    near = dataclasses.replace(tr, arm_clearance=0.002)
    h = assess(near, "arm")
    assert "arm_clearance" in h.suspect_checks
    assert any("2.0 mm" in r for r in h.reasons)
    unknown = {
        f.check: f for f in assess(dataclasses.replace(tr, arm_clearance=None), "arm").findings
    }
    assert not unknown["arm_clearance"].suspect  # not measured: nothing to flag


@pytest.mark.parametrize("noise", [0.0, 0.3])
def test_sensor_short_path_equals_the_general_one(noise: float) -> None:
    """No filter, no delay: the short path gives the general loop's readings, noise row for
    noise row, with several samples per call now and then (skipped rows) and repeats."""
    from avic.envs.arm.sensor import FTSensor, FTSensorConfig

    cfg = FTSensorConfig(tool_mass=1.2, tool_com=(0.01, -0.02, 0.05), noise_force_std=noise,
                         noise_torque_std=noise / 30, bias_force=(0.5, 0.0, -1.0), seed=4)  # fmt: skip
    short, general = FTSensor(cfg), FTSensor(cfg)
    assert short._direct
    general._direct = False
    rng = np.random.default_rng(1)
    R = np.linalg.qr(rng.normal(size=(3, 3)))[0].ravel().tolist()
    t = 0.0
    for _ in range(3000):  # past the 1024-row noise blocks
        t += float(rng.choice([0.0, 0.0004, 0.001, 0.005, 0.0123]))
        f, tau = rng.normal(size=3).tolist(), rng.normal(size=3).tolist()
        assert short.update_values(t, f, tau, R) == general.update_values(t, f, tau, R)
        assert short.last_sample_time == general.last_sample_time
        assert short.n_samples == general.n_samples


def test_simulate_arm_reuses_a_scene_of_the_same_key() -> None:
    """Without a scene, runs of the same scene key share one compiled scene (a run holds it
    alone), and each gives the fresh scene's trace; another key gets its own."""
    scn = ARM["arm-sinusoid"].replace(duration=0.8)
    arm_run._SCENES.clear()
    a = simulate_arm(scn.replace(seed=5))
    (held,) = arm_run._SCENES[arm_run.scene_key(scn)]
    b = simulate_arm(scn)  # the same scene, reset
    assert arm_run._SCENES[arm_run.scene_key(scn)] == [held]
    assert b.equals(simulate_arm(scn, scene=build_scene(scn)))
    assert not a.equals(b)  # another seed: another noise stream
    other = scn.replace(stiffness=scn.stiffness.replace(values=(12000.0,)))
    assert arm_run.scene_key(other) != arm_run.scene_key(scn)
    simulate_arm(other)
    assert len(arm_run._SCENES) == 2


def test_run_plan_and_configs_are_remembered_per_scenario() -> None:
    """The per-run plan (profiles, targets, tool axes, start point) remembered on a scene is
    the one computed afresh, read-only, and a scenario that differs gets its own; the
    controller config remembered is the one derived."""
    scn = ARM["arm-sine-force"].replace(duration=0.4)
    scene = build_scene(scn)
    a = arm_run._plan(scn, scene)
    assert arm_run._plan(scn, scene) is a
    fresh = arm_run._make_plan(scn, scene)
    for name in ("t_ctl", "fd_all", "ke_all", "p_s_all", "n_s_all", "z_all", "tip_all",
                 "p_start", "inputs"):  # fmt: skip
        np.testing.assert_array_equal(getattr(a, name), getattr(fresh, name))
        assert not getattr(a, name).flags.writeable
    other = scn.replace(duration=0.5)
    assert arm_run._plan(other, scene) is not a
    assert arm_run._plan(other, scene).inputs.shape[0] == round(0.5 / scn.arm.control_dt)
    assert arm_run.arm_controller_config(scn) == arm_run._arm_controller_config(scn)
    stiff = scn.replace(arm=scn.arm.replace(control_dt=0.005))
    assert arm_run.arm_controller_config(stiff) == arm_run._arm_controller_config(stiff)
    assert arm_run.arm_controller_config(stiff) != arm_run.arm_controller_config(scn)


def test_unit_axes_are_step_fasts_normalisation() -> None:
    """The planned axes made unit once per plan (``ik.unit_axes``, passed with
    ``unit_axis=True``) are the floats ``step_fast`` makes of each axis, bit for bit: its
    formula on Python floats, row by row, over axes of every scale and sign."""
    from avic.envs.arm.ik import unit_axes

    rng = np.random.default_rng(7)
    z = rng.standard_normal((4000, 3)) * 10.0 ** rng.uniform(-5, 5, (4000, 1))
    got = unit_axes(z).tolist()
    for (zx, zy, zz), row in zip(z.tolist(), got, strict=True):
        nz = math.sqrt(zx * zx + zy * zy + zz * zz)
        assert row == [zx / nz, zy / nz, zz / nz]
    with pytest.raises(ConfigError):
        unit_axes([[0.0, 0.0, 0.0]])
    with pytest.raises(ConfigError):
        unit_axes([[1.0, math.nan, 0.0]])
