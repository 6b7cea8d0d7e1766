"""The arm tick's speed-ups keep its results (docs/performance.md, issue 15).

Nothing here is timed (speed targets live in scripts/benchmark.py). Each test pins a
shortcut to what it replaces: a scene reused for many runs gives each run the trace a
freshly built scene gives, the start posture remembered is the one computed.
"""

from __future__ import annotations

import numpy as np
import pytest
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
