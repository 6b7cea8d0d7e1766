"""The collision guard's pre-check (``avic.envs.arm.run.guard_bounds``): a (link, surface
geom) pair it skips is farther than the margin, so its capped ``mj_geomDistance`` would be
exactly the margin, and the guard's results are those of measuring every pair."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from avic.envs.arm import run as arm_run
from avic.envs.arm.run import ArmEnv, build_scene, guard_bounds, simulate_arm
from avic.scenario import arm_scenarios

ARM = arm_scenarios()
KINDS = ["arm-plane", "arm-slope", "arm-sinusoid", "arm-complex", "arm-freeform"]  # every surface


def _reference_guard(self: ArmEnv, t: float) -> None:
    """The guard before the pre-check: every link against every surface geom."""
    scene = self.scene
    assert scene is not None
    near = arm_run.GUARD_MARGIN
    for g in scene.link_geoms:
        for s in scene.guard_geoms:
            d = mujoco.mj_geomDistance(self.model, self.data, g, s, arm_run.GUARD_MARGIN, None)
            if d < near:
                near = d
    if near < self.clearance:
        self.clearance = near
    if near < arm_run.GUARD_MARGIN and not self._links_on:
        scene.set_link_collision(True)
        self._links_on = True
        self.guard_time = t
    self._guard_next = self.tick + self._guard_every


@pytest.mark.parametrize("name", KINDS)
@pytest.mark.parametrize("margin", [arm_run.GUARD_MARGIN, 0.2])
def test_precheck_never_skips_a_pair_nearer_than_the_margin(name: str, margin: float) -> None:
    """Random postures within the joint limits (links far, near and through the surface),
    the mount moved along its slide and the height fields' contact proxy moved and turned:
    every pair the pre-check skips measures exactly the margin (``mj_geomDistance`` capped
    at it, the guard's call), and the pre-check is not vacuous (it skips pairs, and pairs
    nearer than the margin occur)."""
    scn = ARM[name]
    scene = build_scene(scn)
    env = ArmEnv(scene=scene)
    env.reset(scn)
    model, data = scene.model, scene.data
    W, b, pairs, xpos = guard_bounds(scene, margin)
    rng = np.random.default_rng(7)
    lo, hi = model.jnt_range[:7, 0], model.jnt_range[:7, 1]
    slide = int(model.jnt_qposadr[scene.mount.joint_id])
    q_slide = float(data.qpos[slide])
    skipped = near = 0
    for _ in range(150):
        data.qpos[:7] = rng.uniform(lo, hi)
        data.qpos[slide] = q_slide + rng.uniform(-0.05, 0.05)
        if scene.proxy is not None:  # anywhere over the surface, tilted up to ~35°
            pb = scene.proxy.body_id
            model.body_pos[pb] = rng.uniform([-0.3, -0.2, -0.02], [0.3, 0.2, 0.03])
            q = np.r_[1.0, rng.uniform(-0.3, 0.3, 3)]
            model.body_quat[pb] = q / np.linalg.norm(q)
        mujoco.mj_kinematics(model, data)
        skip = W @ xpos >= b
        for k, (g, s) in enumerate(pairs):
            d = mujoco.mj_geomDistance(model, data, g, s, margin, None)
            near += d < margin
            if skip[k]:
                skipped += 1
                assert d == margin, (g, s, d)
                # and farther than the margin by the slack (a wider cap sees it)
                assert mujoco.mj_geomDistance(model, data, g, s, 1.0, None) >= margin
    assert skipped > 0.3 * 150 * len(pairs)
    assert near > 10


@pytest.mark.parametrize(
    ("name", "control_dt", "margin"),
    [(n, 0.005, arm_run.GUARD_MARGIN) for n in ARM]
    + [("arm-plane", 0.001, 0.3), ("arm-slope", 0.005, 0.3), ("arm-sinusoid", 0.005, 0.3),
       ("arm-complex", 0.001, 0.12)],
)  # fmt: skip
def test_traces_equal_those_of_measuring_every_pair(
    monkeypatch, name: str, control_dt: float, margin: float
) -> None:
    """Every built-in, and wider margins where pairs measure below it (``arm_clearance``
    from the exact part, the links turned on mid-run): the trace of measuring every pair
    bit for bit. Bitwise is right here: the measured pairs are the same calls in the same
    order, and a skipped pair's capped distance is exactly the margin (test above)."""
    monkeypatch.setattr(arm_run, "GUARD_MARGIN", margin)
    scn = ARM[name]
    scn = scn.replace(duration=0.4, arm=scn.arm.replace(control_dt=control_dt))
    scene = build_scene(scn)
    got = simulate_arm(scn, scene=scene)
    monkeypatch.setattr(ArmEnv, "_guard", _reference_guard)
    ref = simulate_arm(scn, scene=scene)
    assert got.equals(ref)
    assert ref.arm_clearance is not None
    if margin > arm_run.GUARD_MARGIN:
        assert ref.arm_clearance < margin  # the exact part measured something
