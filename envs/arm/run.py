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

The loop never imports Rerun: an optional observer (``avic.envs.observer.RunObserver``) is given
the trace as it fills.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import math
import operator
import struct
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal, cast

import mujoco
import numpy as np
from avic.controllers import ControllerConfig, ImpedanceConfig, build, check_period
from avic.controllers.impedance import ImpedanceController, _AdaptiveConfig
from avic.controllers.registry import scenario_error
from avic.core.errors import AvicError, ConfigError, SimulationError
from avic.core.trace import Trace
from avic.envs.arm.contact import contact_force_total
from avic.envs.arm.faults import SensorFaults, surface_shift_at
from avic.envs.arm.ik import DiffIK, unit_axes
from avic.envs.arm.kinematics import ArmKinematics
from avic.envs.arm.mount import MountHandle, set_stiffness
from avic.envs.arm.sensor import FTSensor, FTSensorConfig
from avic.envs.arm.surface_mount import ContactProxy, add_to_spec
from avic.envs.arm.tool_axis import plan_tool_axis, tip_targets
from avic.envs.env import Action, Obs, ToolTarget, make_obs, normal_offset
from avic.envs.observer import RunInfo
from avic.geometry.surfaces import (
    Surface,
)

POLE_STEP_LIMIT = 0.5  # |s_fastest| · control_dt allowed for the impedance loop (mass rule)


def fastest_pole(cfg: ImpedanceConfig, k_e: float, m: float | None = None) -> float:
    """|s| [1/s] of the fastest root of m s² + (b + k_e k_d) s + (k + k_e k_p): the
    contact loop with an ideal servo, without the slow integral terms."""
    mm = cfg.m if m is None else m
    roots = np.roots([mm, cfg.b + k_e * cfg.k_d, cfg.k + k_e * cfg.k_p])
    return float(np.max(np.abs(roots)))


@functools.lru_cache(maxsize=256)  # 2.4 ms of bisection; the suite check and the runs ask
def loop_mass(cfg: ImpedanceConfig, k_e: float, dt: float, bandwidth: float = math.inf) -> float:
    """Smallest impedance mass m >= cfg.m [kg] whose fastest contact pole is resolved by the
    loop period ``dt`` [s] (|s| dt <= POLE_STEP_LIMIT) and slower than ``bandwidth``
    [rad/s], what the arm's position servo can follow. The slow dynamics,
    −(k + k_e k_p)/(b + k_e k_d), do not depend on m. Remembered per arguments (the frozen
    config is the key): the suite's checks and the runs ask for the same few."""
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


_NO_SENSOR = int(mujoco.mjtDisableBit.mjDSBL_SENSOR)
_SENSORS_LAST_ONLY = True
"""ArmEnv's physics: the sensor stage on a tick's last substep only (False: every substep,
as plain ``mj_step(nstep)``; the same trajectory)."""

_TIMERS_OFF = True
"""simulate_arm runs with MuJoCo's profiling timer off (:func:`mujoco_timer_slot`; False:
as the bindings leave it; the same trajectory: the timer only fills ``MjData.timer``)."""


@functools.cache
def mujoco_timer_slot() -> Any:
    """libmujoco's timer callback ``mjcb_time`` (a public C global, ``mujoco.h``) as a
    ``ctypes.c_void_p`` bound to it, or ``None`` where it cannot be reached safely.

    The Python bindings install a clock there at import and ``set_mjcb_time(None)`` puts
    it back, so every ``mj_step`` reads the clock ~30 times (its stage timers, what
    ``MjData.timer`` reports): 3.8 µs of a 34.7 µs 200 Hz tick of bare stepping on
    ``arm-plane`` (docs/performance.md). NULL is MuJoCo's own "no profiling" value
    (``TM_START``/``TM_END`` skip the clock), nothing the dynamics read. Only the library the
    bindings already loaded is opened (``RTLD_NOLOAD``: never a second copy of MuJoCo)."""
    import ctypes
    import glob
    import os

    noload = getattr(os, "RTLD_NOLOAD", None)
    if noload is None:  # (Windows: no way to open only a loaded library)
        return None
    for path in sorted(glob.glob(os.path.join(os.path.dirname(mujoco.__file__), "libmujoco*"))):
        try:
            lib = ctypes.CDLL(path, mode=noload | getattr(os, "RTLD_LOCAL", 0))
            return ctypes.c_void_p.in_dll(lib, "mjcb_time")
        except (OSError, ValueError):
            continue
    return None


class _TimerUsers:
    """The runs inside :func:`mujoco_timer_off` (threads and nesting): the first one in
    keeps the clock and turns it off, the last one out puts it back (``mjcb_time`` is one
    global of the process)."""

    lock = threading.Lock()
    count = 0
    clock: int | None = None


@contextlib.contextmanager
def mujoco_timer_off() -> Iterator[None]:
    """MuJoCo's profiling clock off inside (``mjcb_time`` NULL: :func:`mujoco_timer_slot`;
    with ``_TIMERS_OFF`` only), put back when the last run inside leaves, whatever happens."""
    timer = mujoco_timer_slot() if _TIMERS_OFF else None
    if timer is None:
        yield
        return
    users = _TimerUsers
    with users.lock:
        if users.count == 0:
            users.clock = timer.value
            timer.value = None
        users.count += 1
    try:
        yield
    finally:
        with users.lock:
            users.count -= 1
            if users.count == 0:
                timer.value = users.clock


GUARD_PERIOD = 0.01
"""Time between two probes of the collision guard [s] (:class:`ArmEnv`)."""
GUARD_MARGIN = 0.05
"""Distance [m] from the surface below which an arm link's collisions are turned on: a
link would have to close it at more than GUARD_MARGIN / GUARD_PERIOD = 5 m/s to touch the
surface between two probes (the Panda's links move at under 2 m/s at its joint speed
limits)."""
GUARD_SLACK = 1e-3
"""[m] above ``GUARD_MARGIN`` a (link, surface geom) pair's lower bound must reach for the
guard to skip its ``mj_geomDistance`` call (:func:`guard_bounds`): far more than the
rounding of the bound and of ``mj_geomDistance`` (~1e-10 m)."""


@dataclass
class ArmScene:
    """A compiled scene for a scenario, with the handles the loop needs.

    ``link_geoms`` are the arm's link collision geoms (not the F/T sensor housing or the
    tool): :class:`ArmEnv` turns their collisions off while its guard sees them farther
    than ``GUARD_MARGIN`` from every geom of the surface bodies (``guard_geoms``, drawn
    ones included). The model is compiled with every collision on."""

    model: mujoco.MjModel
    data: mujoco.MjData
    surface: Surface  # ground truth (world frame, undeflected)
    mount: MountHandle
    tool_geom: int
    site_ft: int
    site_tool: int
    adr_force: int
    adr_torque: int
    surface_geoms: tuple[int, ...] = field(default_factory=tuple)
    proxy: ContactProxy | None = None  # height fields: the tangent-plane contact proxy
    cache: dict = field(default_factory=dict)  # per-scene objects of ArmEnv.reset (IK)
    link_geoms: tuple[int, ...] = ()
    link_contype: tuple[int, ...] = ()  # their compiled contype
    guard_geoms: tuple[int, ...] = ()

    def set_link_collision(self, on: bool) -> None:
        """Turn the collisions of the arm's links on (as compiled) or off (``contype`` 0;
        their ``conaffinity`` is 0 already: they then take no part in collision detection)."""
        ct = self.model.geom_contype
        for g, c in zip(self.link_geoms, self.link_contype, strict=True):
            ct[g] = c if on else 0

    def step(self, nstep: int = 1) -> None:
        """``nstep`` physics steps (the contact proxy, if any, moved under the tool before
        each): every physics step of the arm goes through here."""
        if self.proxy is None:
            mujoco.mj_step(self.model, self.data, nstep=nstep)
        else:
            self.proxy.step(self.model, self.data, nstep)


def build_scene(scn) -> ArmScene:  # scn: avic.scenario.Scenario
    """Compile the arm and the scenario's surface (world placement from ``scn.arm``)."""
    from avic import robot_assets as ra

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
    # the surface's bodies (the mount and its children), the tool side (F/T sensor, tool)
    surf_bodies = {b for b in range(model.nbody)
                   if b == handle.body_id or int(model.body_parentid[b]) == handle.body_id}  # fmt: skip
    tool_side = {model.body(ra.BODY_SENSOR).id, model.body(ra.BODY_TOOL).id}
    links = tuple(
        g for g in range(model.ngeom)
        if (model.geom_contype[g] or model.geom_conaffinity[g])
        and int(model.geom_bodyid[g]) not in surf_bodies | tool_side | {0}
    )  # fmt: skip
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
        proxy=sm.bind_proxy(model, model.geom(ra.GEOM_TOOL).id),
        link_geoms=links,
        link_contype=tuple(int(model.geom_contype[g]) for g in links),
        guard_geoms=tuple(
            g for g in range(model.ngeom) if int(model.geom_bodyid[g]) in surf_bodies
        ),
    )


def _fixed_orientation(model: mujoco.MjModel, body: int, moved: int) -> bool:
    """Whether ``body``'s world orientation cannot change during a run: it and its ancestors
    have slide joints only, no mocap, and none is ``moved`` (a body whose pose the loop
    writes, the contact proxy's; -1: none)."""
    while body > 0:
        if body == moved or model.body_mocapid[body] >= 0:
            return False
        a, n = int(model.body_jntadr[body]), int(model.body_jntnum[body])
        if any(int(model.jnt_type[j]) != mujoco.mjtJoint.mjJNT_SLIDE for j in range(a, a + n)):
            return False
        body = int(model.body_parentid[body])
    return True


def _support(
    model: mujoco.MjModel, g: int, R: np.ndarray, A: np.ndarray, fixed: bool
) -> np.ndarray:
    """(D,) upper bounds of a·(x − p_g) over the points x of geom ``g`` (frame origin p_g,
    world rotation ``R``) for the unit directions ``A`` (D, 3): the support of its box
    ``geom_aabb`` (centre c, half sizes h in its frame: a·R c + Σ_i |a·R_i| h_i; a height
    field's box holds its prisms, base to highest elevation) if its orientation is
    ``fixed``, else its ``geom_rbound`` (a sphere about p_g holding the geom)."""
    if not fixed:
        return np.full(len(A), float(model.geom_rbound[g]))
    c, h = model.geom_aabb[g, :3], model.geom_aabb[g, 3:]
    return A @ (R @ c) + np.abs(A @ R) @ h


def guard_bounds(
    scene: ArmScene, margin: float
) -> tuple[np.ndarray, np.ndarray, list[tuple[int, int]], np.ndarray]:
    """The collision guard's pre-check: ``(W, b, pairs, xpos)`` such that the pair
    ``pairs[k]`` = (link geom, surface geom) is farther than ``margin + GUARD_SLACK`` apart
    whenever ``(W @ xpos)[k] >= b[k]`` (W: (K, 3 G), b: (K,), ``xpos`` a live flat view of
    ``data.geom_xpos[:G]``), so that its ``mj_geomDistance(…, margin)`` is exactly
    ``margin``.

    Row k is a separating direction a (world frame, unit): a·(p_l − p_s) ≥ σ_s(a) +
    σ_l(−a) + margin + slack, with p the geoms' frame origins and σ their support bounds
    (:func:`_support`; an orientation counts as fixed by :func:`_fixed_orientation`, read
    at this call, and the same on every run of the scene: only the contact proxy's pose is
    written). Any a gives a valid bound; a is the best at this call among the surface
    geom's axes both ways (the world axes for one that may turn) and the direction from the
    surface geom to the link."""
    model, data = scene.model, scene.data
    links, guards = scene.link_geoms, scene.guard_geoms
    pairs = [(g, s) for g in links for s in guards]
    G = 1 + max((*links, *guards), default=-1)
    moved = scene.proxy.body_id if scene.proxy is not None else -1
    W = np.zeros((len(pairs), 3 * G))
    b = np.zeros(len(pairs))
    for k, (g, s) in enumerate(pairs):
        fix_s = _fixed_orientation(model, int(model.geom_bodyid[s]), moved)
        fix_l = _fixed_orientation(model, int(model.geom_bodyid[g]), moved)
        Rs = data.geom_xmat[s].reshape(3, 3) if fix_s else np.eye(3)
        Rl = data.geom_xmat[g].reshape(3, 3)
        d = data.geom_xpos[g] - data.geom_xpos[s]
        n = float(np.linalg.norm(d))
        A = np.vstack([Rs.T, -Rs.T] + ([d / n] if n > 0 else []))  # (D, 3) unit directions
        need = _support(model, s, Rs, A, fix_s) + _support(model, g, Rl, -A, fix_l)
        j = int(np.argmax(A @ d - need))
        W[k, 3 * g : 3 * g + 3] = A[j]
        W[k, 3 * s : 3 * s + 3] -= A[j]
        b[k] = need[j] + margin + GUARD_SLACK
    return W, b, pairs, data.geom_xpos[:G].reshape(-1)


def scene_guard_bounds(
    scene: ArmScene,
) -> tuple[np.ndarray, np.ndarray, list[tuple[int, int]], np.ndarray]:
    """:func:`guard_bounds` of ``scene`` at ``GUARD_MARGIN``, built once per scene (valid on
    every run of it: single runs and the lockstep engine's rows)."""
    pre = scene.cache.get(("guard", GUARD_MARGIN))
    if pre is None:
        pre = scene.cache[("guard", GUARD_MARGIN)] = guard_bounds(scene, GUARD_MARGIN)
    return pre


_SCENES: dict[tuple, list[ArmScene]] = {}
_SCENES_MAX = 8  # scene keys kept by simulate_arm (oldest dropped first), two scenes each


def scene_key(scn) -> tuple:  # scn: avic.scenario.Scenario
    """What :func:`build_scene` compiles from ``scn`` (frozen configs, compared exactly):
    two scenarios with the same key get the same model. The rest of a scenario (path,
    profiles, controller, sensor, faults, seed) is set per run by :meth:`ArmEnv.reset`."""
    arm = scn.arm
    return (scn.surface, arm.surface_height, arm.surface_center,
            float(scn.stiffness.values[0]), arm.robot, arm.physics_dt, arm.mount)  # fmt: skip


def _checkout_scene(scn) -> tuple[tuple, ArmScene]:
    """A compiled scene for ``scn`` no other run holds: a free one of its key, or new."""
    key = scene_key(scn)
    free = _SCENES.get(key)
    if free:
        with contextlib.suppress(IndexError):  # another thread took the last one
            return key, free.pop()
    return key, build_scene(scn)


def _checkin_scene(key: tuple, scene: ArmScene) -> None:
    """Give a scene back after its run (ArmEnv.reset makes the next run as on a new one)."""
    free = _SCENES.setdefault(key, [])
    if len(free) < 2:
        free.append(scene)
    while len(_SCENES) > _SCENES_MAX:
        _SCENES.pop(next(iter(_SCENES)), None)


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

    def points_normals(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`point_normal` for arrays ``x``, ``y`` (k,) [m]: points and normals (k, 3),
        one vectorised evaluation (the loop's targets along the whole path)."""
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        if self.kind == "plane":
            n = np.zeros((x.shape[0], 3))
            n[:, 2] = 1.0
            z = np.full(x.shape[0], self.z_plane)
        else:
            z = np.asarray(self.truth.height(x, y), dtype=float)
            n = np.asarray(self.truth.normal(x, y), dtype=float).reshape(-1, 3)
        return np.column_stack([x, y, z]) - self.offset * n, n


def _tool_calibration(scene: ArmScene) -> tuple[float, tuple[float, float, float]]:
    """Mass [kg] and COM [m] (sensor frame) of what hangs on the F/T site, from the model
    (the identification a real cell would run once with the tool in the air)."""
    m, d = scene.model, scene.data
    body = int(m.site_bodyid[scene.site_ft])
    mass = float(m.body_subtreemass[body])
    R = d.site_xmat[scene.site_ft].reshape(3, 3)
    com = R.T @ (d.subtree_com[body] - d.site_xpos[scene.site_ft])
    return mass, (float(com[0]), float(com[1]), float(com[2]))


_START_POSTURES: dict[tuple, tuple[float, ...]] = {}
_START_POSTURES_MAX = 256  # remembered start postures (oldest dropped first)


def _start_posture(kin: ArmKinematics, ik: DiffIK, q0: np.ndarray, p: np.ndarray, z: np.ndarray,
                   tol: float = 1e-7) -> np.ndarray:  # fmt: skip
    """Iterate the IK on a static target until the tool is there (before the run).

    The iteration is deterministic: its result is remembered per (arm config, IK config,
    q0, p, z, tol), the exact floats (about 2 ms saved per run; ``ik`` is then left as it
    was). Out of reach raises every time."""
    key = (kin.cfg, ik.cfg, tuple(np.asarray(q0, dtype=float).tolist()),
           tuple(np.asarray(p, dtype=float).tolist()),
           tuple(np.asarray(z, dtype=float).tolist()), tol)  # fmt: skip
    q = _START_POSTURES.get(key)
    if q is None:
        q = tuple(_solve_start_posture(kin, ik, q0, p, z, tol).tolist())
        while len(_START_POSTURES) >= _START_POSTURES_MAX:
            _START_POSTURES.pop(next(iter(_START_POSTURES)))
        _START_POSTURES[key] = q
    return np.array(q)


def _solve_start_posture(kin: ArmKinematics, ik: DiffIK, q0: np.ndarray, p: np.ndarray,
                         z: np.ndarray, tol: float) -> np.ndarray:  # fmt: skip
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


_CTL_CONFIGS: dict[tuple, ControllerConfig] = {}
_CTL_CONFIGS_MAX = 64  # remembered controller configs (oldest dropped first)


def arm_controller_config(scn) -> ControllerConfig:  # scn: avic.scenario.Scenario
    """The scenario's controller config on the arm: dt = ``control_dt``, the σ model of
    the arm's loop for ``model = "builtin"``, and, for the impedance family, the mass rule
    (:func:`loop_mass`; ``mass_rule = "keep"`` refuses a mass the loop cannot resolve).
    Remembered per (controller, control_dt, k_e, servo bandwidth, mass rule): a validated
    replace and the mass rule's root finding, ~0.1-0.3 ms, saved per run."""
    arm = scn.arm
    key = (scn.controller, arm.control_dt, scn.stiffness.values, arm.servo_bandwidth,
           arm.mass_rule)  # fmt: skip
    cfg = _CTL_CONFIGS.get(key)
    if cfg is None:
        cfg = _arm_controller_config(scn)
        while len(_CTL_CONFIGS) >= _CTL_CONFIGS_MAX:
            _CTL_CONFIGS.pop(next(iter(_CTL_CONFIGS)))
        _CTL_CONFIGS[key] = cfg
    return cfg


def _arm_controller_config(scn) -> ControllerConfig:
    """The controller the arm loop builds (its period, its σ model, the mass rule), with
    every refusal naming the user's field (the scenario's preflight calls it too)."""
    arm = scn.arm
    dt = arm.control_dt
    try:
        cfg = scn.controller.replace(dt=dt)
    except AvicError as e:
        raise scenario_error(e, "arm.control_dt") from None
    if getattr(cfg, "model", None) == "builtin":
        cfg = cfg.replace(model="builtin-arm")
    if not isinstance(cfg, ImpedanceConfig):
        return cfg  # the mass rule needs the impedance family's m, b, k_p, k_d
    values = scn.stiffness.values
    i_max = max(range(len(values)), key=lambda i: values[i])
    k_e_max = float(values[i_max])
    m_need = loop_mass(cfg, k_e_max, dt, arm.servo_bandwidth)
    if m_need <= cfg.m:
        return cfg
    if arm.mass_rule == "keep":
        raise ConfigError(
            f"m = {cfg.m:g} kg is too small for arm.control_dt = {dt:g} s with k_e up to "
            f"{k_e_max:g} N/m (stiffness.values[{i_max}]; fastest contact pole "
            f"{fastest_pole(cfg, k_e_max):.4g} rad/s, above min({POLE_STEP_LIMIT} / "
            f"control_dt, arm.servo_bandwidth)); use m >= {m_need:.4g} kg or "
            "arm.mass_rule = 'auto'",
            field="controller.m",
        )
    try:
        return cfg.replace(m=m_need)
    except ConfigError as e:
        if e.field == "sigma" and isinstance(cfg, _AdaptiveConfig):
            bnd = cfg.replace(m=m_need, allow_unstable=True).bounds(cfg.k_e_design)
            raise ConfigError(
                f"{cfg.sigma:g} is outside the Routh-Hurwitz bounds {bnd} of the arm's loop: "
                f"with k_e up to {k_e_max:g} N/m (stiffness.values[{i_max}]) the mass rule "
                f"raises m to {m_need:.4g} kg (docs/arm.md); lower controller.sigma or "
                f"stiffness.values[{i_max}], or set controller.allow_unstable = true",
                field="controller.sigma",
            ) from None
        raise e.within("controller") from None


@dataclass(frozen=True)
class _Plan:
    """What :meth:`ArmEnv.reset` derives from a scenario's profiles and path on a scene
    (arrays read-only: shared by every run of the same scenario on the scene)."""

    t_ctl: np.ndarray  # (n+1,) [s]
    fd_all: np.ndarray  # (n+1,) desired force, capped at fd_limit [N]
    ke_all: np.ndarray  # (n+1,) surface stiffness [N/m]
    est: SurfaceEstimate
    p_s_all: np.ndarray  # (n+1, 3) points on the estimated surface [m]
    n_s_all: np.ndarray  # (n+1, 3) its normals
    z_all: np.ndarray  # (n+1, 3) planned tool axes
    tilt_sigma: float  # the tool axis plan's smoothing width [s]
    tip_all: np.ndarray  # (n+1, 3) tip targets at ê = 0 [m]
    p_start: np.ndarray  # (3,) the start tip position [m]
    # row i is what tick i needs: f_d, k_e, the tip target at ê = 0, the estimated normal
    # and the planned tool axis at i + 1, unit as the IK makes it (ik.unit_axes) (n, 11),
    # C-contiguous (read by _INPUTS_ROW)
    inputs: np.ndarray


_INPUTS_ROW = struct.Struct("11d").unpack_from
"""``_INPUTS_ROW(plan.inputs, 88 * i)``: row i of the run's inputs as 11 floats, read from the
array's bytes by one call (0.15 µs a tick, against 0.25 for a slice of a chunk's ``tolist``
and that ``tolist`` itself)."""


_PLANS_MAX = 8  # plans remembered per scene (oldest dropped first)


def _plan(scn, scene: ArmScene) -> _Plan:  # scn: avic.scenario.Scenario
    """The run's :class:`_Plan`, computed once per (profiles, path, surface, arm settings)
    on ``scene`` (about 0.5-1 ms of numpy per run saved; the same arrays bit for bit)."""
    key = (scn.duration, scn.force, scn.stiffness, scn.path, scn.eta, scn.surface, scn.arm)
    plans = scene.cache.setdefault("plans", {})
    plan = plans.get(key)
    if plan is None:
        plan = _make_plan(scn, scene)
        while len(plans) >= _PLANS_MAX:
            plans.pop(next(iter(plans)))
        plans[key] = plan
    return plan


def _make_plan(scn, scene: ArmScene) -> _Plan:
    arm = scn.arm
    dt = arm.control_dt
    n = round(scn.duration / dt)
    robot = arm.robot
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
    # the targets along the whole path on the estimated surface, evaluated once, with the
    # planned tool axis and the tip target that puts the sphere's centre where the
    # contact wants it whatever the axis (envs/arm/tool_axis.py)
    p_s_all, n_s_all = est.points_normals(xy_all[:, 0], xy_all[:, 1])
    z_all, tilt_sigma = plan_tool_axis(-n_s_all, dt, arm.tilt_rate)
    tip_all = tip_targets(p_s_all, n_s_all, z_all, robot.tool_radius)
    # start: the tool `gap` above the true surface at the path start, along its normal
    x0, y0 = xy_all[0]
    z_true0 = float(truth.height(x0, y0))
    n_true0 = np.asarray(truth.normal(x0, y0), dtype=float).reshape(3)
    p_start = tip_targets(np.array([x0, y0, z_true0]) + arm.gap * n_true0, n_true0, z_all[0],
                          robot.tool_radius)  # fmt: skip
    inputs = np.ascontiguousarray(
        np.column_stack([fd_all[:n], ke_all[:n], tip_all[1:], n_s_all[1:], unit_axes(z_all[1:])])
    )
    arrays = (t_ctl, fd_all, ke_all, p_s_all, n_s_all, z_all, tip_all, p_start, inputs)
    for a in arrays:
        a.setflags(write=False)
    return _Plan(t_ctl=t_ctl, fd_all=fd_all, ke_all=ke_all, est=est, p_s_all=p_s_all,
                 n_s_all=n_s_all, z_all=z_all, tilt_sigma=float(tilt_sigma), tip_all=tip_all,
                 p_start=p_start, inputs=inputs)  # fmt: skip


def _sensor_config(scene: ArmScene, cfg: FTSensorConfig, seed: int) -> FTSensorConfig:
    """``cfg`` calibrated with the tool identified on ``scene`` (where the configured tool
    mass or COM is unset) and the run's noise seed; remembered per (config, calibration,
    seed) on the scene (two validated replaces, ~0.15 ms, saved per run)."""
    mass, com = _tool_calibration(scene)
    key = (cfg, mass, com, seed)
    cfgs = scene.cache.setdefault("sensor_cfgs", {})
    out = cfgs.get(key)
    if out is None:
        out = cfg.calibrated(mass, com).replace(seed=seed)
        while len(cfgs) >= _PLANS_MAX:
            cfgs.pop(next(iter(cfgs)))
        cfgs[key] = out
    return out


ROW_R, ROW_F, ROW_TAU, ROW_TIP, ROW_Q, ROW_FC = 0, 9, 12, 15, 18, 25
"""Offsets in the row a tick reads from MuJoCo (:attr:`ArmEnv._read`): the sensor site's
orientation (9, row-major), the ideal force and torque readings (3 each), the tool tip (3),
q (7), then ``cfrc_ext[b, 3:6]`` of each surface body (3 each)."""


def row_reader(parts: tuple[np.ndarray, ...]) -> tuple[Callable[..., np.ndarray], np.ndarray]:
    """``(take, idx)``: ``take(idx, None, out, "clip")`` writes the current values of
    ``parts`` (float64 views of one ``MjData``'s arrays) one after the other into ``out``
    (n,), in one call. ``take`` is that of a flat view starting at the lowest of the parts
    (MuJoCo's arrays do not move while the data lives; ``idx`` reads exactly the parts'
    elements: checked here), or, where the parts do not allow it (not contiguous, not 8-byte
    apart), of their concatenation made per call. ``idx`` is within the view, so the mode
    changes nothing but the cost: ``"clip"`` writes into ``out`` directly, the default
    ``"raise"`` through a temporary copy (0.17 against 0.59 µs for a tick's 28 floats)."""
    addr = [p.__array_interface__["data"][0] for p in parts]
    lo = min(addr)
    ok = all(p.dtype == np.float64 and p.ndim == 1 and p.flags.c_contiguous for p in parts)
    if ok and all((a - lo) % 8 == 0 for a in addr):
        span = max(a + p.nbytes for a, p in zip(addr, parts, strict=True)) - lo
        base = np.lib.stride_tricks.as_strided(parts[addr.index(lo)], shape=(span // 8,),
                                               strides=(8,), writeable=False)  # fmt: skip
        idx = np.concatenate([(a - lo) // 8 + np.arange(p.size)
                              for a, p in zip(addr, parts, strict=True)])  # fmt: skip
        take: Callable[..., np.ndarray] = base.take
    else:
        idx = np.arange(sum(p.size for p in parts))

        def take(idx: np.ndarray, axis: None = None, out: np.ndarray | None = None,
                 mode: Literal["raise", "wrap", "clip"] = "raise") -> np.ndarray:  # fmt: skip
            flat = np.concatenate([np.ravel(p) for p in parts])
            return (
                flat.take(idx, axis, mode=mode) if out is None else flat.take(idx, axis, out, mode)
            )

    got = np.empty(len(idx))
    take(idx, None, got, "clip")
    if not np.array_equal(got, np.concatenate([np.ravel(p) for p in parts]), equal_nan=True):
        raise RuntimeError("row_reader: the view does not read the parts")
    return take, idx


def scene_row_reader(scene: ArmScene) -> tuple[Callable[..., np.ndarray], np.ndarray, int]:
    """:func:`row_reader` of what a tick of ``scene`` reads (ROW_*), built once per scene,
    and the number of surface bodies. Valid while the scene lives: MuJoCo's arrays do not
    hold their ``MjData`` (the scene does; the reader is kept in its cache)."""
    got = scene.cache.get("row_reader")
    if got is None:
        model, data = scene.model, scene.data
        sd = data.sensordata
        bodies = sorted({int(model.geom_bodyid[g]) for g in scene.surface_geoms})
        take, idx = row_reader((
            data.site_xmat[scene.site_ft], sd[scene.adr_force : scene.adr_force + 3],
            sd[scene.adr_torque : scene.adr_torque + 3], data.site_xpos[scene.site_tool],
            data.qpos[:7], *(data.cfrc_ext[b, 3:6] for b in bodies),
        ))  # fmt: skip
        got = scene.cache["row_reader"] = (take, idx, len(bodies))
    return got


class ArmEnv:
    """The arm as an environment: ``reset(scn, seed) -> Obs``, ``step(action) -> Obs``
    (:mod:`avic.envs.env`; the tick of the module docstring, split at the controller).

    ``reset`` compiles the scene (or reuses the one given), puts the tool ``arm.gap`` above
    the true surface at the path start with its axis along the estimated normal, and
    returns the first observation (steps 1-2 of the tick at t = 0). ``step(action)``
    does steps 4-5 with the action held over one ``control_dt`` and returns the next
    observation; it retracts the tool and stops when the true force exceeds
    ``arm.force_limit``, and stops when the action is not finite or MuJoCo diverges
    (``obs.done``, ``obs.stop_reason``). After ``done``, ``step`` raises.

    Collisions: only the tool side (tool sphere, stem, F/T housing) collides with the
    surface while the arm's links are far from it; a guard measures the distance of every
    link to every surface geom (``mj_geomDistance``) every ``GUARD_PERIOD`` and turns the
    links' collisions on for the rest of the run once one is nearer than ``GUARD_MARGIN``
    (the physics is then the compiled model's). Far links have no contacts, so the run is
    the same as with full collision (``tests/test_arm_tick.py``); ``mj_step`` is about
    2 µs cheaper (docs/performance.md). The smallest distance seen (capped at the margin)
    is the trace's ``arm_clearance``, a health check (``avic.health``). The links'
    collisions are on again when a run ends.

    Attributes after ``reset``: ``scene`` (the compiled :class:`ArmScene`), ``model``,
    ``data``, ``dt`` (= ``arm.control_dt``), ``n`` (ticks of the run), ``e0`` (ê at the
    start, to reset a controller with), ``tick`` (the index of the current observation),
    ``clearance`` (the guard's smallest link-surface distance so far [m]),
    ``guard_time`` (when the guard turned the links' collisions on [s]; None: never).

    Args:
        scene: a compiled scene to reuse for every reset (default: built per reset).
        profile: if given, the stations of the tick are timed into it (the rest of a
            loop's stations, ``controller`` and ``record``, are the caller's).
        collision: ``"tool"`` (the guarded tool-only collision above) or ``"full"`` (every
            collision on all the time; the guard still measures).
    """

    def __init__(self, scene: ArmScene | None = None, profile: LoopProfile | None = None,
                 collision: Literal["tool", "full"] = "tool") -> None:  # fmt: skip
        if collision not in ("tool", "full"):
            raise ConfigError(f"must be 'tool' or 'full', got {collision!r}", field="collision")
        self.collision = collision
        self._scene_arg = scene
        self.profile = profile
        self.clearance = math.inf
        self.guard_time: float | None = None
        self.scene: ArmScene | None = None
        self.dt = 0.0
        self.e0 = 0.0
        self.n = 0
        self.tick = 0
        self._done = True

    # -- reset -----------------------------------------------------------------------------
    def reset(self, scn, seed: int | None = None) -> Obs:  # scn: avic.scenario.Scenario
        """Start a run of ``scn`` on the arm (``seed`` replaces ``scn.seed``)."""
        from avic import robot_assets as ra

        if seed is not None:
            scn = scn.replace(seed=seed)
        self.scn = scn
        arm = scn.arm
        dt = arm.control_dt
        self.dt = dt
        self.n_sub = round(dt / arm.physics_dt)
        self.n = round(scn.duration / dt)
        scene = self._scene_arg or build_scene(scn)
        self.scene = scene
        self.model, self.data = model, data = scene.model, scene.data
        robot = arm.robot
        self.robot = robot
        if scene.proxy is not None:  # as built: the proxy's pose and its foot point
            b = scene.proxy.body_id
            pose0 = scene.cache.setdefault(
                "proxy_pose0", (model.body_pos[b].copy(), model.body_quat[b].copy())
            )
            model.body_pos[b], model.body_quat[b] = pose0
            scene.proxy.reset()
        ra.reset_home(model, data)
        # the kinematics and IK of this scene, built once per arm config (reset below)
        ik = scene.cache.get(("ik", robot))
        if ik is None:
            ik = scene.cache[("ik", robot)] = DiffIK(ArmKinematics(robot))
        kin = ik.kin
        self.ik = ik

        # gravity compensation with the calibration the controller believes: the configured
        # tool mass and COM, or (unset) the tool identified from the model
        sensor_cfg = _sensor_config(scene, arm.sensor, arm.sensor.seed + scn.seed)
        self.sensor = FTSensor(sensor_cfg)
        faults = arm.faults
        self.faults = faults
        self.sensor_faults = SensorFaults(faults, dt) if faults.active else None
        self.shift_adr = int(model.jnt_qposadr[scene.mount.joint_id])
        # the spring's rest position as compiled (a surface-shift fault of an earlier run on
        # this scene may have moved it)
        model.qpos_spring[self.shift_adr] = scene.cache.setdefault(
            "qpos_spring0", float(model.qpos_spring[self.shift_adr])
        )

        # time profiles, targets, tool axes and the start point: once per scenario and scene
        plan = _plan(scn, scene)
        self.truth, self.est, self.tilt_sigma = scene.surface, plan.est, plan.tilt_sigma
        self.t_ctl, self.fd_all, self.ke_all = plan.t_ctl, plan.fd_all, plan.ke_all
        ke_all = plan.ke_all
        p_s_all, n_s_all, z_all, tip_all = plan.p_s_all, plan.n_s_all, plan.z_all, plan.tip_all
        self.p_s_all, self.n_s_all, self.z_all, self.tip_all = p_s_all, n_s_all, z_all, tip_all
        truth, est, p_start = scene.surface, plan.est, plan.p_start
        n_est0 = n_s_all[0]
        q_start = _start_posture(kin, ik, np.asarray(robot.home), p_start, z_all[0])
        data.qpos[:7] = q_start
        data.qvel[:] = 0.0
        data.ctrl[:7] = q_start
        # collisions: the tool side only while the guard sees the links far (class docstring)
        self._links_on = self.collision == "full" or not scene.link_geoms
        scene.set_link_collision(self._links_on)
        mujoco.mj_forward(model, data)
        ik.reset(q_start)
        self.clearance = math.inf
        self.guard_time = None
        self._guard_every = max(1, round(GUARD_PERIOD / dt))
        self._guard_next = 0
        self._guard_pre = scene_guard_bounds(scene)
        self.e0 = float((tip_all[0] - p_start) @ n_est0)  # ê: along −n̂ from the estimated surface
        set_stiffness(model, scene.mount, float(ke_all[0]))
        self.z_tool0 = float(p_start[2])

        # (n, 11) row i what tick i needs (_Plan.inputs; a buffer for _INPUTS_ROW)
        self.inputs: Any = plan.inputs

        # what every tick needs, unpacked in one go (plain floats: docs/performance.md)
        sd = data.sensordata
        self._c = (
            model, data, ik, self.sensor.update_row, self.sensor_faults, truth.height_normal_at,
            scene.adr_force, scene.adr_torque, sd,
            data.site_xmat[scene.site_ft], data.site_xpos[scene.site_tool],  # views: current
            data.qpos[:7], data.qvel[:7], scene.tool_geom, frozenset(scene.surface_geoms),
            est.kind == "plane", est.offset, est.z_plane - est.offset * 1.0, self.z_tool0,
            np.zeros(6), arm.force_limit, self.sensor,
        )  # fmt: skip
        self._sensor_timeout = arm.sensor_timeout
        # what a tick reads from MuJoCo, one row of floats (ROW_* offsets): the sensor's
        # orientation, its force and torque readings, the tool tip, q, the contact force on
        # each surface body (cfrc_ext[3:6])
        self._take, self._idx, _ = scene_row_reader(scene)
        self._vbuf = np.empty(len(self._idx))
        self._proxy = scene.proxy
        self._mount = scene.mount
        self._t_fresh = 0.0  # time of the last fresh, finite sensor sample [s]
        ff = scene.cache.get(("ff", robot))  # one array per robot: the IK's servo constants
        if ff is None:
            ff = scene.cache[("ff", robot)] = np.asarray(robot.kv, dtype=float) / np.asarray(
                robot.kp, dtype=float
            )
            ff.setflags(write=False)
        self._shifting = bool(faults.surface_shift)
        self._shift_now = 0.0
        self._k_prev = float(ke_all[0])
        self._clock = time.perf_counter if self.profile is not None else _no_clock
        self._s = (
            ik, ik.step_fast, data.qpos[:7], data.ctrl[:7], ff, arm.force_limit,
            arm.sensor_timeout, model, data, self.n_sub, data.qpos, warning_bytes(data), dt,
            self._clock, mujoco.mj_step if scene.proxy is None else scene.proxy.step,
        )  # fmt: skip
        # the F/T sensor's stage only on a tick's last substep, the one whose values the
        # tick reads (sensordata, cfrc_ext): the other substeps with mjDSBL_SENSOR, which
        # skips mj_sensorPos/Vel/Acc and the mj_rnePostConstraint the force sensor needs,
        # nothing the dynamics use (the same trajectory bit for bit: tests/test_fastpaths.py)
        opt = model.opt
        # (the compiled flags, kept with the scene: restored by _simulate whatever happens)
        self._flags = scene.cache.setdefault("disableflags", opt.disableflags)
        opt.disableflags = self._flags
        self._split = (opt, self._flags, self._flags | _NO_SENSOR) if (
            _SENSORS_LAST_ONLY and self.n_sub > 1 and scene.proxy is None and model.nsensor
        ) else None  # fmt: skip
        self.t_phys = self.t_sens = self.t_surf = self.t_cont = self.t_ik = 0.0
        self.tick = 0
        self._done = False
        self._sense(0)
        return self._obs_now()

    # -- the tick --------------------------------------------------------------------------
    def _sense(self, i: int) -> None:
        """Steps 1-2 of tick ``i``: stiffness and surface faults at t_i, the sensor, the
        surface under the tool, the true contact force. Keeps the observation's values as
        floats: ``_rec`` (what the trace records, in :class:`_Rows`' order, without ê and
        the controller's fields) and ``_head`` (the rest; :meth:`_obs_now` makes the
        :class:`Obs` of them when a caller asks)."""
        (model, data, _ik, update, sensor_faults, truth_hn, _a_f, _a_t, _sd, _xmat_ft, _xpos,
         _qpos7, qvel7, tool_geom, surf_geoms, plane_est, offset, zest_plane, z_tool0, cbuf,
         force_limit, sensor) = self._c  # fmt: skip
        proxy = self._proxy
        clock = self._clock
        t = i * self.dt
        if i < self.n:
            row = _INPUTS_ROW(self.inputs, 88 * i)  # the per-tick inputs as floats
            self._row = row
            f_d, k_e = row[0], row[1]
        else:  # the end of the run: the last observation
            f_d, k_e = float(self.fd_all[i]), float(self.ke_all[i])
        if k_e != self._k_prev:
            set_stiffness(model, self._mount, k_e)
            self._k_prev = k_e
        if self._shifting:
            dz = surface_shift_at(self.faults, t)
            if dz != self._shift_now:  # move the spring's rest position: a gap or a lifted section
                model.qpos_spring[self.shift_adr] = dz
                self._shift_now = dz
        shift_now = self._shift_now
        # 1. sensor -> measured normal force along the estimate's normal
        c0 = clock()
        self._take(self._idx, None, self._vbuf, "clip")  # (row_reader: "clip" is the cheap mode)
        v = self._vbuf.tolist()  # R (9), f, τ, tool tip, q (7), contact force (ROW_*)
        w = update(t, v)
        fresh = True
        if sensor_faults is not None:
            w = sensor_faults.apply_values(t, w)
            fresh = sensor_faults.fresh
        self._v, self._w = v, w
        R = v
        w0, w1, w2, w3, w4, w5 = w
        fwx = R[0] * w0 + R[1] * w1 + R[2] * w2  # R_ws @ w[:3]
        fwy = R[3] * w0 + R[4] * w1 + R[5] * w2
        fwz = R[6] * w0 + R[7] * w1 + R[8] * w2
        c1 = clock()
        ptx, pty, ptz = v[ROW_TIP : ROW_TIP + 3]
        h, nx, ny, nz = truth_hn(ptx, pty)
        if proxy is not None and proxy.normal_world is not None:  # the normal at the contact
            nx, ny, nz = proxy.normal_world
        if plane_est:
            nex, ney, nez, zest = 0.0, 0.0, 1.0, zest_plane
            pex, pey = ptx, pty
        else:
            nex, ney, nez, zest = nx, ny, nz, h - offset * nz
            pex, pey = ptx - offset * nx, pty - offset * ny
        f_meas = -(fwx * nex + fwy * ney + fwz * nez) / math.sqrt(nex * nex + ney * ney + nez * nez)
        valid = math.isfinite(f_meas)
        if valid and fresh:
            self._t_fresh = sensor.last_sample_time
        # 2. ground truth
        c2 = clock()
        fcx, fcy, fcz, n_con = contact_force_total(model, data, tool_geom, surf_geoms,
                                                   v[ROW_FC:], cbuf)  # fmt: skip
        f_true = -(fcx * nx + fcy * ny + fcz * nz) / math.sqrt(nx * nx + ny * ny + nz * nz)
        in_contact = bool(n_con and f_true > 0.0)
        if self.profile is not None:
            c3 = clock()
            self.t_sens += c1 - c0
            self.t_surf += c2 - c1
            self.t_cont += c3 - c2
        self.tick = i
        done = i >= self.n
        self._done = done
        if done:
            self._end()
        self._f_true = f_true
        self._rec: tuple[Any, ...] = (
            f_meas, f_true, z_tool0 - h - shift_now, z_tool0 - zest, in_contact,
            *v[ROW_Q : ROW_Q + 7], ptx, pty, ptz, nex, ney, nez, fwx, fwy, fwz,
            R[0] * w3 + R[1] * w4 + R[2] * w5, R[3] * w3 + R[4] * w4 + R[5] * w5,
            R[6] * w3 + R[7] * w4 + R[8] * w5, t - self._t_fresh, fcx, fcy, fcz,
        )  # fmt: skip
        # what the trace records of this tick besides v and w (_Rows' order)
        self._tail = (
            f_meas, f_true, z_tool0 - h - shift_now, z_tool0 - zest, in_contact, nex, ney,
            nez, t - self._t_fresh, fcx, fcy, fcz,
        )  # fmt: skip
        self._head = (
            t, f_d, k_e, z_tool0 - ptz, (pex - ptx) * nex + (pey - pty) * ney + (zest - ptz) * nez,
            valid, f_true > force_limit, done, pex, pey, zest, tuple(qvel7.tolist()),
        )  # fmt: skip

    def _obs_now(self, done: bool | None = None, stop_reason: str = "") -> Obs:
        """The :class:`Obs` of the current tick (:meth:`_sense`'s values; ``done``,
        ``stop_reason`` to override)."""
        (f_meas, f_true, x_e, x_ref, in_contact, q0, q1, q2, q3, q4, q5, q6, ptx, pty, ptz,
         nex, ney, nez, fwx, fwy, fwz, twx, twy, twz, age, fcx, fcy, fcz) = self._rec  # fmt: skip
        t, f_d, k_e, x, e, valid, saturated, done_now, pex, pey, zest, qd = self._head
        return make_obs(
            t, f_d, k_e, f_meas, f_true, x, x_e, x_ref, e, in_contact, valid, saturated, age,
            done_now if done is None else done, stop_reason, (ptx, pty, ptz), (nex, ney, nez),
            (pex, pey, zest), (fwx, fwy, fwz), (twx, twy, twz), (fcx, fcy, fcz),
            (q0, q1, q2, q3, q4, q5, q6), qd,
        )  # fmt: skip

    def _stop(self, reason: str) -> Obs:
        """The last observation again, now done with ``reason`` (the run stopped)."""
        self._stop_reason = reason
        self._done = True
        self._end()
        return self._obs_now(done=True, stop_reason=reason)

    def step(self, action: Action) -> Obs:
        """Hold ``action`` (ê, :class:`NormalOffset` or :class:`ToolTarget`) for one tick."""
        if self._done:
            raise SimulationError("the run is over; reset the environment", reason="done")
        obs = self._tick(action)
        return self._obs_now() if obs is None else obs

    def _tick(self, action: Action) -> Obs | None:
        """:meth:`step` without the new :class:`Obs`: ``None`` after steps 4-5 and 1-2 of
        the next tick (its values in ``_rec``/``_head``), or the stop's observation.
        (:func:`simulate_arm` calls this and reads the floats.)"""
        (_ik, ik_step, qpos7, ctrl7, ff, force_limit, sensor_timeout, model, data, n_sub, qpos,
         warn, dt, clock, phys) = self._s  # fmt: skip
        i = self.tick
        t = i * dt
        _f_d, _k_e, tx, ty, tz, nsx, nsy, nsz, pzx, pzy, pzz = self._row
        c4 = clock()
        e_hat = action if type(action) is float else normal_offset(action)
        if e_hat is not None:
            if not math.isfinite(e_hat):
                return self._stop(f"the controller returned {e_hat!r} at t = {t:.3f} s")
            # 4. target for the next period: path point on the estimated surface, ê along −n̂
            ptgx, ptgy, ptgz = tx - e_hat * nsx, ty - e_hat * nsy, tz - e_hat * nsz
            zx, zy, zz = pzx, pzy, pzz  # the planned tool axis (unit: _Plan.inputs)
            axis_unit = True
        else:  # a ToolTarget (normal_offset refuses anything else)
            target = cast(ToolTarget, action)
            ptgx, ptgy, ptgz = (float(v) for v in target.position)  # type: ignore[union-attr]
            zx, zy, zz = (pzx, pzy, pzz) if target.axis is None else (float(v) for v in target.axis)
            axis_unit = target.axis is None
            if not all(map(math.isfinite, (ptgx, ptgy, ptgz, zx, zy, zz))):
                return self._stop(f"the tool target is not finite at t = {t:.3f} s")
        ik_step(
            qpos7, ptgx, ptgy, ptgz, zx, zy, zz, dt, ctrl7, ff, axis_unit
        )  # and the servo command
        c5 = clock()
        self.t_ik += c5 - c4
        # safety: bounded true force and a seeing sensor, or retract and stop
        f_true = self._f_true
        if f_true > force_limit:
            self._retract(ptgx, ptgy, ptgz, nsx, nsy, nsz)
            return self._stop(
                f"true contact force {f_true:.1f} N exceeded the limit {force_limit:g} N at t = {t:.3f} s"
            )
        t_fresh = self._t_fresh
        if t - t_fresh > sensor_timeout:  # blind: NaN, dropout or no new sample
            self._retract(ptgx, ptgy, ptgz, nsx, nsy, nsz)
            return self._stop(
                f"sensor blind for {1e3 * (t - t_fresh):.0f} ms (no fresh finite reading "
                f"since t = {t_fresh:.3f} s; arm.sensor_timeout = {sensor_timeout:g} s) "
                f"at t = {t:.3f} s"
            )
        if i >= self._guard_next:  # the collision guard (class docstring)
            self._guard(t)
        # 5. physics
        split = self._split
        if split is None:
            phys(model, data, n_sub)
        else:
            opt, f_on, f_off = split
            opt.disableflags = f_off
            phys(model, data, n_sub - 1)
            opt.disableflags = f_on
            phys(model, data, 1)
        bad = not math.isfinite(qpos[0]) or warn[0].tobytes() != warn[1]  # (warning_bytes)
        self.t_phys += clock() - c5
        if bad:
            return self._stop(_diverged(data, t))
        self._sense(i + 1)
        return None

    def _guard(self, t: float, need: np.ndarray | None = None) -> None:
        """Measure the arm links' distance to the surface; turn their collisions on when one
        is nearer than GUARD_MARGIN. Positions as of the last step (one physics step old).
        Only the pairs the pre-check (:func:`guard_bounds`) cannot place beyond the margin
        are measured: the others' capped distance is exactly the margin (``need``: the
        pre-check's (K,) mask when the caller has made it already)."""
        scene = self.scene
        assert scene is not None
        model, data = self.model, self.data
        dist = mujoco.mj_geomDistance
        near = GUARD_MARGIN
        W, b, pairs, xpos = self._guard_pre
        if need is None:  # (K,): the pairs the pre-check cannot place beyond the margin
            need = W.dot(xpos) < b
        if np.count_nonzero(need):  # (cheaper than need.any())
            for k in need.nonzero()[0].tolist():
                g, s = pairs[k]
                d = dist(model, data, g, s, GUARD_MARGIN, None)
                if d < near:
                    near = d
        if near < self.clearance:
            self.clearance = near
        if near < GUARD_MARGIN and not self._links_on:
            scene.set_link_collision(True)
            self._links_on = True
            self.guard_time = t
        self._guard_next = self.tick + self._guard_every

    def _end(self) -> None:
        """The run is over: the compiled model's collisions again (for the scene's next user)."""
        if self.scene is not None and not self._links_on:
            self.scene.set_link_collision(True)
            self._links_on = True

    def _retract(self, px: float, py: float, pz: float, nx: float, ny: float, nz: float) -> None:
        """Move the tool 2 cm off the target along the estimated normal (a clean stop)."""
        from avic import robot_assets as ra

        p_up = np.array([px, py, pz]) + 0.02 * np.array([nx, ny, nz])
        _retract(self.scene, self.ik, ra, self.robot, p_up, -np.array([nx, ny, nz]), self.dt,
                 self.n_sub)  # fmt: skip


def simulate_arm(
    scn, controller=None, observer=None, *, scene: ArmScene | None = None,
    profile: LoopProfile | None = None, collision: Literal["tool", "full"] = "tool",
) -> Trace:  # fmt: skip
    """Run scenario ``scn`` (an ``avic.scenario.Scenario``) on the arm; return the trace.

    A thin loop over :class:`ArmEnv`: the controller steps on each observation's desired
    and measured force, its ê is the action (a NaN reading is never passed on: the last
    finite one is held, docs/robustness.md).

    Args:
        controller: a controller object (reset here) whose period ``dt`` is
            ``scn.arm.control_dt`` (a :class:`ConfigError` otherwise); default: built from
            ``scn.controller`` (:func:`arm_controller_config`).
        observer: optional ``RunObserver`` (``start``/``update``/``finish``).
        scene: a compiled scene to reuse (it is reset); default: one of the scenes this
            process compiled for the same :func:`scene_key` that no run holds, or a new one
            (kept for the next run of that key after this one ends).
        profile: if given, the loop marks its stations with ``perf_counter`` and adds the
            time per station to it; the trace is the same as without it
            (``tests/test_fastpaths.py``).
        collision: :class:`ArmEnv`'s collision mode (the guarded tool-only default, or
            ``"full"``).
    """
    arm = scn.arm
    dt = arm.control_dt
    if controller is None:
        controller = build(arm_controller_config(scn))
    else:
        check_period(controller, dt, where="arm's control_dt")
    if scene is None:
        key, own = _checkout_scene(scn)
        trace = _simulate(scn, controller, observer, own, profile, collision)
        _checkin_scene(key, own)
        return trace
    return _simulate(scn, controller, observer, scene, profile, collision)


def _simulate(scn, controller, observer, scene: ArmScene, profile: LoopProfile | None,
              collision: Literal["tool", "full"]) -> Trace:  # fmt: skip
    """:func:`simulate_arm` on ``scene`` (the controller built or checked)."""
    arm = scn.arm
    dt = arm.control_dt
    env = ArmEnv(scene=scene, profile=profile, collision=collision)
    clock = time.perf_counter if profile is not None else _no_clock
    env.reset(scn)
    controller.reset(e0=env.e0)
    n = env.n

    # preallocated trace
    every = arm.record_every
    m_rec = len(range(0, n, every))
    fields = tuple(getattr(controller, "RECORD_FIELDS", ()))
    cols = {name: np.zeros(m_rec) for name in
            ("t", "fd_raw", "fd_smooth", "f_meas", "f_true", "x", "x_e", "x_ref", "e_hat", "k_e")}  # fmt: skip
    contact = np.zeros(m_rec, dtype=bool)
    ctl_rec = {name: np.zeros(m_rec) for name in fields}
    breaks = tuple(sorted(set(scn.force.breakpoints) | set(scn.stiffness.breakpoints)))
    trace = Trace(t=cols["t"], fd_raw=cols["fd_raw"], fd_smooth=cols["fd_smooth"],
                  f_meas=cols["f_meas"], f_true=cols["f_true"], x=cols["x"], x_e=cols["x_e"],
                  x_ref=cols["x_ref"], e_hat=cols["e_hat"], k_e=cols["k_e"], contact=contact,
                  controller=ctl_rec, q=np.zeros((m_rec, 7)), p_tool=np.zeros((m_rec, 3)),
                  p_ref=np.zeros((m_rec, 3)), n_est=np.zeros((m_rec, 3)),
                  f_sensor=np.zeros((m_rec, 3)), tau_sensor=np.zeros((m_rec, 3)),
                  sensor_age=np.zeros(m_rec), f_contact=np.zeros((m_rec, 3)),
                  breakpoints=breaks)  # fmt: skip
    if observer is not None:
        from avic.core.config import to_dict

        observer.start(RunInfo(name=scn.name, level="arm", model=env.model, scenario=to_dict(scn),
                               dt_record=dt * every))  # fmt: skip
    fd_mode = "field" if "fd_smooth" in fields else "attr" if hasattr(controller, "fd_smooth") else "raw"  # fmt: skip
    rec = _Rows(trace, fields, fd_mode, every, env.t_ctl, env.fd_all, env.ke_all, env.tip_all,
                env.n_s_all, env.z_tool0, len(env._vbuf), scene.cache)  # fmt: skip
    get_ctl = _getter(fields + (("fd_smooth",) if fd_mode == "attr" else ()))
    obs_every = max(1, round(0.1 / (dt * every)))
    loop = _loop_lean if _LEAN else _loop_env
    t_start = clock()
    try:
        with mujoco_timer_off():  # MuJoCo's profiling clock off (3.8 µs a 200 Hz tick)
            stop, ticks, t_ctl, t_rec, last_obs = loop(env, controller, rec, observer, trace, get_ctl,
                                                       obs_every, every, profile is not None)  # fmt: skip
    finally:
        env.model.opt.disableflags = env._flags  # (ArmEnv._split)
    j = rec.flush()
    if stop:
        trace = _truncate(trace, j, stop)
    trace = dataclasses.replace(trace, arm_clearance=env.clearance)
    if observer is not None:
        if last_obs < j:
            observer.update(trace, last_obs, j)
        observer.finish(trace)
    if profile is not None:
        wall = clock() - t_start
        stations = (env.t_phys, env.t_sens, env.t_surf, env.t_cont, t_ctl, env.t_ik, t_rec)
        profile.physics += env.t_phys
        profile.sensor += env.t_sens
        profile.surface += env.t_surf
        profile.contact += env.t_cont
        profile.controller += t_ctl
        profile.ik += env.t_ik
        profile.record += t_rec
        profile.other += wall - sum(stations)
        profile.wall += wall
        profile.ticks += ticks  # a stopped tick counts
    return trace


_LEAN = True
"""simulate_arm runs :func:`_loop_lean` (False: :func:`_loop_env`, the reference it is
tested against, ``tests/test_fastpaths.py``)."""


def _loop_env(env: ArmEnv, controller, rec: _Rows, observer, trace: Trace, get_ctl,
              obs_every: int, every: int, prof: bool) -> tuple[str, int, float, float, int]:  # fmt: skip
    """The loop of :func:`simulate_arm` over :meth:`ArmEnv._tick`: ``(stop reason, ticks
    run (a stopped one counts), controller time, recording time, rows given to the
    observer)``; the env's station times are in ``env.t_*``."""
    n = env.n
    clock = time.perf_counter if prof else _no_clock
    pack, cooked, rb = rec.pack, rec.cooked_bytes, rec.row_bytes
    ctl_step = controller.step
    env_tick = env._tick  # env.step without building the Obs: the loop reads the floats
    isfinite = math.isfinite
    t_ctl = t_rec = 0.0
    f_last_good = 0.0
    last_obs = 0
    j = 0  # rows recorded
    env.t_phys = env.t_sens = env.t_surf = env.t_cont = env.t_ik = 0.0  # the loop's stations
    stopped: Obs | None = None
    for i in range(n):
        # 3. controller (a NaN reading is never passed on: the last finite one is held)
        row = env._rec  # the observation's recorded values (f_meas first), f_d in _head
        f_meas = row[0]
        if isfinite(f_meas):
            f_last_good = f_meas
        c3 = clock()
        e_hat = ctl_step(env._head[1], f_last_good)
        c4 = clock()
        t_ctl += c4 - c3
        if i % every == 0 and isfinite(e_hat):
            rec.raw[rec.nb] = env._vbuf
            pack(cooked, rb * rec.nb, *env._w, *env._tail, e_hat, *get_ctl(controller))
            rec.nb += 1
            j += 1
            if rec.nb >= _CHUNK:
                rec.flush()
            if observer is not None and j - last_obs >= obs_every:
                rec.flush()
                observer.update(trace, last_obs, j)
                last_obs = j
            t_rec += clock() - c4
        stopped = env_tick(e_hat)  # 4-5, then 1-2 of the next tick
        if stopped is not None or env._done:
            break
    stop = "" if stopped is None else stopped.stop_reason
    return stop, env.tick + (1 if stop else 0), t_ctl, t_rec, last_obs


def _loop_lean(env: ArmEnv, controller, rec: _Rows, observer, trace: Trace, get_ctl,
               obs_every: int, every: int, prof: bool) -> tuple[str, int, float, float, int]:  # fmt: skip
    """:func:`_loop_env` fused into one function: :meth:`ArmEnv._tick` and
    :meth:`ArmEnv._sense` inlined on local variables, without the observation's tuples (only
    the recorded row), the station marks only when ``prof``. The same operations on the
    same numbers in the same order: the trace is :func:`_loop_env`'s bit for bit
    (``tests/test_fastpaths.py``); stops, the guard's exact part and the retract go
    through the env. Inline too: the sensor's short path (:meth:`FTSensor.update_row`
    without filter, delay or faults, on its :meth:`~FTSensor.direct_state`, handed back at
    the end) and a level plane's height and normal (``constant_height_normal``), the
    normals' lengths where they are constant."""
    (model, data, _ik, update, sensor_faults, truth_hn, _a_f, _a_t, _sd, _xmat_ft, _xpos_tool,
     _qpos7, _qvel7, tool_geom, surf_geoms, plane_est, offset, zest_plane, z_tool0, cbuf,
     _fl, sensor) = env._c  # fmt: skip
    (_ik, ik_step, qpos7, ctrl7, ff, force_limit, sensor_timeout, _m, _d, n_sub, _qpos, warn, dt,
     _clock, phys) = env._s  # fmt: skip
    clock = time.perf_counter
    w_view, w_clear = warn  # MuJoCo's warning counters: warning_bytes
    n = env.n
    proxy, mount, inputs = env._proxy, env._mount, env.inputs
    read_inputs = _INPUTS_ROW  # the per-tick inputs as floats
    take, idx = env._take, env._idx  # the row read from MuJoCo (ROW_*)
    vbuf = env._vbuf  # where a tick that is not recorded reads it
    raw_rows = rec.raw_rows  # where a recorded one does
    contacts = data.contact  # a live view: its length follows ncon
    # one surface body: contact_force_total's common case inline (every contact a
    # tool-surface one: the body's cfrc_ext, in the row), the function otherwise
    one_body = len(idx) == ROW_FC + 3
    shifting, faults, shift_adr = env._shifting, env.faults, env.shift_adr
    ctl_step = controller.step
    # an ImpedanceController's own fast stepper (its per-dt part on closure variables, its
    # slow part the law's own: ImpedanceController.fast_stepper), else its step
    fast = controller.fast_stepper() if isinstance(controller, ImpedanceController) else None
    if fast is not None:
        ctl_step, law_sync = fast.step, fast.sync
    # its recorded fields (rec.fields, _Rows) in RECORD_FIELDS' order: the stepper writes them
    # into the row after the loop's own floats (FastStepper.record_into)
    law_rec = fast.record_into if (fast is not None and rec.fd_mode == "field"
                              and rec.fields == ImpedanceController.RECORD_FIELDS) else None  # fmt: skip
    if fast is not None and law_rec is not None:  # (Δb, Δk per block: FastStepper.derive_rows)
        rec.derive = fast.derive_rows
    pack, cooked, rb = rec.pack, rec.cooked_bytes, rec.row_bytes  # a recorded row, packed
    # (with the stepper's fields: its first _HEAD floats, then FastStepper.record_into)
    pack_head, head_bytes = _PACK_HEAD, 8 * _HEAD
    jb = 0  # rows buffered in rec
    isfinite, sqrt = math.isfinite, math.sqrt
    # the guard's pre-check (ArmEnv._guard: its exact part only when a pair needs it)
    g_W, g_b, _pairs, g_x = env._guard_pre
    g_dot = g_W.dot
    less = np.less
    # the pre-check's rows and mask into buffers (W x < b by operator: 1.5 against 0.85 µs),
    # any of the mask by its list (count_nonzero: 0.36 against 0.20 µs)
    g_out, g_need = np.empty(len(g_b)), np.empty(len(g_b), dtype=bool)
    guard_every = env._guard_every
    split = env._split
    opt, f_on, f_off = split if split is not None else (env.model.opt, 0, 0)
    # the sensor's short path (no filter, no delay, no faults) inline on local variables:
    # FTSensor.update_row's operations in its order, its state handed back at the end
    s_inline = sensor.direct and sensor_faults is None
    if s_inline:
        (s_t0, s_period, s_k, (s_gx, s_gy, s_gz), s_m, (s_cx, s_cy, s_cz),
         (s_b0, s_b1, s_b2, s_b3, s_b4, s_b5), s_noisy, s_noise, s_nj, s_nn,
         s_gz_only) = sensor.direct_state()  # fmt: skip
    floor = math.floor
    # a constant true surface (a level plane): its height and normal once; the normals'
    # lengths once where the normal is constant
    hn_const = env.truth.constant_height_normal() if proxy is None else None
    zest = zest_plane  # (the estimate's height under the tool, a plane estimate's constant)
    if hn_const is not None:
        h, nx, ny, nz = hn_const
        n_len = sqrt(nx * nx + ny * ny + nz * nz)
    # tick 0 as ArmEnv.reset sensed it
    rec.raw[0] = vbuf
    w0, w1, w2, w3, w4, w5 = env._w  # the sensor's output
    (f_meas, _f_true, x_e, x_ref, in_contact, nex, ney, nez, age, fcx, fcy,
     fcz) = env._tail  # fmt: skip
    f_true, t_fresh, k_prev, shift_now = env._f_true, env._t_fresh, env._k_prev, env._shift_now
    f_d, k_e, tx, ty, tz, nsx, nsy, nsz, pzx, pzy, pzz = env._row
    # x_e and x_ref constant: a level plane, a plane estimate and no surface shift
    xs_const = hn_const is not None and plane_est and not shifting
    guard_next = env._guard_next
    t_ctl = t_rec = t_phys = t_sens = t_surf = t_cont = t_ik = 0.0
    c0 = c1 = c2 = c3 = c4 = c5 = 0.0
    f_last_good = 0.0
    last_obs = 0
    j = 0  # rows recorded
    stop = ""
    i = 0
    t = 0 * dt  # (i dt: set for the next tick at its sensing)
    for i in range(n):
        # 3. controller (a NaN reading is never passed on: the last finite one is held)
        if isfinite(f_meas):
            f_last_good = f_meas
        if prof:
            c3 = clock()
        e_hat = ctl_step(f_d, f_last_good)
        if prof:
            c4 = clock()
            t_ctl += c4 - c3
        if i % every == 0 and isfinite(e_hat):
            if law_rec is not None:  # RECORD_FIELDS from the stepper
                o = rb * jb
                pack_head(cooked, o, w0, w1, w2, w3, w4, w5, f_meas, f_true, x_e, x_ref,
                          in_contact, nex, ney, nez, age, fcx, fcy, fcz, e_hat)  # fmt: skip
                law_rec(cooked, o + head_bytes)
            else:
                if fast is not None:  # the recorded fields read the controller
                    law_sync()
                pack(cooked, rb * jb, w0, w1, w2, w3, w4, w5, f_meas, f_true, x_e, x_ref,
                     in_contact, nex, ney, nez, age, fcx, fcy, fcz, e_hat, *get_ctl(controller))  # fmt: skip
            j += 1
            jb += 1
            if jb >= _CHUNK:
                rec.nb = jb
                rec.flush()
                jb = 0
            if observer is not None and j - last_obs >= obs_every:
                rec.nb = jb
                rec.flush()
                jb = 0
                observer.update(trace, last_obs, j)
                last_obs = j
            if prof:
                c5 = clock()
                t_rec += c5 - c4
                c4 = c5
        # 4. target for the next period: path point on the estimated surface, ê along −n̂
        if type(e_hat) is not float:
            e_hat = normal_offset(e_hat)
            if e_hat is None:
                raise TypeError("simulate_arm's controller returns ê [m], not a ToolTarget")
        if not isfinite(e_hat):
            env.tick = i
            stop = env._stop(f"the controller returned {e_hat!r} at t = {t:.3f} s").stop_reason
            break
        ptgx, ptgy, ptgz = tx - e_hat * nsx, ty - e_hat * nsy, tz - e_hat * nsz
        # (the planned axis is unit already: _Plan.inputs) and the servo command
        ik_step(qpos7, ptgx, ptgy, ptgz, pzx, pzy, pzz, dt, ctrl7, ff, True)
        if prof:
            c5 = clock()
            t_ik += c5 - c4
        # safety: bounded true force and a seeing sensor, or retract and stop
        if f_true > force_limit:
            env.tick = i
            env._retract(ptgx, ptgy, ptgz, nsx, nsy, nsz)
            stop = env._stop(
                f"true contact force {f_true:.1f} N exceeded the limit {force_limit:g} N at t = {t:.3f} s"
            ).stop_reason
            break
        if t - t_fresh > sensor_timeout:  # blind: NaN, dropout or no new sample
            env.tick = i
            env._retract(ptgx, ptgy, ptgz, nsx, nsy, nsz)
            stop = env._stop(
                f"sensor blind for {1e3 * (t - t_fresh):.0f} ms (no fresh finite reading "
                f"since t = {t_fresh:.3f} s; arm.sensor_timeout = {sensor_timeout:g} s) "
                f"at t = {t:.3f} s"
            ).stop_reason
            break
        if i >= guard_next:  # the collision guard (ArmEnv's docstring)
            g_dot(g_x, g_out)
            less(g_out, g_b, g_need)
            if True in g_need.tolist():  # a pair the pre-check cannot place far: measure
                env.tick = i
                env._guard(t, g_need)
            elif env.clearance > GUARD_MARGIN:  # every pair beyond the margin (its cap)
                env.clearance = GUARD_MARGIN
            guard_next = i + guard_every
        # 5. physics (ArmEnv._split: the sensor's stage on the last substep only)
        if split is None:
            phys(model, data, n_sub)
        else:
            opt.disableflags = f_off
            phys(model, data, n_sub - 1)
            opt.disableflags = f_on
            phys(model, data, 1)
        i1 = i + 1
        row = raw_rows[jb] if i1 % every == 0 else vbuf
        take(idx, None, row, "clip")  # (row_reader: "clip" writes into row directly)
        v = row.tolist()  # R (9), f, τ, tool tip, q (7), contact force (ROW_*)
        bad = not isfinite(v[ROW_Q]) or w_view.tobytes() != w_clear  # (warning_bytes)
        if prof:
            t_phys += clock() - c5
        if bad:
            env.tick = i
            stop = env._stop(_diverged(data, t)).stop_reason
            break
        if i1 >= n:
            break
        # 1-2 of tick i + 1 (ArmEnv._sense)
        t = i1 * dt
        f_d, k_e, tx, ty, tz, nsx, nsy, nsz, pzx, pzy, pzz = read_inputs(inputs, 88 * i1)
        if k_e != k_prev:
            set_stiffness(model, mount, k_e)
            k_prev = k_e
        if shifting:
            dz = surface_shift_at(faults, t)
            if dz != shift_now:  # move the spring's rest position: a gap or a lifted section
                model.qpos_spring[shift_adr] = dz
                shift_now = dz
        # 1. sensor -> measured normal force along the estimate's normal
        if prof:
            c0 = clock()
        if s_inline:  # FTSensor.update_row's short path
            r0, r1, r2, r3, r4, r5, r6, r7, r8, f0, f1, f2, u0, u1, u2 = v[:15]
            k_now = floor((t - s_t0) / s_period + 1e-6)
            n_new = k_now - s_k
            if n_new > 0:  # (else the held output: w0..w5 as they are)
                if s_gz_only:  # (FTSensor: the same floats)
                    wx = s_m * (r6 * s_gz)
                    wy = s_m * (r7 * s_gz)
                    wz = s_m * (r8 * s_gz)
                else:
                    wx = s_m * (r0 * s_gx + r3 * s_gy + r6 * s_gz)
                    wy = s_m * (r1 * s_gx + r4 * s_gy + r7 * s_gz)
                    wz = s_m * (r2 * s_gx + r5 * s_gy + r8 * s_gz)
                x0 = f0 + wx + s_b0
                x1 = f1 + wy + s_b1
                x2 = f2 + wz + s_b2
                x3 = u0 + s_cy * wz - s_cz * wy + s_b3
                x4 = u1 + s_cz * wx - s_cx * wz + s_b4
                x5 = u2 + s_cx * wy - s_cy * wx + s_b5
                if s_noisy:  # the rows of the n_new samples: the newest one is added
                    s_j = s_nj + n_new
                    if s_j <= s_nn:
                        s_nj = s_j
                        e0, e1, e2, e3, e4, e5 = s_noise[s_j - 1].tolist()
                    else:
                        e, s_noise, s_nj, s_nn = sensor.noise_rows(s_nj, n_new)
                        e0, e1, e2, e3, e4, e5 = e
                    w0, w1, w2, w3, w4, w5 = x0 + e0, x1 + e1, x2 + e2, x3 + e3, x4 + e4, x5 + e5
                else:
                    w0, w1, w2, w3, w4, w5 = x0, x1, x2, x3, x4, x5
                s_k = k_now
            fresh = True
        else:
            w = update(t, v)
            fresh = True
            if sensor_faults is not None:
                w = sensor_faults.apply_values(t, w)
                fresh = sensor_faults.fresh
            r0, r1, r2, r3, r4, r5, r6, r7, r8 = v[:9]
            w0, w1, w2, w3, w4, w5 = w
        fwx = r0 * w0 + r1 * w1 + r2 * w2  # R_ws @ w[:3]
        fwy = r3 * w0 + r4 * w1 + r5 * w2
        fwz = r6 * w0 + r7 * w1 + r8 * w2
        if prof:
            c1 = clock()
        if hn_const is None:
            ptx, pty = v[ROW_TIP], v[ROW_TIP + 1]
            h, nx, ny, nz = truth_hn(ptx, pty)
            if proxy is not None and proxy.normal_world is not None:  # the normal at the contact
                nx, ny, nz = proxy.normal_world
            n_len = sqrt(nx * nx + ny * ny + nz * nz)
        if plane_est:  # n̂ = (0, 0, 1): the general form's products by 1 and its / 1 left out
            f_meas = -(fwx * 0.0 + fwy * 0.0 + fwz)
        else:
            nex, ney, nez, zest = nx, ny, nz, h - offset * nz
            f_meas = -(fwx * nex + fwy * ney + fwz * nez) / n_len
        if isfinite(f_meas) and fresh:
            t_fresh = s_t0 + s_k * s_period if s_inline else sensor.last_sample_time
        # 2. ground truth
        if prof:
            c2 = clock()
        n_con = data.ncon
        if not n_con:
            fcx = fcy = fcz = 0.0
        elif one_body:
            for g1, g2 in contacts.geom.tolist():
                if not ((g1 == tool_geom and g2 in surf_geoms)
                        or (g2 == tool_geom and g1 in surf_geoms)):  # fmt: skip
                    fcx, fcy, fcz, n_con = contact_force_total(
                        model, data, tool_geom, surf_geoms, v[ROW_FC:], cbuf, contacts
                    )
                    break
            else:
                fcx, fcy, fcz = v[ROW_FC], v[ROW_FC + 1], v[ROW_FC + 2]
        else:
            fcx, fcy, fcz, n_con = contact_force_total(model, data, tool_geom, surf_geoms,
                                                       v[ROW_FC:], cbuf, contacts)  # fmt: skip
        f_true = -(fcx * nx + fcy * ny + fcz * nz) / n_len
        if prof:
            c3 = clock()
            t_sens += c1 - c0
            t_surf += c2 - c1
            t_cont += c3 - c2
        if not xs_const:
            x_e, x_ref = z_tool0 - h - shift_now, z_tool0 - zest
        in_contact = n_con > 0 and f_true > 0.0
        age = t - t_fresh
    if fast is not None:  # what impedance_step leaves
        law_sync()
    if stop:
        ticks = i + 1
    else:
        ticks = n
        env.tick = n
        env._done = True
        env._end()
    rec.nb = jb
    if s_inline:
        sensor.set_direct_state(s_k, s_noise, s_nj, s_nn, [w0, w1, w2, w3, w4, w5])
    env._t_fresh = t_fresh
    env._guard_next = guard_next
    env.t_phys, env.t_sens, env.t_surf, env.t_cont, env.t_ik = t_phys, t_sens, t_surf, t_cont, t_ik
    return stop, ticks, t_ctl, t_rec, last_obs


def _getter(names: tuple[str, ...]):
    """A function ``controller -> tuple`` of the attributes ``names`` (one C call)."""
    if len(names) > 1:
        return operator.attrgetter(*names)
    if names:
        name = names[0]
        return lambda c: (getattr(c, name),)
    return lambda c: ()


_CHUNK = 1024  # recorded rows buffered before they are written to the trace arrays
_HEAD = 19  # the floats of a recorded row before the controller's fields (_Rows)
_PACK_HEAD = struct.Struct(f"{_HEAD}d").pack_into  # (a row's first _HEAD floats, as pack)


class _Rows:
    """Recorded rows, buffered and written to the preallocated trace in chunks of
    ``_CHUNK``.

    Row j of a chunk is what its tick read from MuJoCo (:attr:`ArmEnv._vbuf`, ROW_*) in
    ``raw[j]`` (the lean loop reads it into that row directly) and ``width`` floats in
    ``cooked[j]``, packed as C doubles by one call (:attr:`pack`: no Python float is kept,
    nothing is converted at the flush): the sensor's output (:attr:`ArmEnv._w`, 6), ``(f_meas, f_true, x_e, x_ref, contact, n_est (3),
    sensor_age, f_contact (3))`` (:attr:`ArmEnv._tail`), ê and the controller's fields.
    The columns known before the run (t, f_d, k_e) and those that follow from others (q
    and p_tool from the row read, f_sensor and tau_sensor the sensor's output in world
    axes, x from p_tool, p_ref from the path targets and ê, fd_smooth from the controller
    field) are filled vectorised at each flush, with the same arithmetic as the loop.
    """

    def __init__(self, trace: Trace, fields: tuple[str, ...], fd_mode: str, every: int,
                 t_ctl: np.ndarray, fd_all: np.ndarray, ke_all: np.ndarray,
                 p_s_all: np.ndarray, n_s_all: np.ndarray, z_tool0: float, n_v: int,
                 cache: dict | None = None) -> None:  # fmt: skip
        self.trace, self.fields, self.fd_mode, self.every = trace, fields, fd_mode, every
        self.t_ctl, self.fd_all, self.ke_all = t_ctl, fd_all, ke_all
        self.p_s_all, self.n_s_all, self.z_tool0 = p_s_all, n_s_all, z_tool0
        self.width = width = _HEAD + len(fields) + (fd_mode == "attr")  # the other floats a row
        # raw: the rows read from MuJoCo (raw_rows: its rows' views); cooked: the other
        # floats, row j at j width; ``pack(cooked_bytes, row_bytes * j, *floats)`` writes
        # row j of ``cooked`` (C doubles, one call)
        self.raw, self.raw_rows, self.cooked, self.cooked_bytes, self.pack = _row_buffers(
            cache, n_v, width
        )
        self.row_bytes = 8 * width
        # the controller's fields a block of rows derives at the flush (FastStepper.derive_rows)
        self.derive: Callable[[Any, Any], None] | None = None
        self.nb = 0  # rows buffered
        self.j = 0  # rows written to the trace

    def flush(self) -> int:
        """Write the buffered rows to the trace; return the number of rows written so far."""
        n = self.nb
        if not n:
            return self.j
        self.nb = 0
        R = self.cooked[:n]
        C = R.T.copy()  # (width, n): each field's column contiguous
        tr = self.trace
        j0 = self.j
        j1 = j0 + n
        V = self.raw[:n]
        # the ticks of rows j0..j1 (tick = every j) and the next ones, as slices
        e = self.every
        tick, tick1 = slice(e * j0, e * j1, e), slice(e * j0 + 1, e * j1 + 1, e)
        e_hat = C[18]
        tr.f_meas[j0:j1] = C[6]
        tr.f_true[j0:j1] = C[7]
        tr.x_e[j0:j1] = C[8]
        tr.x_ref[j0:j1] = C[9]
        tr.e_hat[j0:j1] = e_hat
        tr.contact[j0:j1] = C[10] != 0.0
        _arm(tr.q)[j0:j1] = V[:, ROW_Q : ROW_Q + 7]
        _arm(tr.p_tool)[j0:j1] = V[:, ROW_TIP : ROW_TIP + 3]
        _arm(tr.n_est)[j0:j1] = R[:, 11:14]
        _arm(tr.sensor_age)[j0:j1] = C[14]
        _arm(tr.f_contact)[j0:j1] = R[:, 15:18]
        # the sensor's output in world axes, R w: the loop's sums in its order,
        # (r_k0 w_0 + r_k1 w_1) + r_k2 w_2 for each row k of R
        Rm = V[:, ROW_R : ROW_R + 9].T.reshape(3, 3, n)  # (row k, column m, tick)
        for dst, w in ((_arm(tr.f_sensor), C[0:3]), (_arm(tr.tau_sensor), C[3:6])):
            P = Rm * w  # (3, 3, n): r_km w_m
            dst[j0:j1] = (P[:, 0] + P[:, 1] + P[:, 2]).T
        if self.derive is not None:
            self.derive(C[_HEAD : _HEAD + len(self.fields)], e_hat)
        for k, name in enumerate(self.fields):
            tr.controller[name][j0:j1] = C[_HEAD + k]
        tr.t[j0:j1] = self.t_ctl[tick]
        tr.fd_raw[j0:j1] = self.fd_all[tick]
        tr.k_e[j0:j1] = self.ke_all[tick]
        tr.x[j0:j1] = self.z_tool0 - V[:, ROW_TIP + 2]
        _arm(tr.p_ref)[j0:j1] = self.p_s_all[tick1] - e_hat[:, None] * self.n_s_all[tick1]
        if self.fd_mode == "field":
            tr.fd_smooth[j0:j1] = tr.controller["fd_smooth"][j0:j1]
        elif self.fd_mode == "attr":
            tr.fd_smooth[j0:j1] = C[-1]
        else:
            tr.fd_smooth[j0:j1] = tr.fd_raw[j0:j1]
        self.j = j1
        return j1


def _row_buffers(
    cache: dict | None, n_v: int, width: int
) -> tuple[np.ndarray, list[np.ndarray], np.ndarray, memoryview, Callable[..., None]]:
    """:class:`_Rows`' chunk buffers: ``(raw, its rows' views, cooked, cooked's bytes, pack)``,
    made once per scene (``cache``, the scene's: a run holds its scene, so its buffers)."""
    got = None if cache is None else cache.get(("rows", n_v, width))
    if got is None:
        raw = np.empty((_CHUNK, n_v))
        cooked = np.empty((_CHUNK, width))
        got = (raw, list(raw), cooked, memoryview(cast(Any, cooked)).cast("B"),
               struct.Struct(f"{width}d").pack_into)  # fmt: skip
        if cache is not None:
            cache[("rows", n_v, width)] = got
    return got


def _arm(a: np.ndarray | None) -> np.ndarray:
    """An arm-only trace array (allocated by :func:`simulate_arm`, never ``None`` there)."""
    if a is None:
        raise TypeError("an arm trace array is missing")
    return a


def warning_bytes(data: mujoco.MjData) -> tuple[memoryview, bytes]:
    """``(view, clear)``: ``view.tobytes() != clear`` exactly when a counter of
    ``data.warning`` is not zero (``any(data.warning.number.tolist())``), one C call and a
    bytes comparison (0.04 against 0.12 µs). ``view`` holds the bytes from the first
    counter to the last: MuJoCo's ``mjWarningStat`` is ``{int lastinfo; int number;}``, so
    the ``lastinfo`` fields between the counters come along, which MuJoCo sets only where
    it counts a warning (``mj_warning``; ``mj_resetData`` clears both). Where the counters
    are not 4-byte ints 8 bytes apart, ``view`` is the counters' own (a copy per call)."""
    number = data.warning.number
    n = len(number)
    if number.dtype.itemsize == 4 and number.strides == (8,) and n > 0:
        span = np.lib.stride_tricks.as_strided(number, shape=(2 * n - 1,), strides=(4,),
                                               writeable=False)  # fmt: skip
        view = memoryview(cast(Any, span))
    else:
        view = memoryview(cast(Any, number))
    return view, bytes(view.nbytes)


def _diverged(data: mujoco.MjData, t: float) -> str:
    bad = [mujoco.mjtWarning(k).name for k, wr in enumerate(data.warning) if wr.number]
    return f"simulation diverged at t = {t:.3f} s ({', '.join(bad) or 'NaN state'})"


@dataclass
class LoopProfile:
    """Time per station of the arm loop [s], summed over the ticks of a profiled run.

    Stations: ``physics`` (``mj_step`` × n_sub and the divergence check), ``sensor`` (F/T
    model, faults, rotation to world), ``surface`` (height and normal under the tool, the
    estimate, the measured normal force), ``contact`` (true force from MuJoCo's
    contacts), ``controller`` (``controller.step``), ``ik`` (target, Pinocchio DiffIK,
    servo command), ``record`` (trace row, flushes, observer); ``other`` is the loop's
    own overhead (the rest of the wall time).
    """

    physics: float = 0.0
    sensor: float = 0.0
    surface: float = 0.0
    contact: float = 0.0
    controller: float = 0.0
    ik: float = 0.0
    record: float = 0.0
    other: float = 0.0
    wall: float = 0.0
    ticks: int = 0

    STATIONS: ClassVar[tuple[str, ...]] = (
        "physics", "sensor", "surface", "contact", "controller", "ik", "record", "other",
    )  # fmt: skip

    def per_tick_us(self) -> dict[str, float]:
        """Mean time per control tick of each station [µs], and ``total``."""
        k = max(1, self.ticks)
        out = {s: getattr(self, s) / k * 1e6 for s in self.STATIONS}
        out["total"] = self.wall / k * 1e6
        return out


def _no_clock() -> float:
    """The clock of an unprofiled run: station marks cost a call and nothing else."""
    return 0.0


def _retract(scene, ik, ra, robot, p_up, z, dt, n_sub, duration: float = 0.1) -> None:
    """Move the tool away from the surface for ``duration`` [s] (a clean stop)."""
    data = scene.data
    for _ in range(max(1, round(duration / dt))):
        q_cmd = ik.step(data.qpos[:7], p_up, z, dt)
        data.ctrl[:7] = ra.servo_ctrl(q_cmd, ik.qdot_cmd, robot)
        scene.step(n_sub)


def _truncate(tr: Trace, m: int, reason: str) -> Trace:
    def cut(a):
        return None if a is None else a[:m]

    return Trace(
        t=tr.t[:m], fd_raw=tr.fd_raw[:m], fd_smooth=tr.fd_smooth[:m], f_meas=tr.f_meas[:m],
        f_true=tr.f_true[:m], x=tr.x[:m], x_e=tr.x_e[:m], x_ref=tr.x_ref[:m],
        e_hat=tr.e_hat[:m], k_e=tr.k_e[:m], contact=tr.contact[:m],
        controller={k: v[:m] for k, v in tr.controller.items()}, q=cut(tr.q),
        p_tool=cut(tr.p_tool), p_ref=cut(tr.p_ref), n_est=cut(tr.n_est),
        f_sensor=cut(tr.f_sensor), tau_sensor=cut(tr.tau_sensor),
        sensor_age=cut(tr.sensor_age), f_contact=cut(tr.f_contact), breakpoints=tr.breakpoints,
        stop_reason=reason,
    )  # fmt: skip
