"""The arm level: a scenario on the MuJoCo Panda, closed by the simulated F/T sensor.

Per control tick (every ``control_dt``), in this order:

1. the F/T sensor model reads MuJoCo's force/torque at the sensor site, removes the tool's
   weight, adds bias and noise, filters, delays and samples; its force, in world axes, is
   projected on the surface-normal *estimate*: the measured normal force f_meas [N];
2. the true normal contact force f_true [N] is summed from MuJoCo's tool-surface contacts;
3. the controller (the same object as in the 1-D model) turns f_d(t) and f_meas into ê [m];
4. the Cartesian target is the path point on the *estimated* surface moved ê along −n̂ (into
   the surface), tool axis along −n̂; damped-least-squares IK (Pinocchio) turns it into
   joint commands for MuJoCo's position servos (with velocity feed-forward);
5. MuJoCo integrates ``control_dt / physics_dt`` steps in one call.

The trace's normal coordinates are vertical offsets from the tool's start height (the 1-D
model's x grows into the surface): x = z_tool(0) − z_tool, x_e = z_tool(0) − z_surface under
the tool, x_ref = the same for the estimated surface.

The loop never imports Rerun: an optional observer (``envs.observer.RunObserver``) is given
the trace as it fills.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import mujoco
import numpy as np

from avic.errors import ConfigError, SimulationError
from controllers import ImpedanceConfig, build
from envs.arm.contact import contact_reading, set_stiffness
from envs.arm.faults import SensorFaults, surface_shift_at
from envs.arm.ik import DiffIK
from envs.arm.kinematics import ArmKinematics
from envs.arm.sensor import FTSensor, FTSensorConfig, normal_force
from envs.arm.surfaces import Surface, add_to_spec
from envs.observer import RunInfo
from envs.trace import Trace

POLE_STEP_LIMIT = 0.5  # |s_fastest| · control_dt allowed for the impedance loop (mass rule)


def fastest_pole(cfg: ImpedanceConfig, k_e: float, m: float | None = None) -> float:
    """|s| [1/s] of the fastest root of m s² + (b + k_e k_d) s + (k + k_e k_p): the
    contact loop with an ideal servo, without the slow integral terms."""
    mm = cfg.m if m is None else m
    roots = np.roots([mm, cfg.b + k_e * cfg.k_d, cfg.k + k_e * cfg.k_p])
    return float(np.max(np.abs(roots)))


def loop_mass(cfg: ImpedanceConfig, k_e: float, dt: float, bandwidth: float = math.inf) -> float:
    """Smallest impedance mass m >= cfg.m [kg] whose fastest contact pole is resolved by the
    loop period ``dt`` [s] (|s| dt <= POLE_STEP_LIMIT) and slower than ``bandwidth``
    [rad/s], what the arm's position servo can follow. The slow dynamics,
    −(k + k_e k_p)/(b + k_e k_d), do not depend on m."""
    limit = min(POLE_STEP_LIMIT / dt, bandwidth)
    if fastest_pole(cfg, k_e) <= limit:
        return cfg.m
    lo, hi = cfg.m, cfg.m
    while fastest_pole(cfg, k_e, hi) > limit:
        hi *= 2.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if fastest_pole(cfg, k_e, mid) > limit:
            lo = mid
        else:
            hi = mid
    return hi


@dataclass
class ArmScene:
    """A compiled scene for a scenario, with the handles the loop needs."""

    model: mujoco.MjModel
    data: mujoco.MjData
    surface: Surface  # ground truth (world frame, undeflected)
    mount: object  # envs.arm.contact.MountHandle
    tool_geom: int
    site_ft: int
    site_tool: int
    adr_force: int
    adr_torque: int
    surface_geoms: tuple[int, ...] = field(default_factory=tuple)


def build_scene(scn) -> ArmScene:  # scn: avic.scenario.Scenario
    """Compile the arm and the scenario's surface (world placement from ``scn.arm``)."""
    import robot_assets as ra

    arm = scn.arm
    robot = (
        arm.robot.replace(timestep=arm.physics_dt)
        if arm.robot.timestep != arm.physics_dt
        else arm.robot
    )
    surf_cfg = scn.surface.replace(z0=arm.surface_height + scn.surface.z0)
    built = {}

    def add_surface(spec: mujoco.MjSpec) -> None:
        built["mount"] = add_to_spec(
            spec, surf_cfg, center_xy=arm.surface_center, k_e=float(scn.stiffness.values[0]),
            tool_radius=robot.tool_radius, mount=arm.mount,
        )  # fmt: skip

    model, data = ra.compile_scene(robot, add_surface)
    sm = built["mount"]
    handle = sm.bind(model)
    sid = model.sensor(ra.SENSOR_FORCE).id
    tid = model.sensor(ra.SENSOR_TORQUE).id
    return ArmScene(
        model=model,
        data=data,
        surface=sm.surface,
        mount=handle,
        tool_geom=model.geom(ra.GEOM_TOOL).id,
        site_ft=model.site(ra.SITE_FT).id,
        site_tool=model.site(ra.SITE_TOOL).id,
        adr_force=int(model.sensor_adr[sid]),
        adr_torque=int(model.sensor_adr[tid]),
        surface_geoms=tuple(handle.geom_ids),
    )


class SurfaceEstimate:
    """The controller's belief about the surface: the true one shifted ``offset`` [m] along
    its normal into the surface, or the nominal plane shifted the same."""

    def __init__(self, truth: Surface, kind: str, offset: float, z_plane: float) -> None:
        self.truth, self.kind, self.offset, self.z_plane = truth, kind, offset, z_plane

    def point_normal(self, x: float, y: float) -> tuple[np.ndarray, np.ndarray]:
        """Estimated surface point (3,) [m] and unit outward normal (3,) under (x, y)."""
        if self.kind == "plane":
            n = np.array([0.0, 0.0, 1.0])
            return np.array([x, y, self.z_plane]) - self.offset * n, n
        z = float(self.truth.height(x, y))
        n = np.asarray(self.truth.normal(x, y), dtype=float).reshape(3)
        return np.array([x, y, z]) - self.offset * n, n


def _tool_calibration(scene: ArmScene) -> tuple[float, tuple[float, float, float]]:
    """Mass [kg] and COM [m] (sensor frame) of what hangs on the F/T site, from the model
    (the identification a real cell would run once with the tool in the air)."""
    m, d = scene.model, scene.data
    body = int(m.site_bodyid[scene.site_ft])
    mass = float(m.body_subtreemass[body])
    R = d.site_xmat[scene.site_ft].reshape(3, 3)
    com = R.T @ (d.subtree_com[body] - d.site_xpos[scene.site_ft])
    return mass, (float(com[0]), float(com[1]), float(com[2]))


def _start_posture(kin: ArmKinematics, ik: DiffIK, q0: np.ndarray, p: np.ndarray, z: np.ndarray,
                   tol: float = 1e-7) -> np.ndarray:  # fmt: skip
    """Iterate the IK on a static target until the tool is there (before the run)."""
    ik.reset(q0)
    q = q0
    for _ in range(4000):
        q = ik.step(q, p, z, 0.01)
        if ik.error[0] < tol and ik.error[1] < 1e-6:
            break
    p_now, R = kin.tool_pose(q)
    if np.linalg.norm(p_now - p) > 1e-4 or R[:, 2] @ z < math.cos(math.radians(0.5)):
        raise ConfigError(
            f"the start point {np.round(p, 4).tolist()} is out of the arm's reach with the tool "
            "along the normal; move arm.surface_center, path.start or arm.surface_height",
            field="path.start",
        )
    return q


def simulate_arm(scn, controller=None, observer=None, *, scene: ArmScene | None = None) -> Trace:
    """Run scenario ``scn`` (an ``avic.scenario.Scenario``) on the arm; return the trace.

    Args:
        controller: a controller object (reset here); default: built from ``scn.controller``
            with the loop period ``scn.arm.control_dt`` and the mass rule applied.
        observer: optional ``RunObserver`` (``start``/``update``/``finish``).
        scene: a compiled scene to reuse (it is reset); default: built from the scenario.
    """
    arm = scn.arm
    dt = arm.control_dt
    n_sub = round(dt / arm.physics_dt)
    n = round(scn.duration / dt)
    k_e_max = float(max(scn.stiffness.values))
    if controller is None:
        cfg = scn.controller.replace(dt=dt)
        if getattr(cfg, "model", None) == "builtin":  # the built-in σ model of the arm's loop
            cfg = cfg.replace(model="builtin-arm")
        m_need = loop_mass(cfg, k_e_max, dt, arm.servo_bandwidth)
        if m_need > cfg.m:
            if arm.mass_rule == "keep":
                raise ConfigError(
                    f"m = {cfg.m:g} kg is too small for control_dt = {dt:g} s with k_e up to "
                    f"{k_e_max:g} N/m (fastest contact pole {fastest_pole(cfg, k_e_max):.4g} rad/s, "
                    f"above min({POLE_STEP_LIMIT} / control_dt, servo_bandwidth)); use "
                    f"m >= {m_need:.4g} kg or mass_rule = 'auto'",
                    field="controller.m",
                )
            cfg = cfg.replace(m=m_need)
        controller = build(cfg)
    scene = scene or build_scene(scn)
    model, data = scene.model, scene.data
    import robot_assets as ra

    robot = arm.robot
    ra.reset_home(model, data)
    kin = ArmKinematics(robot)
    ik = DiffIK(kin)

    # sensor with the tool's identified mass for gravity compensation
    tool_mass, tool_com = _tool_calibration(scene)
    sensor_cfg: FTSensorConfig = arm.sensor.replace(
        tool_mass=tool_mass, tool_com=tool_com, seed=arm.sensor.seed + scn.seed
    )  # fmt: skip
    sensor = FTSensor(sensor_cfg)
    faults = arm.faults
    sensor_faults = SensorFaults(faults, dt) if faults.active else None
    shift_adr = int(model.jnt_qposadr[scene.mount.joint_id])
    shift_now = 0.0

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
    ctl_rec = {name: np.zeros(m_rec) for name in fields}
    breaks = tuple(sorted(set(scn.force.breakpoints) | set(scn.stiffness.breakpoints)))
    trace = Trace(t=cols["t"], fd_raw=cols["fd_raw"], fd_smooth=cols["fd_smooth"],
                  f_meas=cols["f_meas"], f_true=cols["f_true"], x=cols["x"], x_e=cols["x_e"],
                  x_ref=cols["x_ref"], e_hat=cols["e_hat"], k_e=cols["k_e"], contact=contact,
                  controller=ctl_rec, q=q_rec, p_tool=p_tool, p_ref=p_ref, n_est=n_rec,
                  f_sensor=f_sens, breakpoints=breaks)  # fmt: skip
    if observer is not None:
        from avic.config import to_dict

        observer.start(RunInfo(name=scn.name, level="arm", model=model, scenario=to_dict(scn),
                               dt_record=dt * every))  # fmt: skip
    obs_every = max(1, round(0.1 / (dt * every)))

    z_tool0 = float(p_start[2])
    sd = data.sensordata
    a_f, a_t = scene.adr_force, scene.adr_torque
    site_xmat, site_xpos = data.site_xmat, data.site_xpos
    s_ft, s_tool = scene.site_ft, scene.site_tool
    k_prev = float(ke_all[0])
    stop = ""
    j = 0
    last_obs = 0
    p_target = p_start.copy()
    f_last_good = 0.0
    for i in range(n):
        t = i * dt
        k_e = float(ke_all[i])
        if k_e != k_prev:
            set_stiffness(model, scene.mount, k_e)
            k_prev = k_e
        if faults.surface_shift:
            dz = surface_shift_at(faults, t)
            if dz != shift_now:  # move the spring's rest position: a gap or a lifted section
                model.qpos_spring[shift_adr] = dz
                shift_now = dz
        # 1. sensor -> measured normal force along the estimate's normal
        R_ws = site_xmat[s_ft].reshape(3, 3)
        w = sensor.update(t, sd[a_f : a_f + 3], sd[a_t : a_t + 3], R_ws)
        if sensor_faults is not None:
            w = sensor_faults.apply(t, w)
        f_world = R_ws @ w[:3]
        xt, yt = float(site_xpos[s_tool][0]), float(site_xpos[s_tool][1])
        p_est, n_est = est.point_normal(xt, yt)
        f_meas = normal_force(f_world, n_est)
        # 2. ground truth
        n_true = np.asarray(truth.normal(xt, yt), dtype=float).reshape(3)
        reading = contact_reading(model, data, scene.tool_geom, scene.surface_geoms, n_true)
        f_true = float(reading.normal_force)
        if math.isfinite(f_meas):
            f_last_good = f_meas
        # a NaN reading is never passed on: the last finite one is held (docs/robustness.md)
        # 3. controller
        e_hat = controller.step(float(fd_all[i]), f_last_good)
        if not math.isfinite(e_hat):
            stop = f"the controller returned {e_hat!r} at t = {t:.3f} s"
            break
        # 4. target for the next period: path point on the estimated surface, ê along −n̂
        xn, yn = xy_all[i + 1]
        p_s, n_s = est.point_normal(float(xn), float(yn))
        p_target = p_s - e_hat * n_s
        q_meas = data.qpos[:7]
        q_cmd = ik.step(q_meas, p_target, -n_s, dt)
        data.ctrl[:7] = ra.servo_ctrl(q_cmd, ik.qdot_cmd, robot)
        if i % every == 0:
            p_now = site_xpos[s_tool]
            cols["t"][j] = t
            cols["fd_raw"][j] = fd_all[i]
            cols["fd_smooth"][j] = getattr(controller, "fd_smooth", fd_all[i])
            cols["f_meas"][j] = f_meas
            cols["f_true"][j] = f_true
            cols["x"][j] = z_tool0 - p_now[2]
            cols["x_e"][j] = z_tool0 - float(truth.height(xt, yt)) - shift_now
            cols["x_ref"][j] = z_tool0 - float(p_est[2])
            cols["e_hat"][j] = e_hat
            cols["k_e"][j] = k_e
            contact[j] = reading.in_contact
            q_rec[j] = q_meas
            p_tool[j] = p_now
            p_ref[j] = p_target
            n_rec[j] = n_est
            f_sens[j] = f_world
            for name in fields:
                ctl_rec[name][j] = getattr(controller, name)
            j += 1
            if observer is not None and j - last_obs >= obs_every:
                observer.update(trace, last_obs, j)
                last_obs = j
        # safety: bounded true force, or retract and stop
        if f_true > arm.force_limit:
            stop = f"true contact force {f_true:.1f} N exceeded the limit {arm.force_limit:g} N at t = {t:.3f} s"
            _retract(model, data, ik, ra, robot, p_target + 0.02 * n_s, -n_s, dt, n_sub)
            break
        # 5. physics
        mujoco.mj_step(model, data, nstep=n_sub)
        if not np.isfinite(data.qpos[0]) or any(wr.number for wr in data.warning):
            bad = [mujoco.mjtWarning(k).name for k, wr in enumerate(data.warning) if wr.number]
            stop = f"simulation diverged at t = {t:.3f} s ({', '.join(bad) or 'NaN state'})"
            break
    if stop:
        trace = _truncate(trace, j, stop)
    if observer is not None:
        if last_obs < j:
            observer.update(trace, last_obs, j)
        observer.finish(trace)
    return trace


def _retract(model, data, ik, ra, robot, p_up, z, dt, n_sub, duration: float = 0.1) -> None:
    """Move the tool away from the surface for ``duration`` [s] (a clean stop)."""
    for _ in range(max(1, round(duration / dt))):
        q_cmd = ik.step(data.qpos[:7], p_up, z, dt)
        data.ctrl[:7] = ra.servo_ctrl(q_cmd, ik.qdot_cmd, robot)
        mujoco.mj_step(model, data, nstep=n_sub)


def _truncate(tr: Trace, m: int, reason: str) -> Trace:
    def cut(a):
        return None if a is None else a[:m]

    return Trace(
        t=tr.t[:m], fd_raw=tr.fd_raw[:m], fd_smooth=tr.fd_smooth[:m], f_meas=tr.f_meas[:m],
        f_true=tr.f_true[:m], x=tr.x[:m], x_e=tr.x_e[:m], x_ref=tr.x_ref[:m],
        e_hat=tr.e_hat[:m], k_e=tr.k_e[:m], contact=tr.contact[:m],
        controller={k: v[:m] for k, v in tr.controller.items()}, q=cut(tr.q),
        p_tool=cut(tr.p_tool), p_ref=cut(tr.p_ref), n_est=cut(tr.n_est),
        f_sensor=cut(tr.f_sensor), breakpoints=tr.breakpoints, stop_reason=reason,
    )  # fmt: skip


def simulate_arm_or_raise(scn, controller=None) -> Trace:
    """:func:`simulate_arm`, raising :class:`SimulationError` if the run stopped early."""
    tr = simulate_arm(scn, controller)
    if tr.stop_reason:
        raise SimulationError(tr.stop_reason, reason=tr.stop_reason)
    return tr


def timed(scn) -> tuple[Trace, float]:
    """(trace, wall seconds) of one arm run."""
    t0 = time.perf_counter()
    tr = simulate_arm(scn)
    return tr, time.perf_counter() - t0
