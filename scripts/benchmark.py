"""Performance benchmark of avic-sim: every figure of docs/performance.md beside its target.

Usage::

    python scripts/benchmark.py [--json PATH] [--quick] [--no-ray] [--rounds N]
                                [--only SECTION,...] [--before REV[,REV...]]

Prints one table (figure, median, spread min–max, target, reached / not reached, the load
average while it was measured) and, with ``--json PATH``, writes every figure, its samples
and the environment atomically (``avic.core.io.write_json``). ``--quick`` shrinks every
workload to a smoke run (``tests/test_benchmark.py``): its figures are not comparable to
the targets. ``--only arm,memory`` runs some sections (names in ``SECTIONS``).

**The arm tick** (section ``arm``; the built-in ``arm-plane`` scene, 1 kHz physics, control
at 200 Hz and at 1 kHz; ``avic run arm-plane`` uses 1 kHz). The figures of record are
*ratios measured round by round*: each round runs the whole loop
(``simulate_arm(scn, scene=scene)``, setup and trace included, on a scene compiled once)
and then *bare* MuJoCo replaying the identical run: the same model and data, the run's
start state (``mj_setState``) and, per control tick, the controls the loop wrote and one
``mj_step(nstep)`` call, nothing else. The controls are recorded once per rate (an
untimed pass with ``mujoco.mj_step`` wrapped) and the replay is checked to end in the
run's final state bit for bit ("replay identical"). The order run/bare alternates every
round, so a drift of the machine's load lands in both. Per round, ratio = bare time / run
time on thread-CPU time (``time.thread_time``: what the process itself used, less
disturbed by the other jobs than wall time), the fraction of bare ``mj_step`` throughput
the loop keeps; the table shows the median and min–max over the rounds, the same ratio on
wall time in the note, and the real-time factors (simulated s / CPU s; wall in the note).
Several runs of each kind warm up first. Each code version runs in its own worker process
(``--worker``); ``--before REV`` adds a worker on the code of a git revision (its
``avic`` package assembled from ``git archive`` in a temporary folder, checked to be the
one imported), interleaved with the current code round by round: the "before and after"
table of one invocation, and with several revisions, what each change bought.
``floor_ratio_*`` (measured only, the current code's worker) is bare over the *floor probe*
in the same rounds, on the other side of the replay: the replay plus the least per-tick
work of the law in pure Python with Pinocchio (``ArmWorkload.floor_of``), the ceiling a
``bare_ratio_*`` of this machine can reach; ``floor_ik_ratio_*`` the same probe with the
law's exact IK step (``DiffIK.step_fast``) in place of its one damped solve,
``floor_ctl_ratio_*`` that with the run's controller stepped on the run's own forces.

Other sections: ``stations`` (time per tick by station, ``LoopProfile``: informational,
wall clock), ``rerun`` (recording to an .rrd over not), ``oned`` (the 1-D paper suite),
``anfis`` (scripts/bench_anfis.py), ``batch`` (1-D batches on 1 and 2 workers, Ray's
overhead), ``memory`` (peak RSS of child processes: ``mem_arm_run_mb`` is ``avic run
arm-plane --no-plots``, ``ru_maxrss`` of the child through ``os.wait4``), ``trace`` (trace
size per simulated minute). Further sections come from ``scripts/bench_batch.py`` when it
exists: its ``SECTIONS`` (a list of ``(name, function(opts) -> {figure: record})``, records
made with ``opts.figure``) and ``TARGETS`` are added to this module's (``extra_sections``).

The machine has 2 cores shared with other jobs: the load average is printed beside every
timed figure and in the header; compare ratios, not absolute rates, between invocations.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import importlib.util
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
import tomllib
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = Path(__file__).resolve()
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

ARM_SCENE = "arm-plane"
ARM_RATES: tuple[tuple[str, float], ...] = (("200hz", 0.005), ("1khz", 0.001))
"""The arm's control rates: (label, control_dt [s])."""

FIGURE_KEYS = (
    "arm_rtf_200hz", "arm_rtf_1khz", "bare_rtf", "bare_ratio_200hz", "bare_ratio_1khz",
    "bare_ratio_full_200hz", "bare_ratio_full_1khz", "bare_ratio_lean_200hz",
    "bare_ratio_lean_1khz", "floor_ratio_200hz", "floor_ratio_1khz", "floor_ik_ratio_200hz", "floor_ik_ratio_1khz", "floor_ctl_ratio_200hz",
    "floor_ctl_ratio_1khz", "rerun_ratio", "oned_suite_s", "anfis_eval_us", "anfis_train_s", "batch_jobs_per_s_1",
    "batch_jobs_per_s_2", "batch_speedup", "ray_overhead_ms", "ray_init_s", "mem_arm_run_mb",
    "mem_compare_small_mb", "mem_compare_large_mb", "mem_growth_mb", "trace_mb_per_min",
)  # fmt: skip
"""This module's own figures, in table order (``tests/test_benchmark.py`` checks them all);
figures of extra sections follow them."""

# figure -> (unit, comparison, target); comparison ">=", "<=" or "" (measured only)
TARGETS: dict[str, tuple[str, str, float | None]] = {
    "arm_rtf_200hz": ("×", ">=", 60.0),
    "arm_rtf_1khz": ("×", ">=", 30.0),
    "bare_rtf": ("×", "", None),
    "bare_ratio_200hz": ("", ">=", 0.6),
    "bare_ratio_1khz": ("", ">=", 0.27),
    "bare_ratio_full_200hz": ("", ">=", 0.6),
    "bare_ratio_full_1khz": ("", ">=", 0.27),
    "bare_ratio_lean_200hz": ("", "", None),
    "bare_ratio_lean_1khz": ("", "", None),
    "floor_ratio_200hz": ("", "", None),
    "floor_ratio_1khz": ("", "", None),
    "floor_ik_ratio_200hz": ("", "", None),
    "floor_ik_ratio_1khz": ("", "", None),
    "floor_ctl_ratio_200hz": ("", "", None),
    "floor_ctl_ratio_1khz": ("", "", None),
    "rerun_ratio": ("", ">=", 0.5),
    "oned_suite_s": ("s", "<=", 5.0),
    "anfis_eval_us": ("µs", "<=", 10.0),
    "anfis_train_s": ("s", "<=", 10.0),
    "batch_jobs_per_s_1": ("runs/s", "", None),
    "batch_jobs_per_s_2": ("runs/s", "", None),
    "batch_speedup": ("×", ">=", 1.8),
    "ray_overhead_ms": ("ms", "", None),
    "ray_init_s": ("s", "", None),
    "mem_arm_run_mb": ("MB", "<=", 250.0),
    "mem_compare_small_mb": ("MB", "", None),
    "mem_compare_large_mb": ("MB", "", None),
    "mem_growth_mb": ("MB", "<=", 10.0),
    "trace_mb_per_min": ("MB/min", "<=", 1.0),
}


# ----------------------------------------------------------------------------------------
# helpers


def load_average() -> float:
    """The 1-minute load average (``os.getloadavg``)."""
    return float(os.getloadavg()[0])


def figure(
    samples: list[float] | float | None, key: str, note: str = "",
    load: list[float] | None = None,
) -> dict[str, Any]:  # fmt: skip
    """A figure record: median, min, max of ``samples``, its target (``TARGETS[key]``),
    whether reached, and the load average [min, max] while it was measured (default: now)."""
    unit, op, target = TARGETS[key]
    if samples is None:
        vals: list[float] = []
    elif isinstance(samples, list):
        vals = [float(v) for v in samples]
    else:
        vals = [float(samples)]
    med = statistics.median(vals) if vals else None
    reached = None
    if med is not None and target is not None:
        reached = med >= target if op == ">=" else med <= target
    loads = load if load else [load_average()]
    return {
        "median": med,
        "min": min(vals) if vals else None,
        "max": max(vals) if vals else None,
        "samples": vals,
        "unit": unit,
        "target": target,
        "op": op,
        "reached": reached,
        "note": note,
        "load": [min(loads), max(loads)],
    }


def timed(fn: Callable[[], Any]) -> tuple[float, Any]:
    """(wall seconds, result) of ``fn()``."""
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def timed2(fn: Callable[[], Any]) -> tuple[float, float]:
    """(wall seconds, thread-CPU seconds) of ``fn()``."""
    w0, c0 = time.perf_counter(), time.thread_time()
    fn()
    return time.perf_counter() - w0, time.thread_time() - c0


def arm_scenario(control_dt: float, duration: float, controller: str | None = None) -> Any:
    """The benchmark's arm scenario (``arm-plane``) at ``control_dt`` [s]."""
    from avic.scenario import arm_scenarios

    scn = arm_scenarios()[ARM_SCENE]
    scn = scn.replace(duration=duration, arm=scn.arm.replace(control_dt=control_dt))
    return scn.with_controller(controller) if controller else scn


@dataclass(frozen=True)
class Options:
    """What every section is given: the run's size, and :func:`figure` for its records."""

    quick: bool = False
    repeats: int = 7
    rounds: int = 21
    ray: bool = True
    before: tuple[str, ...] = ()
    figure: Callable[..., dict[str, Any]] = field(default=figure, repr=False)


# ----------------------------------------------------------------------------------------
# the arm tick: the loop and bare MuJoCo replaying it, interleaved round by round


@functools.cache
def _timer_slot() -> Any:
    """libmujoco's ``mjcb_time`` (the bindings' clock, read ~30 times a ``mj_step``) as a
    ``ctypes.c_void_p``, or ``None``: ``avic.envs.arm.run.mujoco_timer_slot``'s lookup, kept
    here for the older revisions' workers."""
    import ctypes
    import glob

    import mujoco

    noload = getattr(os, "RTLD_NOLOAD", None)
    if noload is None:
        return None
    for path in sorted(glob.glob(os.path.join(os.path.dirname(mujoco.__file__), "libmujoco*"))):
        try:
            lib = ctypes.CDLL(path, mode=noload | getattr(os, "RTLD_LOCAL", 0))
            return ctypes.c_void_p.in_dll(lib, "mjcb_time")
        except (OSError, ValueError):
            continue
    return None


class ArmWorkload:
    """The arm runs of one code version (in a worker process): per control rate a compiled
    scene, the scenario, and the recorded controls of its run for the bare replay."""

    def __init__(self, duration: float, warmup: int) -> None:
        import mujoco
        from avic.envs.arm.run import build_scene

        self.duration = duration
        self.spec = mujoco.mjtState.mjSTATE_INTEGRATION
        self.cases: dict[str, dict[str, Any]] = {}
        for label, control_dt in ARM_RATES:
            scn = arm_scenario(control_dt, duration)
            scene = build_scene(scn)
            case = {"scn": scn, "scene": scene}
            self.cases[label] = case
            self._record(case)
            for _ in range(warmup):
                self.run(label)
                self.replay(label)

    def _state(self, scene: Any) -> Any:
        import mujoco
        import numpy as np

        s = np.empty(mujoco.mj_stateSize(scene.model, self.spec))
        mujoco.mj_getState(scene.model, scene.data, s, self.spec)
        return s

    def _record(self, case: dict[str, Any]) -> None:
        """Run once with ``mujoco.mj_step`` wrapped: the start state and, per call, the
        controls and ``nstep``; then replay and compare the final states."""
        import mujoco
        import numpy as np
        from avic.envs.arm.run import simulate_arm

        scene = case["scene"]
        model = scene.model
        real = mujoco.mj_step
        arm = case["scn"].arm
        n_sub = round(arm.control_dt / arm.physics_dt)
        start: list[Any] = []
        ctrls: list[Any] = []
        nsteps: list[int] = []

        def recording(m: Any, d: Any, nstep: int = 1) -> None:
            if m is model:
                if not start:
                    start.append(self._state(scene))
                if (nstep == 1 and nsteps and nsteps[-1] == n_sub - 1
                        and np.array_equal(ctrls[-1], d.ctrl)):  # fmt: skip
                    # a tick the loop steps in two calls (its last substep with the F/T
                    # sensor, ArmEnv._split) is one call of bare MuJoCo (the same steps)
                    nsteps[-1] += 1
                else:
                    ctrls.append(d.ctrl.copy())
                    nsteps.append(int(nstep))
            real(m, d, nstep)

        mujoco.mj_step = recording
        try:
            tr = simulate_arm(case["scn"], scene=scene)
        finally:
            mujoco.mj_step = real
        if tr.stop_reason:
            raise RuntimeError(f"{ARM_SCENE} stopped: {tr.stop_reason}")
        if not start:
            raise RuntimeError("the loop made no mujoco.mj_step call the recorder could see")
        end = self._state(scene)
        # the collision filter the run had (the loop sets it per run and restores it after)
        case["links_off"] = bool(getattr(tr, "arm_clearance", None) is not None
                                 and getattr(scene, "link_geoms", ()))  # fmt: skip
        case.update(start=start[0], ctrls=ctrls, nsteps=nsteps, steps=sum(nsteps))
        # what the run's controller saw and returned per tick (record_every = 1), for the
        # floor probe with the controller
        case["ctl_io"] = (tr.fd_raw.tolist(), tr.f_meas.tolist(), tr.e_hat.tolist())
        self.replay_of(case)
        case["replay_diff"] = float(np.max(np.abs(self._state(scene) - end)))
        case["replay_full_diff"] = None
        if case["links_off"]:
            self.replay_of(case, full=True)
            case["replay_full_diff"] = float(np.max(np.abs(self._state(scene) - end)))
        case["ticks"] = len(ctrls)

    def replay_of(self, case: dict[str, Any], full: bool = False, lean: bool = False) -> None:
        """Bare MuJoCo: the recorded run again, controls and ``mj_step`` only, on the model
        as the run had it (the arm's links out of collisions) or, ``full``, as compiled.
        ``lean``: the physics as lean as the loop's: MuJoCo's profiling timer off
        (``mjcb_time`` NULL, as ``simulate_arm`` runs: ``_timer_slot``) and each call's steps
        but its last with the F/T sensor's stage off (as the loop steps a tick:
        ``ArmEnv._split``)."""
        import mujoco

        scene = case["scene"]
        m, d = scene.model, scene.data
        if case.get("links_off"):
            scene.set_link_collision(full)
        mujoco.mj_setState(m, d, case["start"], self.spec)
        timer = _timer_slot() if lean else None
        clock = timer.value if timer is not None else None
        if timer is not None:
            timer.value = None
        try:
            self._replay_steps(case, lean)
        finally:
            if timer is not None:
                timer.value = clock
        if case.get("links_off"):
            scene.set_link_collision(True)

    def _replay_steps(self, case: dict[str, Any], lean: bool) -> None:
        import mujoco

        m, d = case["scene"].model, case["scene"].data
        ctrl = d.ctrl
        step = mujoco.mj_step
        if lean:
            opt = m.opt
            f_on = opt.disableflags
            f_off = f_on | int(mujoco.mjtDisableBit.mjDSBL_SENSOR)
            for c, k in zip(case["ctrls"], case["nsteps"], strict=True):
                ctrl[:] = c
                if k > 1:
                    opt.disableflags = f_off
                    step(m, d, k - 1)
                    opt.disableflags = f_on
                    step(m, d, 1)
                else:
                    step(m, d, k)
        else:
            for c, k in zip(case["ctrls"], case["nsteps"], strict=True):
                ctrl[:] = c
                step(m, d, k)

    def replay(self, label: str, full: bool = False, lean: bool = False) -> None:
        self.replay_of(self.cases[label], full, lean)

    def _floor_setup(self, case: dict[str, Any]) -> None:
        """The floor probes' Pinocchio models, controller, scratch arrays and checks: they
        end in the run's final state bit for bit (they write the recorded controls), the
        floor's tool pose is the tool's, the controller probe's ê the run's."""
        import mujoco
        import numpy as np
        import pinocchio as pin
        from avic.controllers import build
        from avic.envs.arm.ik import DiffIK
        from avic.envs.arm.kinematics import ArmKinematics
        from avic.envs.arm.run import arm_controller_config, simulate_arm

        kin = ArmKinematics(case["scn"].arm.robot)
        scene = case["scene"]
        mujoco.mj_setState(scene.model, scene.data, case["start"], self.spec)
        p0, R0 = kin.tool_pose(scene.data.qpos[:7])  # the targets: the start's tool pose
        case["floor_kit"] = (
            kin.model, kin.data, kin.fid_tool, pin.ReferenceFrame.LOCAL, np.zeros((6, 6)),
            1e-8 * np.eye(6), np.zeros(6), np.zeros(6), np.zeros(7), np.zeros(7),
            tuple(p0.tolist()), tuple(R0[:, 2].tolist()),
        )  # fmt: skip
        robot = case["scn"].arm.robot
        ik = DiffIK(ArmKinematics(robot))
        controller = build(arm_controller_config(case["scn"]))
        case["law_kit"] = (ik, np.asarray(robot.kv, float) / np.asarray(robot.kp, float),
                           np.zeros(7), case["scn"].arm.control_dt, controller, [])  # fmt: skip
        # the e0 the run resets its controller with: one more run, its reset seen
        reset = controller.reset
        seen: dict[str, Any] = {}

        def seeing(**kw: Any) -> None:
            seen.update(kw)
            reset(**kw)

        controller.reset = seeing  # type: ignore[method-assign]
        try:
            simulate_arm(case["scn"], controller, scene=scene)
        finally:
            del controller.reset
        case["e0"] = float(seen["e0"])
        self.replay_of(case)
        end = self._state(scene)
        diff = 0.0
        for law in ("", "ik", "ctl"):
            self.floor_of(case, law)
            diff = max(diff, float(np.max(np.abs(self._state(scene) - end))))
        case["floor_diff"] = diff
        # the floor's own calls, one tick from the start: the tool pose at the start's q
        # (its Pinocchio data set to another posture first, so that stale placements show)
        pin.forwardKinematics(kin.model, kin.data, kin.q_home + 0.3)
        self.floor_of(dict(case, ctrls=case["ctrls"][:1], nsteps=case["nsteps"][:1]))
        H = kin.data.oMf[kin.fid_tool].homogeneous
        # (to 1e-12: forwardKinematics and computeJointJacobians are two kinematics passes)
        if not (np.allclose(H[:3, 3], p0, rtol=0, atol=1e-12)
                and np.allclose(H[:3, :3], R0, rtol=0, atol=1e-12)):  # fmt: skip
            raise RuntimeError("the floor probe's tool pose is not the tool's at its q")
        # the controller probe's ê against the run's (the same law on the same inputs)
        e_run, e_probe = case["ctl_io"][2], case["law_kit"][5]
        case["ctl_diff"] = max(abs(a - b) for a, b in zip(e_run, e_probe, strict=True))

    def floor_of(self, case: dict[str, Any], law: str = "") -> None:
        """The floor probe: the least a pure-Python tick of the law does, on the bare
        replay. Per control tick: Pinocchio's kinematics and joint Jacobians, the tool
        frame's Jacobian and its pose at the measured q (``computeFrameJacobian`` would be
        one call for the Jacobian, but it leaves the placements stale: the pose would need
        ``forwardKinematics`` besides, no cheaper), the position error in tool axes on floats, one damped solve (Gram matrix, damping,
        MuJoCo's Cholesky factor and solve, ``Jᵀx``), the new command ``q + dq``, then the
        recorded controls written and ``mj_step(nstep)`` as in the replay (so the physics
        is the replay's bit for bit: checked). No sensor, controller, surface, contact,
        recording, guard, limits, null space or singularity test.

        ``law="ik"``: instead of that solve, the law's own IK step, ``DiffIK.step_fast``
        with the servo command (null space, singularity test, speed and joint limits; its
        command into a scratch array), toward the start's tool pose: the floor with the
        exact IK the loop runs. ``law="ctl"``: that, and before it the run's controller
        stepped on the run's own desired and measured forces (its ê, the run's: checked,
        moves the IK target along z)."""
        import mujoco
        import numpy as np
        import pinocchio as pin

        scene = case["scene"]
        m, d = scene.model, scene.data
        pm, pd, fid, local, G, lam, rhs, x, dq, qn, (tx, ty, tz), (zx, zy, zz) = case["floor_kit"]
        if case.get("links_off"):
            scene.set_link_collision(False)
        mujoco.mj_setState(m, d, case["start"], self.spec)
        ctrl, q = d.ctrl, d.qpos[:7]
        step = mujoco.mj_step
        if law:
            ik, ff, cbuf, dt, controller, e_out = case["law_kit"]
            ik.reset(q)
            ik_step = ik.step_fast
            if law == "ik":
                for c, k in zip(case["ctrls"], case["nsteps"], strict=True):
                    ik_step(q, tx, ty, tz, zx, zy, zz, dt, cbuf, ff)
                    ctrl[:] = c
                    step(m, d, k)
            else:
                fd, fm, _ = case["ctl_io"]
                controller.reset(e0=case["e0"])
                ctl = controller.step
                e_out.clear()
                keep = e_out.append
                for c, k, f_d, f_m in zip(case["ctrls"], case["nsteps"], fd, fm, strict=True):
                    e = ctl(f_d, f_m)
                    keep(e)
                    ik_step(q, tx, ty, tz - e, zx, zy, zz, dt, cbuf, ff)
                    ctrl[:] = c
                    step(m, d, k)
            if case.get("links_off"):
                scene.set_link_collision(True)
            return
        kinematics, jac, place = (pin.computeJointJacobians, pin.getFrameJacobian,
                                  pin.updateFramePlacement)  # fmt: skip
        gram, fac, sol, jtx = (mujoco.mju_mulMatMatT, mujoco.mju_cholFactor,
                               mujoco.mju_cholSolve, mujoco.mju_mulMatTVec)  # fmt: skip
        add = np.add
        for c, k in zip(case["ctrls"], case["nsteps"], strict=True):
            kinematics(pm, pd, q)
            J = jac(pm, pd, fid, local)
            (r00, r01, r02, p0), (r10, r11, r12, p1), (r20, r21, r22, p2), _ = place(
                pm, pd, fid
            ).homogeneous.tolist()
            ex, ey, ez = tx - p0, ty - p1, tz - p2
            rhs[:3] = (r00 * ex + r10 * ey + r20 * ez, r01 * ex + r11 * ey + r21 * ez,
                       r02 * ex + r12 * ey + r22 * ez)  # fmt: skip
            gram(G, J, J)
            add(G, lam, out=G)
            fac(G, 1e-300)
            sol(x, G, rhs)
            jtx(dq, J, x)
            add(q, dq, out=qn)
            ctrl[:] = c
            step(m, d, k)
        if case.get("links_off"):
            scene.set_link_collision(True)

    def floor(self, label: str, law: str = "") -> None:
        case = self.cases[label]
        if "floor_kit" not in case:
            self._floor_setup(case)
        self.floor_of(case, law)

    def run(self, label: str) -> None:
        from avic.envs.arm.run import simulate_arm

        case = self.cases[label]
        simulate_arm(case["scn"], scene=case["scene"])

    def describe(self) -> dict[str, Any]:
        import avic

        out: dict[str, Any] = {"avic_file": str(Path(avic.__file__)), "cases": {}}
        for label, case in self.cases.items():
            m = case["scene"].model
            out["cases"][label] = {
                "ticks": case["ticks"], "physics_steps": case["steps"],
                "replay_diff": case["replay_diff"], "links_off": case["links_off"],
                "replay_full_diff": case["replay_full_diff"],
                "model": {"id": id(m), "nq": int(m.nq), "nv": int(m.nv), "ngeom": int(m.ngeom),
                          "nbody": int(m.nbody)},
            }  # fmt: skip
        return out

    def round(self, k: int, floor: bool = False) -> dict[str, Any]:
        """One round: per rate the run and its bare replay (order alternating with ``k``)
        and, with ``floor``, the floor probe on the other side of the replay."""
        out: dict[str, Any] = {}
        for label in self.cases:
            if floor and "floor_kit" not in self.cases[label]:
                self._floor_setup(self.cases[label])
            probe = (lambda label=label: self.floor(label)) if floor else (lambda: None)
            probe_ik = (lambda label=label: self.floor(label, "ik")) if floor else (lambda: None)
            probe_ctl = (lambda label=label: self.floor(label, "ctl")) if floor else (lambda: None)
            if k % 2 == 0:
                run = timed2(lambda label=label: self.run(label))
                bare = timed2(lambda label=label: self.replay(label))
                flo = timed2(probe)
                law = timed2(probe_ik)
                lac = timed2(probe_ctl)
            else:
                lac = timed2(probe_ctl)
                law = timed2(probe_ik)
                flo = timed2(probe)
                bare = timed2(lambda label=label: self.replay(label))
                run = timed2(lambda label=label: self.run(label))
            out[label] = {"run_wall": run[0], "run_cpu": run[1], "bare_wall": bare[0],
                          "bare_cpu": bare[1], "load": load_average()}  # fmt: skip
            if floor:
                out[label].update(floor_wall=flo[0], floor_cpu=flo[1], law_cpu=law[1],
                                  ctl_cpu=lac[1], floor_diff=self.cases[label]["floor_diff"],
                                  ctl_diff=self.cases[label]["ctl_diff"])  # fmt: skip
            # bare on the compiled model (every collision on): what the issue compared with
            full = (timed2(lambda label=label: self.replay(label, full=True))
                    if self.cases[label]["links_off"] else bare)  # fmt: skip
            out[label].update(full_wall=full[0], full_cpu=full[1])
            # bare as lean as the loop's physics (its timer off, its sensor split)
            lean = timed2(lambda label=label: self.replay(label, lean=True))
            out[label].update(lean_cpu=lean[1])
        return out

    def stations(self, runs: int) -> dict[str, Any]:
        """Time per tick by station (``LoopProfile``, wall clock) at each rate, and with the
        PID-P-ANFIS-AVIC controller at 200 Hz; {} if the code has no profile."""
        try:
            from avic.envs.arm.run import LoopProfile, simulate_arm
        except ImportError:
            return {}
        out: dict[str, Any] = {}
        for label, control_dt in (*ARM_RATES, ("200hz_anfis", 0.005)):
            ctl = "pid_p_anfis_avic" if label.endswith("anfis") else None
            scn = arm_scenario(control_dt, self.duration, ctl)
            scene = self.cases[label.split("_")[0]]["scene"]
            per = []
            for _ in range(runs):
                prof = LoopProfile()
                simulate_arm(scn, scene=scene, profile=prof)
                per.append(prof.per_tick_us())
            out[label] = {
                key: {"median": statistics.median(p[key] for p in per),
                      "min": min(p[key] for p in per), "max": max(p[key] for p in per)}
                for key in per[0]
            }  # fmt: skip
        return out


def worker_main(duration: float, warmup: int) -> int:
    """``--worker``: answer JSON commands on stdin, one line each (setup, round, stations,
    quit); prints go to stderr."""
    out = sys.stdout
    sys.stdout = sys.stderr
    work: ArmWorkload | None = None
    for line in sys.stdin:
        cmd = json.loads(line)
        try:
            if cmd["cmd"] == "setup":
                work = ArmWorkload(duration, warmup)
                reply: dict[str, Any] = work.describe()
            elif cmd["cmd"] == "quit":
                break
            elif work is None:
                raise RuntimeError("no setup")
            elif cmd["cmd"] == "round":
                reply = work.round(int(cmd["k"]), bool(cmd.get("floor", False)))
            elif cmd["cmd"] == "stations":
                reply = work.stations(int(cmd["runs"]))
            else:
                raise RuntimeError(f"unknown command {cmd!r}")
        except Exception as e:
            reply = {"error": f"{type(e).__name__}: {e}", "traceback": traceback.format_exc()}
        out.write(json.dumps(reply) + "\n")
        out.flush()
    return 0


def import_root(rev: str, tmp: Path) -> Path:
    """A folder from which ``import avic`` gives the code of git revision ``rev``: its tree
    from ``git archive``, the package folders linked as its pyproject maps them."""
    src = tmp / f"src-{rev}"
    src.mkdir(parents=True)
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev], capture_output=True,
                             check=True).stdout  # fmt: skip
    subprocess.run(["tar", "-x", "-C", str(src)], input=archive, check=True)
    mapping = tomllib.loads((src / "pyproject.toml").read_text())["tool"]["setuptools"][
        "package-dir"
    ]
    imp = tmp / f"imp-{rev}"
    pkg = imp / "avic"
    pkg.mkdir(parents=True)
    for entry in (src / mapping["avic"]).iterdir():
        (pkg / entry.name).symlink_to(entry)
    for name, folder in mapping.items():
        parts = name.split(".")[1:]
        if parts:
            link = pkg.joinpath(*parts)
            if not link.exists():
                link.symlink_to(src / folder)
    return imp


class Worker:
    """A worker process (``--worker``) on the current code or on ``import_root``."""

    def __init__(self, name: str, root: Path | None, duration: float, warmup: int) -> None:
        env = dict(os.environ)
        if root is not None:
            env["PYTHONPATH"] = os.pathsep.join(p for p in (str(root), env.get("PYTHONPATH")) if p)
        self.name, self.root = name, root
        self.proc = subprocess.Popen(
            [sys.executable, str(SCRIPT), "--worker", "--duration", repr(duration),
             "--warmup", str(warmup)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env, cwd=ROOT,
        )  # fmt: skip

    def ask(self, **cmd: Any) -> dict[str, Any]:
        assert self.proc.stdin is not None
        assert self.proc.stdout is not None
        self.proc.stdin.write(json.dumps(cmd) + "\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"worker {self.name} died (exit {self.proc.wait()})")
        reply = json.loads(line)
        if "error" in reply:
            raise RuntimeError(f"worker {self.name}: {reply['error']}\n{reply['traceback']}")
        return dict(reply)

    def close(self) -> None:
        with contextlib.suppress(Exception):
            assert self.proc.stdin is not None
            self.proc.stdin.write(json.dumps({"cmd": "quit"}) + "\n")
            self.proc.stdin.close()
        try:
            self.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


def _summary(rounds: list[dict[str, Any]], label: str, duration: float) -> dict[str, Any]:
    """Per-round ratios and real-time factors of one version at one rate."""
    rs = [r[label] for r in rounds]
    return {
        "ratio_cpu": [r["bare_cpu"] / r["run_cpu"] for r in rs],
        "ratio_wall": [r["bare_wall"] / r["run_wall"] for r in rs],
        "rtf_cpu": [duration / r["run_cpu"] for r in rs],
        "rtf_wall": [duration / r["run_wall"] for r in rs],
        "bare_rtf_cpu": [duration / r["bare_cpu"] for r in rs],
        "bare_rtf_wall": [duration / r["bare_wall"] for r in rs],
        "ratio_full_cpu": [r.get("full_cpu", r["bare_cpu"]) / r["run_cpu"] for r in rs],
        "bare_full_rtf_cpu": [duration / r.get("full_cpu", r["bare_cpu"]) for r in rs],
        "run_cpu_s": [r["run_cpu"] for r in rs],
        "load": [r["load"] for r in rs],
    }


def _med(v: list[float]) -> float:
    return statistics.median(v)


def _best(s: dict[str, Any], bare: str) -> float:
    """Best-of-rounds ratio: the fastest run over the fastest bare replay (the rounds the
    other jobs on the machine disturbed least)."""
    return max(s["rtf_cpu"]) / max(s[bare])


def bench_arm(opts: Options) -> tuple[dict[str, Any], dict[str, Any]]:
    """The arm's figures of record (see the module docstring) and, with ``opts.before``,
    the same measured on older revisions in the same rounds."""
    duration = 0.5 if opts.quick else 3.0
    rounds = opts.rounds
    warmup = 1 if opts.quick else 3
    with tempfile.TemporaryDirectory() as tmp:
        versions: list[tuple[str, Path | None]] = [("current", None)]
        versions += [(rev, import_root(rev, Path(tmp))) for rev in opts.before]
        workers = [Worker(name, root, duration, warmup) for name, root in versions]
        try:
            setup = {w.name: w.ask(cmd="setup") for w in workers}
            for w in workers[1:]:
                if not setup[w.name]["avic_file"].startswith(str(w.root)):
                    raise RuntimeError(f"{w.name}: imported {setup[w.name]['avic_file']}")
            results: dict[str, list[dict[str, Any]]] = {w.name: [] for w in workers}
            for k in range(rounds):
                for w in workers if k % 2 == 0 else workers[::-1]:
                    results[w.name].append(w.ask(cmd="round", k=k, floor=w is workers[0]))
            stations = workers[0].ask(cmd="stations", runs=2 if opts.quick else 3)
        finally:
            for w in workers:
                w.close()
    summ = {name: {label: _summary(results[name], label, duration) for label, _ in ARM_RATES}
            for name in results}  # fmt: skip
    cur = summ["current"]
    cases = setup["current"]["cases"]
    figs: dict[str, Any] = {}
    for label, _ in ARM_RATES:
        s = cur[label]
        same = "replay identical" if cases[label]["replay_diff"] == 0.0 else (
            f"replay differs by {cases[label]['replay_diff']:.2g}")  # fmt: skip
        figs[f"arm_rtf_{label}"] = figure(
            s["rtf_cpu"], f"arm_rtf_{label}",
            f"sim s / thread-CPU s, whole run; wall {_med(s['rtf_wall']):.1f}×", s["load"],
        )  # fmt: skip
        figs[f"bare_ratio_{label}"] = figure(
            s["ratio_cpu"], f"bare_ratio_{label}",
            f"bare/run thread-CPU per round ({rounds} rounds, {same}); best-of-rounds "
            f"{_best(s, 'bare_rtf_cpu'):.3f}; wall "
            f"{_med(s['ratio_wall']):.3f} ({min(s['ratio_wall']):.3f}–{max(s['ratio_wall']):.3f})",
            s["load"],
        )  # fmt: skip
        full = ("the same model" if not cases[label]["links_off"] else
                "replay identical" if cases[label]["replay_full_diff"] == 0.0 else
                f"replay differs by {cases[label]['replay_full_diff']:.2g}")  # fmt: skip
        figs[f"bare_ratio_full_{label}"] = figure(
            s["ratio_full_cpu"], f"bare_ratio_full_{label}",
            f"bare on the compiled model (arm links colliding; {full}) / run, thread-CPU; "
            f"best-of-rounds {_best(s, 'bare_full_rtf_cpu'):.3f}",
            s["load"],
        )  # fmt: skip
    for label, _ in ARM_RATES:
        rs = [r[label] for r in results["current"]]
        figs[f"bare_ratio_lean_{label}"] = figure(
            [r["lean_cpu"] / r["run_cpu"] for r in rs], f"bare_ratio_lean_{label}",
            "measured only: bare_ratio against a replay whose physics is as lean as the "
            "loop's (MuJoCo's profiling timer off, mjcb_time NULL, and the F/T sensor's stage "
            "on each tick's last substep only, ArmEnv._split; bare_ratio's replay reads the "
            "clock and computes the sensors on every substep, as plain mj_step does): the "
            "share of the ratio that is not the physics' own saving",
            [r["load"] for r in rs],
        )  # fmt: skip
        fr = [r["bare_cpu"] / r["floor_cpu"] for r in rs]
        diff = max(r["floor_diff"] for r in rs)
        same = "its physics the replay's bit for bit" if diff == 0.0 else (
            f"its final state differs from the replay's by {diff:.2g}")  # fmt: skip
        figs[f"floor_ratio_{label}"] = figure(
            fr, f"floor_ratio_{label}",
            "bare/floor probe thread-CPU per round, measured only: the least pure-Python tick "
            "of the law (Pinocchio kinematics, tool Jacobian and pose, one damped solve, the command; "
            f"ArmWorkload.floor_of), the ceiling of bare_ratio_{label} ({same}); wall "
            f"{_med([r['bare_wall'] / r['floor_wall'] for r in rs]):.3f}",
            [r["load"] for r in rs],
        )  # fmt: skip
        figs[f"floor_ik_ratio_{label}"] = figure(
            [r["bare_cpu"] / r["law_cpu"] for r in rs], f"floor_ik_ratio_{label}",
            "the floor probe with the law's own IK step (DiffIK.step_fast: null space, "
            "singularity test, limits, servo command) instead of its one damped solve: the "
            "ceiling with the exact IK and nothing else",
            [r["load"] for r in rs],
        )  # fmt: skip
        cd = max(r["ctl_diff"] for r in rs)
        same_e = "the run's bit for bit" if cd == 0.0 else f"off the run's by {cd:.2g} m"
        figs[f"floor_ctl_ratio_{label}"] = figure(
            [r["bare_cpu"] / r["ctl_cpu"] for r in rs], f"floor_ctl_ratio_{label}",
            "floor_ik's probe with the run's controller stepped on the run's own forces before "
            f"the IK (its ê {same_e}): "
            "the ceiling with the exact IK and the controller, without sensor, surface, contact, "
            "recording or guard",
            [r["load"] for r in rs],
        )  # fmt: skip
    b = cur["200hz"]
    figs["bare_rtf"] = figure(b["bare_rtf_cpu"], "bare_rtf",
                              f"mj_step replaying the 200 Hz run; wall {_med(b['bare_rtf_wall']):.0f}×",
                              b["load"])  # fmt: skip
    # per round: the current run's CPU time over each older version's, the same round
    speedup = {
        name: {label: [o / c for o, c in zip(summ[name][label]["run_cpu_s"],
                                             cur[label]["run_cpu_s"], strict=True)]
               for label, _ in ARM_RATES}
        for name in summ if name != "current"
    }  # fmt: skip
    extra = {
        "stations": stations,
        "scene": {label: c["model"] for label, c in cases.items()},
        "arm_cases": cases,
        "arm_duration_s": duration,
        "arm_rounds": rounds,
        "arm_versions": summ,
        "arm_speedup_vs": speedup,
    }
    return figs, extra


def before_after_table(extra: dict[str, Any]) -> str:
    """The arm figures of every version measured (``--before``), one row each: medians of
    the per-round figures (best of rounds in brackets: the fastest run over the fastest
    bare replay), the ratio to bare on the compiled model, and the current code's speedup
    over each, the same rounds."""
    summ = extra["arm_versions"]
    rows = [("version", "ratio 200 Hz", "ratio 1 kHz", "full-model ratio 200 Hz / 1 kHz",
             "RTF 200 Hz", "RTF 1 kHz", "bare RTF", "current faster by (200 Hz / 1 kHz)")]  # fmt: skip
    for name, s in summ.items():
        sp = extra["arm_speedup_vs"].get(name)
        a, b = s["200hz"], s["1khz"]
        rows.append((
            name,
            f"{_med(a['ratio_cpu']):.3f} [{_best(a, 'bare_rtf_cpu'):.3f}]",
            f"{_med(b['ratio_cpu']):.3f} [{_best(b, 'bare_rtf_cpu'):.3f}]",
            f"{_med(a['ratio_full_cpu']):.3f} [{_best(a, 'bare_full_rtf_cpu'):.3f}] / "
            f"{_med(b['ratio_full_cpu']):.3f} [{_best(b, 'bare_full_rtf_cpu'):.3f}]",
            f"{_med(a['rtf_cpu']):.1f}× [{max(a['rtf_cpu']):.1f}×]",
            f"{_med(b['rtf_cpu']):.1f}× [{max(b['rtf_cpu']):.1f}×]",
            f"{_med(a['bare_rtf_cpu']):.0f}×",
            "-" if sp is None else f"{_med(sp['200hz']):.2f}× / {_med(sp['1khz']):.2f}×",
        ))  # fmt: skip
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


_LAUNCHER = """
import os, subprocess, sys
p = subprocess.Popen(sys.argv[1:], stdout=subprocess.DEVNULL)
_, status, usage = os.wait4(p.pid, 0)
print(os.waitstatus_to_exitcode(status), usage.ru_maxrss)
"""


def child_maxrss_mb(args: list[str], cwd: Path) -> float:
    """Peak resident memory [MB] of a child process running ``args`` (``ru_maxrss``).

    Linux counts in ``ru_maxrss`` what a forked child held before its ``exec`` (the parent's
    pages), so the command is started by a small launcher process, not by this one.
    """
    proc = subprocess.run([sys.executable, "-c", _LAUNCHER, *args], cwd=cwd,
                          capture_output=True, text=True)  # fmt: skip
    fields = proc.stdout.split()
    if proc.returncode != 0 or len(fields) != 2 or fields[0] != "0":
        raise RuntimeError(f"{' '.join(args[-6:])} failed: {proc.stdout} {proc.stderr[-500:]}")
    return int(fields[1]) / 1024.0  # kB on Linux


def avic_cmd(*args: str) -> list[str]:
    """A command line running ``avic ARGS`` with this interpreter."""
    return [sys.executable, "-c", "import sys; from avic.cli import main; sys.exit(main())",
            *args]  # fmt: skip


# ----------------------------------------------------------------------------------------
# the other figures


def bench_rerun(quick: bool, repeats: int) -> dict[str, Any]:
    """The 200 Hz arm run recording to an .rrd file, over the same run without."""
    from avic.envs.arm.run import build_scene, simulate_arm
    from avic.recorder import RerunRecorder

    duration = 1.0 if quick else 3.0
    scn = arm_scenario(0.005, duration)
    scene = build_scene(scn)
    ratios = []
    with tempfile.TemporaryDirectory() as tmp:
        simulate_arm(scn, scene=scene)
        for k in range(max(2, repeats // 2)):
            w0, _ = timed(lambda: simulate_arm(scn, scene=scene))
            rec = RerunRecorder(f"save={tmp}/run{k}.rrd")
            w1, _ = timed(lambda rec=rec: simulate_arm(scn, scene=scene, observer=rec))
            ratios.append(w0 / w1)
    return {"rerun_ratio": figure(ratios, "rerun_ratio", "rate with / without, save=FILE")}


def bench_oned(quick: bool, repeats: int) -> dict[str, Any]:
    """Wall time of the 1-D paper suite: Figure 2 and Tables 2-7, every controller."""
    from avic.reproduce import run_fig2, run_tables

    def suite() -> None:
        run_fig2()
        run_tables(["pid_p_avic"] if quick else None)

    walls = [timed(suite)[0] for _ in range(1 if quick else max(3, repeats // 2))]
    note = "quick: Figure 2 + one controller" if quick else "Figure 2 + Tables 2-7, 4 controllers"
    return {"oned_suite_s": figure(walls, "oned_suite_s", note)}


def bench_anfis(quick: bool, repeats: int) -> dict[str, Any]:
    """scripts/bench_anfis.py's one-sample evaluation and training figures."""
    spec = importlib.util.spec_from_file_location(
        "bench_anfis", ROOT / "scripts" / "bench_anfis.py"
    )
    assert spec is not None
    assert spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    if quick:
        mod.N_BLOCKS, mod.N_EPOCHS = 20, 2
    from avic.anfis import TrainConfig, train

    init, X, y = mod._model_and_data()
    model, _ = train(init, X, y, TrainConfig(epochs=5 if not quick else 1))
    ev = mod.bench_evaluate(model)["evaluate"]
    tr = mod.bench_train(init, X, y, 1 if quick else max(3, repeats // 2))
    f_ev = figure(ev["median_us"], "anfis_eval_us", "7×7 Gaussian, evaluate(x1, x2)")
    f_ev.update(min=ev["q1_us"], max=ev["q3_us"], spread="IQR")
    note = f"{mod.N_TRAIN} samples × {mod.N_EPOCHS} epochs"
    return {"anfis_eval_us": f_ev, "anfis_train_s": figure(tr["all_s"], "anfis_train_s", note)}


def bench_batch(quick: bool, ray: bool) -> dict[str, Any]:
    """Batch throughput with 1 and 2 local workers, and the Ray executor's overhead."""
    import dataclasses

    from avic.batch import make_jobs, paper_suite, run_suite

    suite = paper_suite()
    if not quick:  # 4 seeds: 192 jobs, ~15 s on one worker, so the pool start is amortised
        suite = dataclasses.replace(suite, seeds=(0, 1, 2, 3))
    jobs = make_jobs(suite)
    if quick:
        jobs = jobs[:6]
    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmp:
        rate, walls = {}, {}
        for workers in (1, 2):
            res = run_suite(jobs, Path(tmp) / f"w{workers}", workers=workers, plots=False)
            if res.count("ok") != len(jobs):
                raise RuntimeError(f"batch with {workers} workers: {res.line()}")
            walls[workers] = res.wall
            rate[workers] = len(jobs) / res.wall
            out[f"batch_jobs_per_s_{workers}"] = figure(
                rate[workers], f"batch_jobs_per_s_{workers}", f"{len(jobs)} 1-D paper runs"
            )
        # the pool's start (forkserver, preloaded imports): two jobs on two workers, less one
        # job in this process
        w_pool = run_suite(jobs[:2], Path(tmp) / "start", workers=2, plots=False).wall
        w_one = run_suite(jobs[:1], Path(tmp) / "one", workers=1, plots=False).wall
        start = max(0.0, w_pool - w_one)
        steady = walls[1] / max(1e-9, walls[2] - start)
        out["batch_speedup"] = figure(
            rate[2] / rate[1], "batch_speedup",
            f"pool start ({start:.2f} s) included; without it {steady:.2f}×",
        )  # fmt: skip
        if not ray:
            out["ray_overhead_ms"] = figure(None, "ray_overhead_ms", "skipped (--no-ray)")
            out["ray_init_s"] = figure(None, "ray_init_s", "skipped (--no-ray)")
            return out
        try:
            import logging

            import ray as ray_mod
        except ImportError:
            out["ray_overhead_ms"] = figure(None, "ray_overhead_ms", "Ray not installed")
            out["ray_init_s"] = figure(None, "ray_init_s", "Ray not installed")
            return out
        n = min(len(jobs), 48) if not quick else 4
        sub = jobs[:n]
        owner = not ray_mod.is_initialized()  # an instance someone else started: use it
        try:
            t_init = None
            if owner:
                t_init, _ = timed(lambda: ray_mod.init(
                    num_cpus=1, include_dashboard=False, logging_level=logging.ERROR,
                    log_to_driver=False,
                ))  # fmt: skip
            run_suite(sub[:1], Path(tmp) / "ray_warm", executor="ray", workers=1, plots=False)
            walls_ray, walls_local = [], []
            for k in range(2):
                r = run_suite(sub, Path(tmp) / f"ray{k}", executor="ray", workers=1, plots=False)
                walls_ray.append(r.wall)
                r = run_suite(sub, Path(tmp) / f"loc{k}", workers=1, plots=False)
                walls_local.append(r.wall)
        except Exception as e:  # Ray is optional: a failure is reported, not fatal
            msg = f"failed: {type(e).__name__}: {e}"[:200]
            out["ray_overhead_ms"] = figure(None, "ray_overhead_ms", msg)
            out["ray_init_s"] = figure(None, "ray_init_s", msg)
            return out
        finally:
            if owner and ray_mod.is_initialized():
                ray_mod.shutdown()
        over = [(a - b) / n * 1e3 for a, b in zip(walls_ray, walls_local, strict=True)]
        out["ray_overhead_ms"] = figure(over, "ray_overhead_ms", f"{n} runs, 1 CPU, vs in-process")
        out["ray_init_s"] = figure(t_init, "ray_init_s", "ray.init, local instance"
                                   if owner else "an instance already running")  # fmt: skip
    return out


def bench_memory(quick: bool) -> dict[str, Any]:
    """Peak RSS of child processes: one arm run, and 1-D compares of two sizes (-j 1)."""
    from avic.scenario import all_scenarios, dumps

    small, large = (4, 20) if quick else (10, 200)
    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        arm_args = ["run", ARM_SCENE, "--out", str(d / "arm"), "--no-plots"]
        if quick:
            arm_args += ["--set", "duration=0.5"]
        out["mem_arm_run_mb"] = figure(child_maxrss_mb(avic_cmd(*arm_args), d), "mem_arm_run_mb",
                                       "avic run arm-plane --no-plots")  # fmt: skip
        scn = all_scenarios()["plane-constant"].replace(name="mem-plane", duration=0.5)
        (d / "mem-plane.toml").write_text(dumps(scn), encoding="utf-8")
        rss = {}
        for n_runs in (small, large):
            suite = d / f"suite{n_runs}.toml"
            seeds = ", ".join(str(s) for s in range(n_runs // 2))
            suite.write_text(f'name = "mem{n_runs}"\nscenarios = ["mem-plane.toml"]\n'
                             f'controllers = ["pid_p_avic", "aic"]\nlevels = ["1d"]\n'
                             f"seeds = [{seeds}]\n", encoding="utf-8")  # fmt: skip
            args = avic_cmd("compare", "--suite", str(suite), "-j", "1", "--no-plots", "--quiet",
                            "--out", str(d / f"cmp{n_runs}"))  # fmt: skip
            rss[n_runs] = child_maxrss_mb(args, d)
        note = "avic compare -j 1 --no-plots, 0.5 s 1-D runs"
        out["mem_compare_small_mb"] = figure(rss[small], "mem_compare_small_mb",
                                             f"{small} runs; {note}")  # fmt: skip
        out["mem_compare_large_mb"] = figure(rss[large], "mem_compare_large_mb",
                                             f"{large} runs; {note}")  # fmt: skip
        out["mem_growth_mb"] = figure(rss[large] - rss[small], "mem_growth_mb",
                                      f"{large} runs less {small} runs")  # fmt: skip
    return out


def bench_trace_size(quick: bool) -> dict[str, Any]:
    """trace.parquet size of a 60 s arm-plane run at 200 Hz, per simulated minute."""
    from avic.runner import run, write_trace

    duration = 6.0 if quick else 60.0
    res = run(arm_scenario(0.005, duration))
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "trace.parquet"
        write_trace(p, res.trace)
        mb = p.stat().st_size / 1e6
    return {"trace_mb_per_min": figure(mb * 60.0 / duration, "trace_mb_per_min",
                                       f"{len(res.trace)} rows, {duration:g} s at 200 Hz")}  # fmt: skip


# ----------------------------------------------------------------------------------------
# sections


Section = tuple[str, Callable[[Options], dict[str, Any]]]


def _arm_section(opts: Options) -> dict[str, Any]:
    figs, extra = bench_arm(opts)
    _EXTRA.update(extra)
    return figs


_EXTRA: dict[str, Any] = {}  # what the arm section reports beside its figures

SECTIONS: list[Section] = [
    ("arm", _arm_section),
    ("rerun", lambda o: bench_rerun(o.quick, o.repeats)),
    ("oned", lambda o: bench_oned(o.quick, o.repeats)),
    ("anfis", lambda o: bench_anfis(o.quick, o.repeats)),
    ("batch", lambda o: bench_batch(o.quick, o.ray)),
    ("memory", lambda o: bench_memory(o.quick)),
    ("trace", lambda o: bench_trace_size(o.quick)),
]
"""This module's sections, in order: (name, function(opts) -> {figure key: record})."""


def extra_sections() -> list[Section]:
    """The sections of ``scripts/bench_batch.py`` and ``scripts/bench_lockstep.py`` (their
    ``SECTIONS``; their ``TARGETS`` are added to :data:`TARGETS`), of those that exist."""
    out: list[Section] = []
    for name in ("bench_batch", "bench_lockstep"):
        path = ROOT / "scripts" / f"{name}.py"
        if not path.exists():
            continue
        spec = importlib.util.spec_from_file_location(name, path)
        assert spec is not None
        assert spec.loader is not None
        mod = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = mod
        spec.loader.exec_module(mod)
        TARGETS.update(getattr(mod, "TARGETS", {}))
        out += list(getattr(mod, "SECTIONS", []))
    return out


def run_benchmark(
    quick: bool = False, repeats: int | None = None, ray: bool = True,
    rounds: int | None = None, only: tuple[str, ...] = (), before: tuple[str, ...] = (),
) -> dict[str, Any]:  # fmt: skip
    """Every figure (see the module docstring); ``{"figures": ..., "stations": ...,
    "scene": ..., "environment": ...}``."""
    import mujoco
    import numpy as np
    import pinocchio

    opts = Options(quick=quick, repeats=repeats or (2 if quick else 7),
                   rounds=rounds or (2 if quick else 21), ray=ray, before=before)  # fmt: skip
    sections = SECTIONS + extra_sections()
    names = [n for n, _ in sections]
    unknown = [n for n in only if n not in names]
    if unknown:
        raise SystemExit(f"unknown section(s) {unknown}; sections: {', '.join(names)}")
    load0 = load_average()
    t0 = time.perf_counter()
    _EXTRA.clear()
    figures: dict[str, Any] = {}
    for name, fn in sections:
        if not only or name in only:
            figures.update(fn(opts))
    ordered = {k: figures[k] for k in FIGURE_KEYS if k in figures}
    ordered.update({k: v for k, v in figures.items() if k not in ordered})
    missing = [k for k in FIGURE_KEYS if k not in figures]
    if missing and not only:
        raise RuntimeError(f"figures not measured: {missing}")
    return {
        "figures": ordered,
        "stations": _EXTRA.pop("stations", {}),
        "scene": _EXTRA.pop("scene", {}),
        "details": dict(_EXTRA),
        "quick": quick,
        "repeats": opts.repeats,
        "rounds": opts.rounds,
        "wall_s": time.perf_counter() - t0,
        "environment": {
            "python": platform.python_version(),
            "numpy": np.__version__,
            "mujoco": mujoco.__version__,
            "pinocchio": pinocchio.__version__,
            "cpus": os.cpu_count(),
            "openblas_threads": os.environ.get("OPENBLAS_NUM_THREADS", "default"),
            "load_average": [load0, load_average()],
        },
    }


# ----------------------------------------------------------------------------------------
# output


def _fmt(v: float | None) -> str:
    if v is None:
        return "-"
    a = abs(v)
    return f"{v:.3g}" if a < 100 else f"{v:.0f}"


def table(result: dict[str, Any]) -> str:
    """The figures as a plain-text table."""
    rows = [("figure", "median", "spread (min–max)", "target", "reached", "load", "note")]
    for key, f in result["figures"].items():
        unit = f" {f['unit']}" if f["unit"] else ""
        tgt = f"{f['op']} {_fmt(f['target'])}{unit}" if f["target"] is not None else "-"
        spread = f"{_fmt(f['min'])}–{_fmt(f['max'])}" if f["median"] is not None else "-"
        reached = {True: "reached", False: "NOT REACHED", None: "-"}[f["reached"]]
        lo, hi = f.get("load", [None, None])
        load = "-" if lo is None else f"{lo:.1f}" if abs(hi - lo) < 0.05 else f"{lo:.1f}–{hi:.1f}"
        rows.append((key, f"{_fmt(f['median'])}{unit}", spread, tgt, reached, load, f["note"]))
    for name, st in result["stations"].items():
        parts = ", ".join(f"{k} {v['median']:.1f}" for k, v in st.items())
        rows.append((f"stations {name} [µs/tick]", "", "", "", "", "", parts))
    n = len(rows[0]) - 1
    widths = [max(len(r[i]) for r in rows) for i in range(n)]
    lines = []
    for k, r in enumerate(rows):
        lines.append(
            "  ".join(c.ljust(w) for c, w in zip(r[:n], widths, strict=True)) + "  " + r[n]
        )
        if k == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    parser.add_argument(
        "--quick", action="store_true", help="short smoke run (figures not comparable)"
    )
    parser.add_argument(
        "--repeats",
        type=int,
        default=None,
        help="timed repeats of the other sections (default 7; quick 2)",
    )
    parser.add_argument("--rounds", type=int, default=None,
                        help="interleaved rounds of the arm section (default 21; quick 2)")  # fmt: skip
    parser.add_argument("--only", default="", help="comma-separated sections to run (default all)")
    parser.add_argument("--before", default="",
                        help="comma-separated git revisions measured beside the current code "
                        "in the arm section's rounds (e.g. main)")  # fmt: skip
    parser.add_argument("--no-ray", action="store_true", help="skip the Ray figures")
    parser.add_argument("--blas-threads", type=int, default=1,
                        help="OPENBLAS_NUM_THREADS (default 1, as bench_anfis; 0: leave it)")  # fmt: skip
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--duration", type=float, default=3.0, help=argparse.SUPPRESS)
    parser.add_argument("--warmup", type=int, default=3, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    for name in ("repeats", "rounds"):
        v = getattr(args, name)
        if v is not None and v < 1:
            parser.error(f"--{name} must be >= 1")
    if args.blas_threads > 0:
        for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
            os.environ[var] = str(args.blas_threads)
        with contextlib.suppress(ImportError):
            from threadpoolctl import threadpool_limits

            threadpool_limits(limits=args.blas_threads)
    if args.worker:
        return worker_main(args.duration, args.warmup)
    only = tuple(s for s in args.only.split(",") if s)
    before = tuple(s for s in args.before.split(",") if s)
    result = run_benchmark(quick=args.quick, repeats=args.repeats, ray=not args.no_ray,
                           rounds=args.rounds, only=only, before=before)  # fmt: skip
    env = result["environment"]
    print(
        f"avic-sim benchmark{' (quick: not comparable to the targets)' if args.quick else ''} — "
        f"Python {env['python']}, numpy {env['numpy']}, MuJoCo {env['mujoco']}, Pinocchio "
        f"{env['pinocchio']}, {env['cpus']} CPUs, load average {env['load_average'][0]:.2f} → "
        f"{env['load_average'][1]:.2f}, {result['repeats']} repeats, {result['rounds']} arm "
        f"rounds, {result['wall_s']:.0f} s"
    )
    print(table(result))
    if result["details"].get("arm_versions") and len(result["details"]["arm_versions"]) > 1:
        print("\narm tick, every version in the same interleaved rounds (medians, thread CPU):")
        print(before_after_table(result["details"]))
    if args.json is not None:
        from avic.core.io import write_json

        write_json(args.json, result)
        print(f"figures written to {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
