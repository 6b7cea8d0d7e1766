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


def _reference_guard(self: ArmEnv, t: float, need: object = None) -> None:
    """The guard before the pre-check: every link against every surface geom (the
    pre-check's mask ``need`` ignored)."""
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
        mujoco.mj_kinematics(model, data)
        if scene.proxy is not None:  # turned any way, within 25 cm of a link
            pb = scene.proxy.body_id
            pp = int(model.body_parentid[pb])
            p = data.geom_xpos[rng.choice(scene.link_geoms)] + rng.uniform(-0.25, 0.25, 3)
            model.body_pos[pb] = data.xmat[pp].reshape(3, 3).T @ (p - data.xpos[pp])
            q = rng.normal(size=4)
            model.body_quat[pb] = q / np.linalg.norm(q)
            mujoco.mj_kinematics(model, data)
        lower = W @ xpos - b + margin + arm_run.GUARD_SLACK  # (K,) the bounds [m]
        for k, (g, s) in enumerate(pairs):
            d = mujoco.mj_geomDistance(model, data, g, s, margin, None)
            near += d < margin
            if lower[k] >= margin + arm_run.GUARD_SLACK:  # skipped
                skipped += 1
                assert d == margin, (g, s, d)
            # a lower bound of the distance wherever MuJoCo measures one (any cap)
            assert min(lower[k], margin) <= d, (g, s, d, lower[k])
            if lower[k] > 0:
                d1 = mujoco.mj_geomDistance(model, data, g, s, 1.0, None)
                assert min(lower[k], 1.0) <= d1, (g, s, d1, lower[k])
    assert skipped > 0.15 * 150 * len(pairs)
    assert near >= 3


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


def _points(model: mujoco.MjModel, data: mujoco.MjData, g: int) -> np.ndarray:
    """(P, 3) world points whose convex hull is geom ``g`` as MuJoCo collides it, from the
    geom's own data (not ``geom_aabb``/``geom_rbound``): a mesh's vertices, a box's corners,
    a height field's grid points and its base corners."""
    t = int(model.geom_type[g])
    if t == mujoco.mjtGeom.mjGEOM_MESH:
        m = int(model.geom_dataid[g])
        a = int(model.mesh_vertadr[m])
        local = model.mesh_vert[a : a + int(model.mesh_vertnum[m])].astype(float)
    elif t == mujoco.mjtGeom.mjGEOM_BOX:
        local = np.array(np.meshgrid(*[[-1.0, 1.0]] * 3)).reshape(3, -1).T * model.geom_size[g]
    else:
        assert t == mujoco.mjtGeom.mjGEOM_HFIELD
        h = int(model.geom_dataid[g])
        nr, nc = int(model.hfield_nrow[h]), int(model.hfield_ncol[h])
        sx, sy, sz, base = model.hfield_size[h]
        elev = model.hfield_data[model.hfield_adr[h] : model.hfield_adr[h] + nr * nc]
        y, x = np.meshgrid(np.linspace(-sy, sy, nr), np.linspace(-sx, sx, nc), indexing="ij")
        top = np.c_[x.ravel(), y.ravel(), elev * sz]
        bottom = np.array([[sx * i, sy * j, -base] for i in (-1, 1) for j in (-1, 1)])
        local = np.r_[top, bottom]
    return data.geom_xpos[g] + local @ data.geom_xmat[g].reshape(3, 3).T


@pytest.mark.parametrize("name", KINDS)
def test_precheck_rows_bound_the_geoms_points(name: str) -> None:
    """Each pre-check row a·(p_l − p_s) ≥ b: b − margin − slack bounds the extent of the
    two geoms along a (the surface geom's points along a, the link's along −a), in random
    postures with the mount moved and the contact proxy turned any way."""
    scn = ARM[name]
    scene = build_scene(scn)
    ArmEnv(scene=scene).reset(scn)
    model, data = scene.model, scene.data
    margin = arm_run.GUARD_MARGIN
    W, b, pairs, _ = guard_bounds(scene, margin)
    rng = np.random.default_rng(3)
    lo, hi = model.jnt_range[:7, 0], model.jnt_range[:7, 1]
    slide = int(model.jnt_qposadr[scene.mount.joint_id])
    for _ in range(20):
        data.qpos[:7] = rng.uniform(lo, hi)
        data.qpos[slide] += rng.uniform(-0.02, 0.02)
        if scene.proxy is not None:
            q = rng.normal(size=4)
            model.body_quat[scene.proxy.body_id] = q / np.linalg.norm(q)
        mujoco.mj_kinematics(model, data)
        for k, (g, s) in enumerate(pairs):
            a = W[k, 3 * g : 3 * g + 3]
            np.testing.assert_allclose(W[k, 3 * s : 3 * s + 3], -a)
            assert abs(np.linalg.norm(a) - 1.0) < 1e-12
            ext_s = ((_points(model, data, s) - data.geom_xpos[s]) @ a).max()
            ext_l = ((data.geom_xpos[g] - _points(model, data, g)) @ a).max()
            assert ext_s + ext_l <= b[k] - margin - arm_run.GUARD_SLACK + 1e-12, (g, s)
