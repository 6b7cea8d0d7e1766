"""The arm loop as it was before the environment API (main at c4c17a0), frozen: the
reference of the benchmark's ``env_step_ratio_*`` figures (scripts/benchmark.py).

``simulate_fused(scn, scene)`` is the old ``simulate_arm(scn, scene=scene)`` (no observer,
no profile): the whole tick (sensor, surface, contact, controller, IK, record, physics) in
one function on local variables. ``simulate_arm`` now steps :class:`ArmEnv`, whose
``step()`` is what a Python user calls; the figure is the real-time factor through
``step()`` over this loop's. It uses the loop's helpers from ``avic.envs.arm.run``; when the
loop gains features this copy lacks, the benchmark says that the traces differ.
"""

# mypy: ignore-errors
from __future__ import annotations

import math
import time
from types import SimpleNamespace

import mujoco
import numpy as np
from avic.controllers import build
from avic.core.trace import Trace
from avic.envs.arm.contact import contact_force_world
from avic.envs.arm.faults import SensorFaults, surface_shift_at
from avic.envs.arm.ik import DiffIK
from avic.envs.arm.kinematics import ArmKinematics
from avic.envs.arm.mount import set_stiffness
from avic.envs.arm.run import (
    _CHUNK,
    ArmScene,
    LoopProfile,
    SurfaceEstimate,
    _diverged,
    _getter,
    _no_clock,
    _retract,
    _Rows,
    _start_posture,
    _tool_calibration,
    _truncate,
    arm_controller_config,
)
from avic.envs.arm.sensor import FTSensor, FTSensorConfig


def simulate_fused(scn, scene: ArmScene) -> Trace:
    """The pre-API ``simulate_arm(scn, scene=scene)``: the tick fused in one loop."""
    arm = scn.arm
    dt = arm.control_dt
    n_sub = round(dt / arm.physics_dt)
    n = round(scn.duration / dt)
    controller = build(arm_controller_config(scn))
    observer = None
    profile = None
    model, data = scene.model, scene.data
    from avic import robot_assets as ra

    robot = arm.robot
    ra.reset_home(model, data)
    kin = ArmKinematics(robot)
    ik = DiffIK(kin)

    # gravity compensation with the calibration the controller believes: the configured
    # tool mass and COM, or (unset) the tool identified from the model
    sensor_cfg: FTSensorConfig = arm.sensor.calibrated(*_tool_calibration(scene)).replace(
        seed=arm.sensor.seed + scn.seed
    )
    sensor = FTSensor(sensor_cfg)
    faults = arm.faults
    sensor_faults = SensorFaults(faults, dt) if faults.active else None
    shift_adr = int(model.jnt_qposadr[scene.mount.joint_id])

    # time profiles (sampled once)
    t_ctl = np.arange(n + 1) * dt  # (n+1,)
    fd_all = np.minimum(
        scn.force(t_ctl), arm.fd_limit
    )  # a desired force beyond the limit is capped
    ke_all = scn.stiffness(t_ctl)
    cx, cy = arm.surface_center
    xy_all = scn.path.xy(t_ctl) + np.array([cx, cy])  # (n+1, 2) world
    truth = scene.surface
    offset = scn.eta * arm.gap
    z_plane = arm.surface_height + scn.surface.z0
    est = SurfaceEstimate(truth, arm.estimate, offset, z_plane)

    # start: the tool `gap` above the true surface at the path start, along its normal
    x0, y0 = xy_all[0]
    z_true0 = float(truth.height(x0, y0))
    n_true0 = np.asarray(truth.normal(x0, y0), dtype=float).reshape(3)
    p_start = np.array([x0, y0, z_true0]) + arm.gap * n_true0
    p_est0, n_est0 = est.point_normal(x0, y0)
    q_start = _start_posture(kin, ik, np.asarray(robot.home), p_start, -n_est0)
    data.qpos[:7] = q_start
    data.qvel[:] = 0.0
    data.ctrl[:7] = q_start
    mujoco.mj_forward(model, data)
    ik.reset(q_start)
    e0 = float((p_start - p_est0) @ (-n_est0))  # ê: along −n̂ from the estimated surface
    controller.reset(e0=e0)
    set_stiffness(model, scene.mount, float(ke_all[0]))

    # preallocated trace
    every = arm.record_every
    m_rec = len(range(0, n, every))
    fields = tuple(getattr(controller, "RECORD_FIELDS", ()))
    cols = {name: np.zeros(m_rec) for name in
            ("t", "fd_raw", "fd_smooth", "f_meas", "f_true", "x", "x_e", "x_ref", "e_hat", "k_e")}  # fmt: skip
    contact = np.zeros(m_rec, dtype=bool)
    q_rec = np.zeros((m_rec, 7))
    p_tool = np.zeros((m_rec, 3))
    p_ref = np.zeros((m_rec, 3))
    n_rec = np.zeros((m_rec, 3))
    f_sens = np.zeros((m_rec, 3))
    tau_sens = np.zeros((m_rec, 3))
    age_rec = np.zeros(m_rec)
    f_con = np.zeros((m_rec, 3))
    ctl_rec = {name: np.zeros(m_rec) for name in fields}
    breaks = tuple(sorted(set(scn.force.breakpoints) | set(scn.stiffness.breakpoints)))
    trace = Trace(t=cols["t"], fd_raw=cols["fd_raw"], fd_smooth=cols["fd_smooth"],
                  f_meas=cols["f_meas"], f_true=cols["f_true"], x=cols["x"], x_e=cols["x_e"],
                  x_ref=cols["x_ref"], e_hat=cols["e_hat"], k_e=cols["k_e"], contact=contact,
                  controller=ctl_rec, q=q_rec, p_tool=p_tool, p_ref=p_ref, n_est=n_rec,
                  f_sensor=f_sens, tau_sensor=tau_sens, sensor_age=age_rec, f_contact=f_con,
                  breakpoints=breaks)  # fmt: skip

    # the targets along the whole path on the estimated surface, evaluated once: row i of
    # `inputs` is what tick i needs (f_d, k_e, the estimated point and normal at i + 1)
    p_s_all, n_s_all = est.points_normals(xy_all[:, 0], xy_all[:, 1])
    inputs = np.column_stack([fd_all[:n], ke_all[:n], p_s_all[1:], n_s_all[1:]])  # (n, 8)
    fd_mode = "field" if "fd_smooth" in fields else "attr" if hasattr(controller, "fd_smooth") else "raw"  # fmt: skip
    rec = _Rows(trace, fields, fd_mode, every, t_ctl, fd_all, ke_all, p_s_all, n_s_all,
                float(p_start[2]))  # fmt: skip
    ctx = _Loop(
        scn=scn, model=model, data=data, scene=scene, controller=controller, ik=ik,
        sensor=sensor, sensor_faults=sensor_faults, faults=faults, shift_adr=shift_adr,
        truth=truth, est=est, inputs=inputs, rec=rec, observer=observer, trace=trace,
        n=n, n_sub=n_sub, dt=dt, every=every, robot=robot, k0=float(ke_all[0]),
        z_tool0=float(p_start[2]),
        obs_every=max(1, round(0.1 / (dt * every))),
        get_ctl=_getter(fields + (("fd_smooth",) if fd_mode == "attr" else ())),
    )  # fmt: skip
    stop = _loop(ctx, profile)
    j = rec.flush()
    if stop:
        trace = _truncate(trace, j, stop)
    if observer is not None:
        if ctx.last_obs < j:
            observer.update(trace, ctx.last_obs, j)
        observer.finish(trace)
    return trace


class _Loop(SimpleNamespace):
    """What the loop functions need (set up by :func:`simulate_arm`)."""

    last_obs: int = 0


def _loop(c: _Loop, prof: LoopProfile | None = None) -> str:
    """The control loop (module docstring, steps 1-5); returns the stop reason ("" if none).

    Plain floats between the calls that must happen each tick; see docs/performance.md.
    With ``prof``, ``perf_counter`` marks the stations and their times add up in it (the
    same calls in the same order, so the same trace); otherwise the marks are a no-op.
    """
    from avic import robot_assets as ra

    clock = time.perf_counter if prof is not None else _no_clock
    t_phys = t_sens = t_surf = t_cont = t_ctl = t_ik = t_rec = 0.0
    t_start = clock()
    stop = ""
    ticks = 0

    model, data, controller, ik, sensor = c.model, c.data, c.controller, c.ik, c.sensor
    sensor_faults, faults, truth, est = c.sensor_faults, c.faults, c.truth, c.est
    arm = c.scn.arm
    n, n_sub, dt, every, z_tool0 = c.n, c.n_sub, c.dt, c.every, c.z_tool0
    rec, observer, trace, get_ctl = c.rec, c.observer, c.trace, c.get_ctl
    rows = rec.rows
    inputs = c.inputs
    scene = c.scene
    mount, tool_geom = scene.mount, scene.tool_geom
    surf_geoms = frozenset(scene.surface_geoms)
    a_f, a_t = scene.adr_force, scene.adr_torque
    sd = data.sensordata
    xmat_ft = data.site_xmat[scene.site_ft]  # views into MjData: always current
    xpos_tool = data.site_xpos[scene.site_tool]
    qpos7 = data.qpos[:7]
    qpos = data.qpos
    ctrl7 = data.ctrl[:7]
    warn = data.warning.number
    ff = np.asarray(c.robot.kv, dtype=float) / np.asarray(c.robot.kp, dtype=float)
    cbuf = np.zeros(6)
    truth_hn = truth.height_normal_at
    ctl_step = controller.step
    ik_step = ik.step_fast
    update = sensor.update_values
    mj_step = mujoco.mj_step if scene.proxy is None else scene.proxy.step
    plane_est = est.kind == "plane"
    offset = est.offset
    zest_plane = est.z_plane - offset * 1.0
    force_limit = arm.force_limit
    sensor_timeout = arm.sensor_timeout
    t_fresh = 0.0  # time of the last fresh, finite sensor sample [s]
    obs_every = c.obs_every
    shifting = bool(faults.surface_shift)
    shift_now = 0.0
    k_prev = c.k0
    f_last_good = 0.0
    j = 0  # rows recorded
    blk_end = 0
    blk: list = []
    blk0 = 0
    for i in range(n):
        ticks += 1
        if i == blk_end:  # the per-tick inputs as floats, a chunk at a time
            blk = inputs[i : i + 1024].tolist()
            blk0, blk_end = i, i + len(blk)
        f_d, k_e, tx, ty, tz, nsx, nsy, nsz = blk[i - blk0]
        t = i * dt
        if k_e != k_prev:
            set_stiffness(model, mount, k_e)
            k_prev = k_e
        if shifting:
            dz = surface_shift_at(faults, t)
            if dz != shift_now:  # move the spring's rest position: a gap or a lifted section
                model.qpos_spring[c.shift_adr] = dz
                shift_now = dz
        # 1. sensor -> measured normal force along the estimate's normal
        c0 = clock()
        sdl = sd.tolist()
        R = xmat_ft.tolist()
        w = update(t, sdl[a_f : a_f + 3], sdl[a_t : a_t + 3], R)
        fresh = True
        if sensor_faults is not None:
            w = sensor_faults.apply_values(t, w)
            fresh = sensor_faults.fresh
        w0, w1, w2 = w[0], w[1], w[2]
        fwx = R[0] * w0 + R[1] * w1 + R[2] * w2  # R_ws @ w[:3]
        fwy = R[3] * w0 + R[4] * w1 + R[5] * w2
        fwz = R[6] * w0 + R[7] * w1 + R[8] * w2
        c1 = clock()
        ptx, pty, ptz = xpos_tool.tolist()
        h, nx, ny, nz = truth_hn(ptx, pty)
        if plane_est:
            nex, ney, nez, zest = 0.0, 0.0, 1.0, zest_plane
        else:
            nex, ney, nez, zest = nx, ny, nz, h - offset * nz
        f_meas = -(fwx * nex + fwy * ney + fwz * nez) / math.sqrt(nex * nex + ney * ney + nez * nez)
        # 2. ground truth
        c2 = clock()
        fcx, fcy, fcz, n_con = contact_force_world(model, data, tool_geom, surf_geoms, cbuf)
        f_true = -(fcx * nx + fcy * ny + fcz * nz) / math.sqrt(nx * nx + ny * ny + nz * nz)
        in_contact = bool(n_con and f_true > 0.0)
        if math.isfinite(f_meas):
            f_last_good = f_meas
            if fresh:
                t_fresh = sensor.last_sample_time
        # a NaN reading is never passed on: the last finite one is held (docs/robustness.md)
        # 3. controller
        c3 = clock()
        e_hat = ctl_step(f_d, f_last_good)
        c4 = clock()
        t_sens += c1 - c0
        t_surf += c2 - c1
        t_cont += c3 - c2
        t_ctl += c4 - c3
        if not math.isfinite(e_hat):
            stop = f"the controller returned {e_hat!r} at t = {t:.3f} s"
            break
        # 4. target for the next period: path point on the estimated surface, ê along −n̂
        ptgx, ptgy, ptgz = tx - e_hat * nsx, ty - e_hat * nsy, tz - e_hat * nsz
        ik_step(qpos7, ptgx, ptgy, ptgz, -nsx, -nsy, -nsz, dt)
        np.multiply(ff, ik.qdot_cmd, out=ctrl7)  # servo_ctrl: q + (kv/kp) qdot
        ctrl7 += ik.q_cmd
        c5 = clock()
        if i % every == 0:
            w3, w4, w5 = w[3], w[4], w[5]
            rows.append((f_meas, f_true, z_tool0 - h - shift_now, z_tool0 - zest, e_hat,
                         in_contact, *qpos7.tolist(), ptx, pty, ptz, nex, ney, nez,
                         fwx, fwy, fwz, R[0] * w3 + R[1] * w4 + R[2] * w5,
                         R[3] * w3 + R[4] * w4 + R[5] * w5, R[6] * w3 + R[7] * w4 + R[8] * w5,
                         t - t_fresh, fcx, fcy, fcz, *get_ctl(controller)))  # fmt: skip
            j += 1
            if len(rows) >= _CHUNK:
                rec.flush()
            if observer is not None and j - c.last_obs >= obs_every:
                rec.flush()
                observer.update(trace, c.last_obs, j)
                c.last_obs = j
        c6 = clock()
        t_ik += c5 - c4
        t_rec += c6 - c5
        # safety: bounded true force, or retract and stop
        if f_true > force_limit:
            p_up = np.array([ptgx, ptgy, ptgz]) + 0.02 * np.array([nsx, nsy, nsz])
            _retract(scene, ik, ra, c.robot, p_up, -np.array([nsx, nsy, nsz]), dt, n_sub)
            stop = f"true contact force {f_true:.1f} N exceeded the limit {force_limit:g} N at t = {t:.3f} s"
            break
        if t - t_fresh > sensor_timeout:  # blind: NaN, dropout or no new sample
            p_up = np.array([ptgx, ptgy, ptgz]) + 0.02 * np.array([nsx, nsy, nsz])
            _retract(scene, ik, ra, c.robot, p_up, -np.array([nsx, nsy, nsz]), dt, n_sub)
            stop = (f"sensor blind for {1e3 * (t - t_fresh):.0f} ms (no fresh finite reading "
                    f"since t = {t_fresh:.3f} s; arm.sensor_timeout = {sensor_timeout:g} s) "
                    f"at t = {t:.3f} s")  # fmt: skip
            break
        # 5. physics
        mj_step(model, data, nstep=n_sub)
        bad = not math.isfinite(qpos[0]) or any(warn.tolist())
        t_phys += clock() - c6
        if bad:
            stop = _diverged(data, t)
            break
    if prof is not None:
        wall = clock() - t_start
        prof.physics += t_phys
        prof.sensor += t_sens
        prof.surface += t_surf
        prof.contact += t_cont
        prof.controller += t_ctl
        prof.ik += t_ik
        prof.record += t_rec
        prof.other += wall - (t_phys + t_sens + t_surf + t_cont + t_ctl + t_ik + t_rec)
        prof.wall += wall
        prof.ticks += ticks
    return stop
