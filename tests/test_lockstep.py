"""The lockstep engine (avic.envs.arm.lockstep) against the single-run loop, run by run.

The expected traces are the single-run loop's (simulate_arm), the reference the engine
reimplements on rows; the runs mix scenes (plane, slope, a height field with its contact
proxy), controllers (all four arm kinds, NTD on and off, ANFIS σ), a stiffness change and
a run that stops at the force limit; a freeform height field goes the per-run proxy path.
The row kernels (the surfaces under the tools, the contact proxies) are checked against the
scalar code they replace, and the ``lockstep`` executor of ``avic compare`` against the
process executor on every arm paper scenario.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
from avic.batch import make_jobs, paper_suite
from avic.core.errors import ConfigError
from avic.envs.arm.lockstep import refusal, simulate_lockstep
from avic.envs.arm.run import build_scene, simulate_arm
from avic.geometry.surfaces import make_surface
from avic.geometry.surfaces.complex import ComplexSurface
from avic.geometry.surfaces.freeform import FreeformSurface
from avic.geometry.surfaces.plane import PlaneSurface
from avic.geometry.surfaces.sinusoid import SinusoidSurface
from avic.geometry.surfaces.slope import SlopeSurface

# Rounding differences (numpy's batched LU and einsum in the IK against LeanDLS's Cholesky
# and MuJoCo's dot products: ~1e-16 relative in the joint commands) are amplified by the
# hard tool contact (~1e7 N/m) and friction: measured <= 6e-5 N over the 48 paper runs of 2 s,
# <= 1e-7 N over these short ones. 1e-4 N is 5e-6 of the 20 N set point.
ATOL_FORCE = 1e-4  # [N]
ATOL_POS = 1e-8  # [m] (the same differences before the contact stiffness amplifies them)
ATOL_CTL = 1e-3  # controller fields [N, N/s, N s, m/s ...], and relative:
RTOL_CTL = 1e-4  # Δb = bΓ_b/(ê̇ + λ), Δk = kΓ_k/(ê + λ) divide by small rates (measured 3e-6)


def _paper(name: str, kind: str, duration: float):
    for job in make_jobs(paper_suite().override(level="arm")):
        s = job.scenario
        if s.name == name and kind == s.controller.KIND:
            return s.replace(duration=duration)
    raise LookupError(name)


@pytest.fixture(scope="module")
def runs():
    scns = [
        _paper("plane-constant", "aic", 0.8),
        _paper("plane-sine", "pid_p_avic", 0.8),
        _paper("slope-constant", "pid_p_anfis_avic", 0.8),
        _paper("sinusoid-constant", "avic", 0.8),  # a height field: the contact proxy
        _paper("complex-sine", "aic", 0.8),  # two waves on a slope (proxy rows of 2 terms)
        _paper("stiffness-change-constant", "pid_p_avic", 0.8),  # k_e: 10 -> 14 kN/m at 0.7 s
    ]
    low = _paper("plane-constant", "pid_p_avic", 0.8)
    scns.append(low.replace(arm=low.arm.replace(force_limit=5.0)))  # stops: 20 N > 5 N
    ff = _paper("sinusoid-constant", "pid_p_avic", 0.8)  # another kind: each run's own proxy
    scns.append(ff.replace(name="freeform", surface=FreeformSurface()))
    scns.append(_paper("slope-sine", "avic", 0.6))  # shorter: ends while the others go on
    est = _paper("slope-constant", "aic", 0.8)  # the plane estimate on a slope: n̂ is not n
    scns.append(est.replace(name="plane-estimate", arm=est.arm.replace(estimate="plane")))
    return scns, simulate_lockstep(scns), [simulate_arm(s) for s in scns]


def test_every_run_equals_its_single_run(runs) -> None:
    scns, lock, single = runs
    for s, a, b in zip(scns, lock, single, strict=True):
        where = f"{s.name}/{s.controller.KIND}"
        assert a.stop_reason == b.stop_reason, where
        assert len(a.t) == len(b.t), where
        np.testing.assert_array_equal(a.t, b.t)
        for name in ("f_meas", "f_true", "fd_smooth", "fd_raw", "k_e"):
            np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0,
                                       atol=ATOL_FORCE, err_msg=f"{where} {name}")  # fmt: skip
        for name in ("x", "x_e", "x_ref", "e_hat", "q", "p_tool", "p_ref"):
            np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0,
                                       atol=ATOL_POS, err_msg=f"{where} {name}")  # fmt: skip
        np.testing.assert_allclose(a.f_sensor, b.f_sensor, rtol=0, atol=ATOL_FORCE)
        np.testing.assert_allclose(a.f_contact, b.f_contact, rtol=0, atol=ATOL_FORCE)
        np.testing.assert_allclose(a.sensor_age, b.sensor_age, rtol=0, atol=1e-12)
        assert np.mean(a.contact != b.contact) < 0.01, (
            where
        )  # touch-down instants may differ by a tick
        assert a.arm_clearance == pytest.approx(
            b.arm_clearance, abs=ATOL_POS
        )  # the collision guard
        assert set(a.controller) == set(b.controller)
        for k in b.controller:
            np.testing.assert_allclose(a.controller[k], b.controller[k], rtol=RTOL_CTL,
                                       atol=ATOL_CTL, err_msg=f"{where} {k}")  # fmt: skip


def test_the_runs_did_what_they_were_chosen_for(runs) -> None:
    """The comparison covers contact, a stiffness change and a stopped run."""
    _scns, lock, _ = runs
    assert all(tr.f_true.max() > 10.0 for tr in lock[:6] + lock[7:])  # in contact, pressing
    assert set(np.unique(lock[5].k_e)) == {10000.0, 14000.0}
    assert "exceeded the limit 5 N" in lock[6].stop_reason
    assert 0 < len(lock[6].t) < len(lock[1].t)


def test_a_broken_engine_differs(runs, monkeypatch) -> None:
    """The comparison can fail: a sensor compensation that forgets the bias term's sign
    (here: a 0.01 N bias the single run does not see) is caught."""
    scns, _, single = runs
    s = scns[0]
    biased = s.replace(arm=s.arm.replace(sensor=s.arm.sensor.replace(bias_force=(0.0, 0.0, 0.01))))
    tr = simulate_lockstep([biased])[0]
    assert np.max(np.abs(tr.f_meas - single[0].f_meas)) > ATOL_FORCE


def test_faults_are_refused() -> None:
    s = _paper("plane-constant", "aic", 0.2)
    faulty = s.replace(arm=s.arm.replace(faults=s.arm.faults.replace(dropout=((0.1, 0.15),))))
    assert refusal(faulty) == "faults are not vectorised"
    assert refusal(s) == ""
    with pytest.raises(ConfigError, match="cannot run in lockstep"):
        simulate_lockstep([s, faulty])


def test_compare_executor_runs_lockstep_and_falls_back(tmp_path, capsys) -> None:
    from avic.batch import Job, read_results_csv, run_suite

    s = _paper("plane-constant", "aic", 0.7)  # in contact from 0.5 s
    faulty = s.replace(
        name="faulty",
        duration=0.2,
        arm=s.arm.replace(faults=s.arm.faults.replace(dropout=((0.1, 0.15),))),
    )
    jobs = [Job.of(s), Job.of(_paper("slope-sine", "avic", 0.2)), Job.of(faulty)]
    res = run_suite(jobs, tmp_path / "cmp", executor="lockstep", plots=False)
    err = capsys.readouterr().err
    assert "2 runs in 2 scenes stepped together" in err
    assert "1 run on the normal path (faults are not vectorised)" in err
    rows = read_results_csv(tmp_path / "cmp" / "results.csv")
    assert [r["status"] for r in rows] == ["ok", "ok", "stopped"]  # the dropout blinds the sensor
    assert len(res.rows) == 3
    # the lockstep run's files are a normal run's: its metrics equal the single run's
    single = run_suite([Job.of(s)], tmp_path / "one", executor="local", workers=1, plots=False)
    a = next(r for r in res.rows if r["scenario"] == s.name)
    b = single.rows[0]
    assert a["true_peak_force"] > 5.0
    assert a["true_peak_force"] == pytest.approx(b["true_peak_force"], abs=ATOL_FORCE)
    assert a["meas_iae"] == pytest.approx(b["meas_iae"], rel=1e-6)


def test_executor_with_two_workers_splits_and_writes_in_a_pool(
    tmp_path, capsys, monkeypatch
) -> None:
    """``-j 2``: the suite stepped in two calls (here from 2 runs on) on a thread of its own,
    the runs written by a pool of processes: the same rows as ``-j 1``'s one call in this
    process (the engine's rows do not depend on their neighbours: the same numbers)."""
    import avic.batch.lockstep as lx
    from avic.batch import Job, run_suite

    s = _paper("plane-constant", "aic", 0.6)
    faulty = s.replace(name="faulty", duration=0.2,
                       arm=s.arm.replace(faults=s.arm.faults.replace(dropout=((0.1, 0.15),))))  # fmt: skip
    jobs = [Job.of(s), Job.of(_paper("slope-sine", "avic", 0.3)), Job.of(faulty),
            Job.of(_paper("plane-sine", "pid_p_avic", 0.3))]  # fmt: skip
    one = run_suite(jobs, tmp_path / "one", executor="lockstep", workers=1, plots=False)
    assert "3 runs in 2 scenes stepped together" in capsys.readouterr().err
    monkeypatch.setattr(lx, "SPLIT_MIN", 2)
    two = run_suite(jobs, tmp_path / "two", executor="lockstep", workers=2, plots=False)
    err = capsys.readouterr().err
    assert "2 runs in 1 scene stepped together" in err  # the plane scene's two runs
    assert "1 run in 1 scene stepped together" in err  # then the slope's
    assert "1 run on the normal path (faults are not vectorised)" in err
    key = lambda r: (r["scenario"], r["controller"])  # noqa: E731
    rows_1, rows_2 = sorted(one.rows, key=key), sorted(two.rows, key=key)
    assert [r["status"] for r in rows_2] == [r["status"] for r in rows_1]
    assert {r["status"] for r in rows_2} == {"ok", "stopped"}
    assert max(r["true_peak_force"] for r in rows_2) > 5.0  # in contact
    for ra, rb in zip(rows_2, rows_1, strict=True):
        for k, v in rb.items():
            if k in ("wall_s", "run_dir"):
                continue
            if isinstance(v, float):
                assert ra[k] == pytest.approx(v, rel=1e-12, abs=1e-12, nan_ok=True), (key(rb), k)
            else:
                assert ra[k] == v, (key(rb), k)
    for r in rows_2:  # every run's folder written (by the pool's processes)
        assert (tmp_path / "two" / r["run_dir"] / "trace.parquet").is_file()


def test_split_keeps_scenes_whole_near_half() -> None:
    from avic.batch import Job
    from avic.batch.lockstep import SPLIT_MIN, split

    def jobs(counts: dict[str, int]) -> list:
        out = []
        for name, n in counts.items():
            s = _paper(name, "aic", 0.1)
            out += [Job.of(s.replace(name=f"{name}-{k}")) for k in range(n)]
        return list(enumerate(out))

    def sizes(calls: list) -> list[int]:
        return [len(c) for c in calls]

    # the paper suite's scenes: 8, 8, 8 and 24 runs -> the boundary at 24
    assert sizes(split(jobs({"plane-constant": 8, "slope-constant": 8,
                             "sinusoid-constant": 8, "complex-constant": 24}))) == [24, 24]  # fmt: skip
    # no boundary leaves each call a quarter: a split inside the big scene
    assert sizes(split(jobs({"plane-constant": 40, "slope-constant": 8}))) == [24, 24]
    assert sizes(split(jobs({"plane-constant": SPLIT_MIN - 1}))) == [SPLIT_MIN - 1]
    calls = split(jobs({"plane-constant": 5, "slope-constant": 6, "plane-sine": 7}))
    assert sorted(i for c in calls for i, _ in c) == list(range(18))  # every run once


# The row kernels repeat the scalar code's IEEE operations in its order (numpy's sin and cos
# equal libm's here): 1e-15 leaves room for a platform whose vector sin is an ulp apart.
ATOL_KERNEL = 1e-15


def test_surfaces_on_rows_equal_the_scalar_lookups() -> None:
    """_Surfaces.at against each surface's height_normal_at (the single run's lookup), for
    every wave-family kind, yawed and off-centre, and a freeform one (its per-run path)."""
    from avic.envs.arm.lockstep import _Surfaces

    cfgs = [PlaneSurface(z0=0.01), SlopeSurface(angle=-12.0, direction=40.0),
            SinusoidSurface(direction=-70.0, phase=30.0), ComplexSurface(direction=15.0),
            FreeformSurface()]  # fmt: skip
    rng = np.random.default_rng(3)
    for cfg in cfgs:
        surfs = [make_surface(cfg, (0.45, -0.05)), make_surface(cfg, (0.5, 0.1))]
        rows = _Surfaces([surfs[k % 2] for k in range(6)])
        x, y = rng.uniform(0.3, 0.7, 6), rng.uniform(-0.25, 0.25, 6)
        n = np.zeros((6, 3))
        h = rows.at(np.stack([x, y, rng.uniform(0.0, 0.2, 6)], axis=1), n)  # (z unused)
        for k in range(6):
            want = surfs[k % 2].height_normal_at(float(x[k]), float(y[k]))
            np.testing.assert_allclose([h[k], *n[k]], want, rtol=0, atol=ATOL_KERNEL,
                                       err_msg=cfg.KIND)  # fmt: skip
    # a broken table (a wave's phase lost) is caught
    bad = _Surfaces([make_surface(cfgs[2], (0.5, 0.0))])
    assert bad.rows is not None
    bad.rows.PH[:] = 0.0
    hb = bad.at(np.array([[0.52, 0.0, 0.1]]), np.zeros((1, 3)))
    assert abs(hb[0] - make_surface(cfgs[2], (0.5, 0.0)).height_normal_at(0.52, 0.0)[0]) > 1e-4


class _FakeSeg:
    """A segment's proxy inputs and outputs without a batch (for _ProxyRows)."""

    def __init__(self, proxies: list, rows: list[int]) -> None:
        n = len(proxies)
        self.proxy_list, self.rows = proxies, np.array(rows)
        self.C, self.B = np.zeros((n, 3)), np.zeros((n, 3))
        self.Rb = np.tile(np.eye(3).reshape(9), (n, 1))
        self.time = np.zeros(n)
        self.pos, self.quat = np.zeros((n, 3)), np.zeros((n, 4))
        self.fixed_parent = False  # True: Rb must not change after _ProxyRows is built

    def p_tool_geom(self):
        return self.C

    def p_parent(self):
        return self.B

    def R_parent(self):
        return self.Rb

    def set_proxy(self, pos, quat) -> None:
        self.pos[:], self.quat[:] = pos, quat


class _Pose:
    """An MjData/MjModel stand-in for ContactProxy.update: one body's pose, one geom's."""

    def __init__(self, p) -> None:
        nb = max(p.body_id, p.parent_id) + 1
        self.geom_xpos = np.zeros((p.tool_geom + 1, 3))
        self.xpos, self.xmat = np.zeros((nb, 3)), np.zeros((nb, 9))
        self.body_pos, self.body_quat = np.zeros((nb, 3)), np.zeros((nb, 4))
        self.time = 0.0


@pytest.mark.parametrize("fixed", [False, True, "identity"])
def test_proxies_on_rows_equal_each_runs_contact_proxy(fixed: bool | str) -> None:
    """_ProxyRows.update against ContactProxy.update (the single run's), step by step: two
    scenes (sinusoid, complex on a slope) with moving surface bodies, tilting (or, with
    ``fixed``, tilted once and read once by the rows, as a slide mount; "identity": not
    rotated at all, the rows' shortcut) and tools that sweep along and across the waves, one
    run stopped half way."""
    from avic.envs.arm.lockstep import _ProxyRows

    def rot(step: int, k: int) -> np.ndarray:
        if fixed == "identity":
            return np.eye(3)
        th = 0.05 + 0.01 * k if fixed else 0.02 * np.sin(0.1 * step + k)
        return np.array([[np.cos(th), 0.0, np.sin(th)], [0.0, 1.0, 0.0],
                         [-np.sin(th), 0.0, np.cos(th)]])  # fmt: skip

    segs, singles = [], []
    for name in ("sinusoid-constant", "complex-sine"):
        sc = build_scene(_paper(name, "aic", 0.1))
        assert sc.proxy is not None
        px = [copy.copy(sc.proxy) for _ in range(3)]
        for p in px:
            p.reset()
        segs.append(_FakeSeg(px, list(range(3 * len(segs), 3 * len(segs) + 3))))
        segs[-1].fixed_parent = bool(fixed)
        segs[-1].Rb[:] = [rot(0, k).reshape(9) for k in range(3)]
        singles.append([copy.copy(sc.proxy) for _ in range(3)])
    for row in singles:
        for p in row:
            p.reset()
    rows = _ProxyRows(segs)
    assert rows.fixed == bool(fixed)
    assert rows.ident == (fixed == "identity")
    rng = np.random.default_rng(7)
    live = np.ones(6, dtype=bool)
    for step in range(60):
        if step == 30:
            live[4] = False  # a stopped run is no longer moved
        for sg in segs:
            for k in range(3):
                R = rot(step, k)
                sg.Rb[k] = R.reshape(9)
                sg.B[k] = [0.5, 0.0, 0.3 + 1e-4 * np.sin(0.3 * step)]
                sg.C[k] = sg.B[k] + R @ [0.002 * step - 0.05 + 0.01 * k, 0.001 * step * k,
                                         0.0051 + 0.003 * rng.random()]  # fmt: skip
                sg.time[k] = 0.001 * step
        rows.update(live)
        for j, sg in enumerate(segs):
            for k in range(3):
                if not live[3 * j + k]:
                    continue
                p = singles[j][k]
                pose = _Pose(p)
                pose.geom_xpos[p.tool_geom] = sg.C[k]
                pose.xpos[p.parent_id], pose.xmat[p.parent_id] = sg.B[k], sg.Rb[k]
                pose.time = float(sg.time[k])
                p.update(pose, pose)
                where = f"step {step} row {3 * j + k}"
                np.testing.assert_allclose(sg.pos[k], pose.body_pos[p.body_id], rtol=0,
                                           atol=ATOL_KERNEL, err_msg=where)  # fmt: skip
                np.testing.assert_allclose(sg.quat[k], pose.body_quat[p.body_id], rtol=0,
                                           atol=ATOL_KERNEL, err_msg=where)  # fmt: skip
                assert rows.normal is not None
                np.testing.assert_allclose(rows.normal[3 * j + k], p.normal_world, rtol=0,
                                           atol=ATOL_KERNEL, err_msg=where)  # fmt: skip


# The executor's metrics against the process executor's, run by run: the traces agree to
# ATOL_FORCE (above), so every metric does to 1e-4 in its unit (N, N s, s, m, fractions:
# measured <= 3e-6 on these runs, the largest an overshoot of the force-change run).
ATOL_METRIC = 1e-4


def test_executor_equals_the_process_executor_on_every_paper_scenario(tmp_path) -> None:
    """``--executor lockstep`` against ``--executor local`` on each of the 12 arm paper
    scenarios (height fields included), the four arm controller kinds in turn."""
    import math

    from avic.batch import Job, run_suite

    kinds = ("aic", "avic", "pid_p_avic", "pid_p_anfis_avic")
    names: list[str] = []
    for job in make_jobs(paper_suite().override(level="arm")):
        if job.scenario.name not in names:
            names.append(job.scenario.name)
    assert len(names) == 12
    jobs = [Job.of(_paper(n, kinds[i % 4], 0.8)) for i, n in enumerate(names)]
    a = run_suite(jobs, tmp_path / "lock", executor="lockstep", plots=False)
    b = run_suite(jobs, tmp_path / "local", executor="local", workers=1, plots=False)
    key = lambda r: (r["scenario"], r["controller"])  # noqa: E731
    rows_a, rows_b = sorted(a.rows, key=key), sorted(b.rows, key=key)
    assert [key(r) for r in rows_a] == [key(r) for r in rows_b]
    assert {r["status"] for r in rows_b} == {"ok"}
    for ra, rb in zip(rows_a, rows_b, strict=True):
        for k, v in rb.items():
            if k in ("wall_s", "run_dir"):
                continue
            w = ra[k]
            if isinstance(v, float) and isinstance(w, float):
                if not (math.isnan(v) and math.isnan(w)):
                    assert w == pytest.approx(v, rel=0, abs=ATOL_METRIC), (key(rb), k)
            else:
                assert w == v, (key(rb), k)


def test_the_guard_equals_measuring_every_pair() -> None:
    """The guard skips the link-surface pairs the single run's pre-check places beyond the
    margin (its bounds: tests/test_guard_precheck.py): on postures from the start to links on
    the surface its clearance and collision switch equal measuring every pair; a stopped run
    (from the seventh trial, the one measuring would bring nearest) is not measured."""
    import mujoco
    from avic.envs.arm.lockstep import GUARD_MARGIN, _build_controllers, _Lockstep

    scns = [_paper("plane-constant", "aic", 0.1), _paper("plane-constant", "avic", 0.1),
            _paper("complex-constant", "avic", 0.1), _paper("complex-constant", "aic", 0.1)]  # fmt: skip
    plane, cplx = build_scene(scns[0]), build_scene(scns[2])
    eng = _Lockstep(scns, _build_controllers(scns), [plane, plane, cplx, cplx], 1)
    assert [len(sg.rows) for sg in eng.segments] == [2, 2]
    rng = np.random.default_rng(11)
    seen_near = seen_far = seen_stopped = 0
    for sg in eng.segments:
        home = sg.qpos[0, :7].copy()
        model = sg._gmodel
        for trial in range(12):
            n = len(sg.rows)
            spread = 0.15 * trial  # from the start posture to links far down
            sg.qpos[:, :7] = home + rng.normal(0.0, spread, (n, 7))
            sg.batch.forward()
            nears = []
            for k in range(n):
                d = mujoco.MjData(model)
                d.qpos[:] = sg.qpos[k]
                mujoco.mj_kinematics(model, d)
                near = GUARD_MARGIN
                for g in sg.link_geoms:
                    for s in sg.guard_geoms:
                        near = min(near, mujoco.mj_geomDistance(model, d, g, s, GUARD_MARGIN, None))
                nears.append(near)
            active = np.ones(eng.N, dtype=bool)
            if trial >= 6:  # the run that measuring would bring nearest has stopped
                k_stop = int(np.argmin(np.array(nears) - sg.clearance))
                active[sg.a + k_stop] = False
                seen_stopped += nears[k_stop] < sg.clearance[k_stop]
            want_clear, want_on = [], []
            for k, near in enumerate(nears):
                if not active[sg.a + k]:  # stopped: not measured, as it was
                    want_clear.append(float(sg.clearance[k]))
                    want_on.append(bool(sg.links_on[k]))
                    continue
                seen_near += near < GUARD_MARGIN
                seen_far += near == GUARD_MARGIN
                want_clear.append(min(float(sg.clearance[k]), near))
                want_on.append(bool(sg.links_on[k]) or near < GUARD_MARGIN)
            sg.guard(active, 0.0)
            np.testing.assert_array_equal(sg.clearance, want_clear)
            assert sg.links_on.tolist() == want_on
    assert seen_near  # both branches
    assert seen_far
    assert seen_stopped  # a stopped run that measuring would have changed


def test_ik_rows_equal_diffik_including_near_singular_postures() -> None:
    """_IKRows (Pinocchio per row, the step on rows) against DiffIK.step_fast (the single
    run's IK) on random postures, a quarter with the elbow stretched and a quarter with the
    wrist near its singularity (LeanDLS's damped path, which the rows hand to LeanDLS
    itself), targets a few mm and degrees off; at 1 ms and at 20 ms (the speed limits)."""
    import pinocchio as pin
    from avic.envs.arm.ik import DiffIK
    from avic.envs.arm.kinematics import ArmKinematics
    from avic.envs.arm.lockstep import _IKRows

    kin = ArmKinematics()
    ik = DiffIK(kin)
    rng = np.random.default_rng(1)
    n = 64
    Q = rng.uniform(kin.q_lower + 0.1, kin.q_upper - 0.1, (n, 7))
    Q[:16, 3] = kin.q_upper[3] - 0.02 - rng.uniform(0.0, 0.05, 16)  # elbow stretched
    Q[16:32, 5] = rng.uniform(-0.01, 0.05, 16)  # wrist
    for dt, fast in ((0.001, True), (0.02, True), (0.02, False)):
        rows = _IKRows(ik, dt, n)
        assert rows.fast_pin  # this Pinocchio: one computeFrameJacobian per run
        rows.fast_pin = fast  # (False: the three calls of the single run)
        A, X = rows.kinematics(Q)
        # the placements (R column-major, p) of each row: Pinocchio's, computed afresh
        ref = kin.model.createData()
        for k in range(n):
            pin.framesForwardKinematics(kin.model, ref, Q[k])
            M = ref.oMf[kin.fid_tool]
            np.testing.assert_allclose(X[k, :9], M.rotation.ravel(order="F"), rtol=0, atol=1e-14)
            np.testing.assert_allclose(X[k, 9:], M.translation, rtol=0, atol=1e-14)
        P = X[:, 9:] + rng.normal(0.0, 0.003, (n, 3))
        Z = X[:, 6:9] + rng.normal(0.0, 0.03, (n, 3))
        Z /= np.linalg.norm(Z, axis=1)[:, None]
        got = rows.advance(Q, A, X, P, Z)
        damped0 = ik.lean_stats[0]
        for k in range(n):
            ik.reset(Q[k])
            ik.step_fast(Q[k], *P[k].tolist(), *Z[k].tolist(), dt)
            # LU on rows against LeanDLS's Cholesky: rounding (~1e-16), amplified near a
            # singularity by the conditioning of the damped solve
            np.testing.assert_allclose(got[k], ik.q_cmd, rtol=0, atol=1e-12, err_msg=f"{dt} {k}")
        assert ik.lean_stats[0] - damped0 > 0  # the damped path was taken
        assert rows.dls.damped > 0  # and the rows handed those to LeanDLS


def test_a_second_call_on_the_cached_scenes_is_the_first_bit_for_bit() -> None:
    """simulate_lockstep keeps its compiled scenes for the next call: a reused scene (its
    runs' resets restore what the last call changed: stiffness, proxy pose, collisions)
    gives the same traces as a new one; a stiffness change and a height field included."""
    from avic.envs.arm import lockstep as ls

    scns = [_paper("sinusoid-constant", "avic", 0.6),
            _paper("stiffness-change-constant", "pid_p_avic", 0.8)]  # fmt: skip
    ls._SCENES.clear()
    a = simulate_lockstep(scns)
    assert len(ls._SCENES) == 2
    b = simulate_lockstep(scns)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x.f_meas, y.f_meas)
        np.testing.assert_array_equal(x.q, y.q)


def test_a_segment_reports_a_run_whose_state_went_non_finite() -> None:
    """_Segment.check after a step: nothing while every state is finite; a run whose qpos
    went NaN is reported (by the caller's all-segments test or by the segment's own), the
    other run is not; a stopped (uncommanded) run is not reported."""
    import math

    from avic.envs.arm.lockstep import _build_controllers, _Lockstep

    scns = [_paper("plane-constant", "aic", 0.1), _paper("plane-constant", "avic", 0.1)]
    plane = build_scene(scns[0])
    eng = _Lockstep(scns, _build_controllers(scns), [plane, plane], 1)
    sg = eng.segments[0]
    u = np.array(sg.qpos[:, :7])
    sg.command(u, None)
    sg.step(1)
    assert sg.check(0.0, True) == []
    assert sg.check(0.0) == []
    sg.qpos[1, 0] = math.nan
    for q_finite in (False, None):
        out = sg.check(0.001, q_finite)
        assert [k for k, _ in out] == [1], out
        assert "simulation diverged at t = 0.001 s (NaN state)" in out[0][1]
    sg.command(u, np.array([True, False]))  # run 1 stopped: no longer commanded
    assert sg.check(0.002, False) == []


def test_a_failed_simulation_of_the_raw_batch_step_is_reported() -> None:
    """_Segment.step calls Batch.step's C function itself: its failure count and the batch's
    status give the failed runs (what Batch.step's wrapper raises), among the commanded ones
    only, reported by check; the call steps the commanded runs (ids as int32)."""
    from avic.envs.arm.lockstep import _build_controllers, _Lockstep

    scns = [_paper("plane-constant", "aic", 0.1) for _ in range(3)]
    plane = build_scene(scns[0])
    eng = _Lockstep(scns, _build_controllers(scns), [plane] * 3, 1)
    sg = eng.segments[0]
    assert sg._raw_step is not None  # the pinned bindings have it
    calls = []

    def fake(ids, nstep, stage):
        calls.append((None if ids is None else (ids.dtype, ids.tolist()), nstep, stage))
        return 1

    sg._raw_step, sg._status = fake, np.array([0, 0, 2], dtype=np.int32)
    u = np.array(sg.qpos[:, :7])
    sg.command(u, None)
    sg.step(1)
    assert sg.check(0.003, True) == [(2, "simulation diverged at t = 0.003 s (MuJoCo error)")]
    sg.command(u, np.array([True, False, True]))
    sg._status[:] = (0, 2, 0)  # a failure outside the commanded runs is not theirs
    sg.step(2)
    assert sg.check(0.004, True) == []
    assert calls == [(None, 1, 0), ((np.dtype(np.int32), [0, 2]), 2, 0)]


def test_a_sensor_the_rows_do_not_cover_runs_its_own_ftsensor() -> None:
    """A filtered, biased sensor (not the rows' noise-free, unfiltered kind) is each run's own
    FTSensor: its runs equal their single runs (force and torque in world axes included)."""
    scns = []
    for name, kind in (("plane-constant", "aic"), ("sinusoid-constant", "pid_p_avic")):
        s = _paper(name, kind, 0.3)
        sensor = s.arm.sensor.replace(filter_coefficient=0.5, bias_torque=(0.0, 0.01, 0.0))
        scns.append(s.replace(arm=s.arm.replace(sensor=sensor)))
    for a, b in zip(simulate_lockstep(scns), [simulate_arm(s) for s in scns], strict=True):
        assert len(a.f_meas) == len(b.f_meas)
        np.testing.assert_allclose(a.f_meas, b.f_meas, rtol=0, atol=ATOL_FORCE)
        np.testing.assert_allclose(a.f_sensor, b.f_sensor, rtol=0, atol=ATOL_FORCE)
        np.testing.assert_allclose(a.tau_sensor, b.tau_sensor, rtol=0, atol=ATOL_FORCE)


@pytest.mark.parametrize("scenes", [1, 2])
def test_a_sensor_gravity_off_the_world_z_axis_equals_the_single_run(scenes: int) -> None:
    """The compensation's general path (m Rᵀg by an einsum on the rotations, not the z-row
    product): a tilted gravity vector in the sensor's config, on one segment (the batch's
    live rotations) and on two (the gathered ones): each run equals its single run."""
    names = ["plane-constant", "slope-constant"][:scenes]
    scns = []
    for name in names:
        s = _paper(name, "pid_p_avic", 0.3)
        sensor = s.arm.sensor.replace(tool_mass=0.4, gravity=(0.5, -0.3, -9.8))
        scns.append(s.replace(arm=s.arm.replace(sensor=sensor)))
    for a, b in zip(simulate_lockstep(scns), [simulate_arm(s) for s in scns], strict=True):
        np.testing.assert_allclose(a.f_sensor, b.f_sensor, rtol=0, atol=ATOL_FORCE)
        np.testing.assert_allclose(a.tau_sensor, b.tau_sensor, rtol=0, atol=ATOL_FORCE)
        np.testing.assert_allclose(a.f_meas, b.f_meas, rtol=0, atol=ATOL_FORCE)
        assert np.ptp(a.f_sensor[:, 0]) > 0.0  # the readings move (a live comparison)


def test_force_and_torque_gathered_apart_give_the_same_runs() -> None:
    """Where the torque reading does not follow the force in sensordata, the engine gathers
    the two apart (each segment's ``FT`` None): the same traces as the one gather."""
    from avic.envs.arm.lockstep import _build_controllers, _Lockstep

    scns = [_paper("plane-constant", "aic", 0.2), _paper("slope-constant", "pid_p_avic", 0.2)]
    out = []
    for apart in (False, True):
        eng = _Lockstep(scns, _build_controllers(scns), [build_scene(s) for s in scns], 1)
        assert all(sg.FT is not None for sg in eng.segments)  # this robot's sensor order
        if apart:
            for sg in eng.segments:
                sg.FT = None
        out.append(eng.run())
    for a, b in zip(*out, strict=True):
        np.testing.assert_array_equal(a.f_sensor, b.f_sensor)  # the same copies, other calls
        np.testing.assert_array_equal(a.tau_sensor, b.tau_sensor)
        np.testing.assert_array_equal(a.f_meas, b.f_meas)
