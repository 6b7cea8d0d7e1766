"""The lockstep engine: N arm runs of one scene stepped together on ``mujoco.batch``.

Each run is the single-run loop of :mod:`avic.envs.arm.run` (:func:`simulate_arm`); here
the N runs share one compiled scene and advance tick by tick together:

* **physics**: one ``mujoco.batch.Batch`` (MuJoCo's own C loop over the simulations, the
  GIL released; per-run model fields, the spring stiffness k_e and damping and the
  height-field contact proxy's pose, are expanded rows); its derived fields (sensor data,
  site poses, ``cfrc_ext``) are those a single ``mj_step`` leaves, so each run's physics is
  bit-identical to its single run as long as its inputs are;
* **sensor, surface, controller, IK**: the arithmetic of the single-run tick on (N,) arrays,
  in the same operation order (the sensor's compensation, the world rotation, the normal
  projections, the target on the estimated surface, the IK's task error, speed and joint
  limits); the controllers are stepped as batches (:func:`avic.controllers.batch.stack`:
  the law's own code on rows; plug-ins without batch support one by one);
* **Pinocchio per run**: the kinematics pass (joint Jacobians and the tool placement) is
  one call per run; the damped least squares of the IK (:class:`~avic.envs.arm.ik.LeanDLS`)
  is solved for all runs at once (``numpy.linalg.solve`` on (N, 5, 5)); a run near a
  singularity (the Cholesky test of ``LeanDLS`` fails) is solved by its own ``LeanDLS``.

The true contact force is the surface bodies' ``cfrc_ext`` (the contacts' force on them,
world axes), what the single run sums contact by contact (equal to rounding, and bit-equal
on the plane).

What is not vectorised is refused by :func:`refusal` (the caller runs those runs alone):
not an arm run, sensor and surface faults. A sensor with noise, a filter or a delay runs
each run's own :class:`~avic.envs.arm.sensor.FTSensor` (correct, slower).

docs/lockstep.md has the design, the tolerance and the measured throughput.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import inspect
import itertools
import math
import time
from collections.abc import Sequence
from typing import Any, ClassVar

import mujoco
import mujoco.batch
import numpy as np
import pinocchio as pin
from avic.controllers import build, check_period
from avic.controllers.batch import PerRun, stack
from avic.core.errors import ConfigError
from avic.core.trace import Trace
from avic.envs.arm.ik import LeanDLS
from avic.envs.arm.kinematics import local_pass_pose
from avic.envs.arm.mount import set_stiffness
from avic.envs.arm.run import (
    GUARD_MARGIN,
    GUARD_PERIOD,
    ArmEnv,
    ArmScene,
    _fixed_orientation,
    _truncate,
    arm_controller_config,
    build_scene,
    mujoco_timer_off,
    scene_guard_bounds,
)
from avic.geometry.surfaces import Surface
from avic.geometry.surfaces.base import LinearSurface, WaveSurface
from numpy.typing import NDArray

Arr = NDArray[np.float64]

_LOCAL = pin.ReferenceFrame.LOCAL
_MINDIAG = 1e-300


def refusal(scn: Any) -> str:
    """Why scenario ``scn`` cannot run in lockstep ("" if it can)."""
    if scn.level != "arm":
        return "not an arm run"
    if scn.arm.faults.active:
        return "faults are not vectorised"
    return ""


def scene_key(scn: Any) -> str:
    """Runs with equal keys share one compiled scene and one batch: the robot, the surface
    and its mount and placement, the physics and control periods. The stiffness k_e is per
    run (expanded), as is everything the controller, the path and the sensor see."""
    arm = scn.arm
    return repr((arm.robot, arm.physics_dt, arm.control_dt, scn.surface, arm.surface_height,
                 arm.surface_center, arm.mount))  # fmt: skip


def _sensor_simple(cfg: Any) -> bool:
    """A sensor whose output is the compensated reading at each sample: no noise, no
    filter, no delay (what :class:`_Lockstep` computes on rows)."""
    return (
        cfg.noise_force_std == 0.0
        and cfg.noise_torque_std == 0.0
        and cfg.filter_coefficient >= 1.0
        and cfg.delay_samples == 0
    )


def simulate_lockstep(
    scns: Sequence[Any], controllers: Sequence[Any] | None = None, *, nthread: int = 1,
    scenes: dict[str, ArmScene] | None = None, profile: LockstepProfile | None = None,
) -> list[Trace]:  # fmt: skip
    """Run the arm scenarios ``scns`` in lockstep; return their traces, in order, each equal
    to :func:`simulate_arm`'s within rounding.

    One scene is compiled per :func:`scene_key`; its runs step on one ``mujoco.batch.Batch``
    (the per-run model fields expanded); the arithmetic of the tick runs over all runs.

    Args:
        controllers: one controller per scenario (reset here; period ``arm.control_dt``);
            default: built from each ``scn.controller`` (:func:`arm_controller_config`).
        nthread: threads of each physics batch (1: this thread only).
        scenes: compiled scenes by :func:`scene_key` to use (missing ones are built, and
            added to it); default: the scenes an earlier call of this process compiled and
            no call holds (each run's ``ArmEnv.reset`` starts it as on a new one), else new
            ones, kept for the next call.
        profile: if given, the thread CPU time of each station of the tick is added to it
            (the traces are the same).

    Raises:
        ConfigError: a scenario the engine refuses (:func:`refusal`).
    """
    for s in scns:
        why = refusal(s)
        if why:
            raise ConfigError(f"{s.name}: cannot run in lockstep ({why})", field="lockstep")
    if controllers is None:
        controllers = _build_controllers(scns)
    own = scenes is None
    scenes = {} if scenes is None else scenes
    for s in scns:
        key = scene_key(s)
        if key not in scenes:
            free = _SCENES.get(key) if own else None
            sc = None
            if free:
                with contextlib.suppress(IndexError):  # another thread took the last one
                    sc = free.pop()
            scenes[key] = sc if sc is not None else build_scene(s)
    # the engine's rows: the runs of a scene consecutive (in the order of the first run of
    # each scene); the traces go back in the caller's order
    keys = [scene_key(s) for s in scns]
    first = {k: j for j, k in reversed(list(enumerate(keys)))}
    order = sorted(range(len(scns)), key=lambda j: (first[keys[j]], j))
    eng = _Lockstep([scns[j] for j in order], [controllers[j] for j in order],
                    [scenes[keys[j]] for j in order], nthread)  # fmt: skip
    with mujoco_timer_off():  # MuJoCo's profiling clock off, as simulate_arm runs
        traces = eng.run(profile)
    if own:  # the scenes for the next call
        for key, sc in scenes.items():
            free = _SCENES.setdefault(key, [])
            if not free:
                free.append(sc)
        while len(_SCENES) > _SCENES_MAX:
            _SCENES.pop(next(iter(_SCENES)), None)
    out: list[Trace] = [traces[0]] * len(scns)
    for r, j in enumerate(order):
        out[j] = traces[r]
    return out


_SCENES: dict[str, list[ArmScene]] = {}
_SCENES_MAX = 8  # scene keys kept between calls (oldest dropped first)


def _build_controllers(scns: Sequence[Any]) -> list[Any]:
    """Each scenario's controller (:func:`arm_controller_config`), the config derived once
    per distinct (controller, arm, stiffness) of the batch."""
    cfgs: dict[str, Any] = {}
    out = []
    for s in scns:
        key = repr((s.controller, s.arm, s.stiffness))
        if key not in cfgs:
            cfgs[key] = arm_controller_config(s)
        out.append(build(cfgs[key]))
    return out


@dataclasses.dataclass
class LockstepProfile:
    """Thread CPU time [s] per station of the lockstep tick, summed over a run of the
    engine (:func:`simulate_lockstep` ``profile=``); ``ticks`` control ticks of ``runs`` runs.

    Stations: ``sensor`` (compensation, world axes), ``surface`` (the true surface under the
    tools, the measured and true normal forces), ``controller``, ``record``, ``stops``,
    ``pinocchio`` (the per-run kinematics calls), ``ik`` (targets, the rows' DLS, servo
    commands), ``guard`` (the collision guard), ``proxy`` (the height-field contact
    proxies), ``physics`` (``mujoco.batch`` steps and their checks), ``gather`` (the
    physics outputs into the (N, ...) rows); ``setup`` is everything before the first tick
    (resets, batches), ``finish`` the traces.
    """

    STATIONS: ClassVar[tuple[str, ...]] = (
        "sensor", "surface", "controller", "record", "stops", "pinocchio", "ik", "guard",
        "proxy", "physics", "gather",
    )  # fmt: skip
    seconds: dict[str, float] = dataclasses.field(default_factory=dict)
    setup: float = 0.0
    finish: float = 0.0
    ticks: int = 0
    runs: int = 0

    def per_run_tick_us(self) -> dict[str, float]:
        """Mean time per run and tick of each station [µs], and ``tick`` (their sum)."""
        k = max(1, self.ticks * self.runs)
        out = {s: self.seconds.get(s, 0.0) / k * 1e6 for s in self.STATIONS}
        out["tick"] = sum(out.values())
        return out


class _Lockstep:
    def __init__(self, scns: Sequence[Any], controllers: Sequence[Any],
                 scenes: Sequence[ArmScene], nthread: int) -> None:  # fmt: skip
        """The runs, in segment order (the rows of a scene consecutive)."""
        self.scns = list(scns)
        self.N = len(scns)
        arm0 = scns[0].arm
        self.dt = dt = arm0.control_dt
        self.n_sub = round(dt / arm0.physics_dt)
        for s in scns:
            if s.arm.control_dt != dt or s.arm.physics_dt != arm0.physics_dt:
                raise ConfigError("lockstep: the runs of one call share control_dt and "
                                  "physics_dt", field="arm.control_dt")  # fmt: skip
        for c in controllers:
            check_period(c, dt, where="arm's control_dt")
        self.controllers = list(controllers)
        self.scenes = list(scenes)
        # per-run setup: the single run's own reset (start posture, sensor calibration, the
        # inputs along the path) on its scene; its state and the stiffness it set
        state: list[NDArray[np.float64]] = []
        spring: list[tuple[float, float]] = []
        self.envs: list[ArmEnv] = []
        q_start: list[Arr] = []
        for s, sc in zip(scns, scenes, strict=True):
            env = ArmEnv(scene=sc)
            env.reset(s)
            q_start.append(env.ik.q_cmd.copy())  # the IK may be the scene's, shared: copy now
            row = np.empty(mujoco.mj_stateSize(sc.model, mujoco.mjtState.mjSTATE_INTEGRATION))
            mujoco.mj_getState(sc.model, sc.data, row, mujoco.mjtState.mjSTATE_INTEGRATION)
            state.append(row)
            spring.append((float(sc.model.jnt_stiffness[sc.mount.joint_id]),
                           float(sc.model.dof_damping[sc.mount.dof_adr])))  # fmt: skip
            self.envs.append(env)
        # the physics: one batch per scene (its rows consecutive), the arithmetic over all
        seg_rows: dict[int, list[int]] = {}
        for k, sc in enumerate(scenes):
            seg_rows.setdefault(id(sc), []).append(k)
        self.segments = []
        a = 0
        for rows in seg_rows.values():
            if rows != list(range(a, a + len(rows))):
                raise ValueError("lockstep: the rows of a scene must be consecutive")
            a += len(rows)
            self.segments.append(_Segment(rows, scenes[rows[0]], [state[k] for k in rows],
                                          [spring[k] for k in rows], nthread))  # fmt: skip
        self.q_start = np.array(q_start)  # (N, 7)
        # each run's model as the tick edits it (the stiffness): its batch's rows
        self.models: list[Any] = [row for sg in self.segments for row in sg.model_rows]

    # ------------------------------------------------------------------------------------
    def run(self, profile: LockstepProfile | None = None) -> list[Trace]:
        clock = time.thread_time if profile is not None else _no_clock
        sec = dict.fromkeys(LockstepProfile.STATIONS, 0.0)
        c_last = clock()
        N, dt, n_sub = self.N, self.dt, self.n_sub
        envs, scns, segs = self.envs, self.scns, self.segments
        n_each = np.array([e.n for e in envs])
        n_max = int(n_each.max())
        every = np.array([s.arm.record_every for s in scns])
        # what the tick reads from the physics, (N, ...): live views of a single batch, or
        # gathered from the segments after every step (concatenated: their rows in order)
        one = len(segs) == 1 and len(segs[0].bodies) == 1
        # the vectors of the normal-force dot products, component by component (3, 4, N):
        # the sensor's force in world axes, the true contact force, the true normal, the
        # estimate's normal (one product and two sums of contiguous rows give FW·NE, FC·NT,
        # NT·NT, NE·NE); FW, FC, NT, NE are (N, 3) views of it
        xs = np.zeros((3, 4, N))
        FW, FC, NT, NE_x = (xs[:, j].T for j in range(4))
        # R component by component, (9, N) (row k, column m: RT9[3 k + m]): R w as the single
        # run's sums, (r_k0 w_0 + r_k1 w_1) + r_k2 w_2, in three calls on (3, 3, N) rows (two
        # einsums "nji,jn->ni" cost ~19 us a tick, these ~7); copied from R a tick, or R's
        # gather writes it (R its (N, 9) view)
        RT9 = np.zeros((9, N))
        HZ = np.zeros((2, N))  # the true surface's height under the tools, the estimate's
        QP: Arr | None = None
        if one:
            F, TAU, R, PT, FC_live, NC, Q7 = segs[0].views()
        else:
            # gathered component by component, (w, N), the (N, w) rows views of them (the
            # sensor, the surface and the record read contiguous rows of N); the force and
            # torque readings by one call where they are adjacent in every segment
            # (the joints and the tool tip adjacent, as in the record's rows: one copy there)
            FT6, QP = np.zeros((6, N)), np.zeros((10, N))
            F, TAU, R, Q7, PT = FT6[:3].T, FT6[3:].T, RT9.T, QP[:7].T, QP[7:].T
            NC = np.zeros(N, dtype=np.int64)
            ft_one = all(sg.FT is not None for sg in segs)
            outs = ((FT6.T,) if ft_one else (F, TAU)) + (R, PT, FC, NC, Q7)

            def views() -> list[tuple[Arr, ...]]:  # the segments' views by field
                vs = [sg.views() for sg in segs]
                if ft_one:
                    vs = [(_ft(sg), *v[2:]) for sg, v in zip(segs, vs, strict=True)]
                return list(zip(*vs, strict=True))

            # the segments' live views, listed once (a segment whose contact force sums
            # several bodies makes a new array a tick: its list is made a tick)
            live_views = all(sg._fc_view is not None for sg in segs)
            srcs = views()

            def gather() -> None:
                parts = srcs if live_views else views()
                for out, src in zip(outs, parts, strict=True):
                    _concat(src, out=out)

            gather()
        R33, PR = RT9.reshape(3, 3, N), np.zeros((3, 3, N))
        FWc = xs[:, 0]  # FW, (3, N)
        surfaces = _Surfaces([sc.surface for sc in self.scenes])
        # the height-field proxies: the wave family's on rows, any other kind's each run's
        # own ContactProxy (correct, slower)
        prox_segs = [sg for sg in segs if sg.proxy_list]
        wave_segs = [sg for sg in prox_segs if _wave_terms(sg.proxy_list[0].surface) is not None]
        own_segs = [sg for sg in prox_segs if sg not in wave_segs]
        prox = _ProxyRows(wave_segs) if wave_segs else None
        prox_rows: Any = _concat([sg.rows for sg in wave_segs]) if wave_segs else None
        if prox_rows is not None and np.array_equal(
            prox_rows, np.arange(prox_rows[0], prox_rows[0] + len(prox_rows))
        ):  # consecutive (the usual case): a slice, a view instead of a gather
            prox_rows = slice(int(prox_rows[0]), int(prox_rows[0]) + len(prox_rows))

        # per-run constants as rows (the sensors' configs: FTSensor's compensation)
        sens = [e.sensor for e in envs]
        cfgs = [s.config for s in sens]
        simple = all(_sensor_simple(c) for c in cfgs) and len({c.rate_hz for c in cfgs}) == 1
        mass = np.array([float(c.tool_mass or 0.0) for c in cfgs])
        grav = np.array([tuple(float(v) for v in c.gravity) for c in cfgs])  # (N, 3)
        com = np.array([tuple(float(v) for v in (c.tool_com or (0.0, 0.0, 0.0))) for c in cfgs])
        # c × W = c_yzx W_zxy - c_zxy W_yzx: [c_yzx, c_zxy] * [W_zxy, W_yzx] (N, 6) in one product
        # (the compensation component by component: (3, N) and (6, N) rows)
        com6 = np.ascontiguousarray(_concat([com[:, _YZX], com[:, _ZXY]], axis=1).T)
        W6, P6 = np.zeros((6, N)), np.zeros((6, N))
        # gravity along world z in every run (the usual case): R^T g = g_z R's row z (the
        # einsum's sums 0 x + 0 y + g_z z are g_z z: the same values), one product
        g_z = bool(np.all(grav[:, :2] == 0.0))
        gz = np.ascontiguousarray(grav[:, 2])
        Wg = np.zeros((3, N))
        bias_f = np.array([tuple(float(v) for v in c.bias_force) for c in cfgs])
        bias_t = np.array([tuple(float(v) for v in c.bias_torque) for c in cfgs])
        bias_fT, bias_tT = bias_f.T.copy(), bias_t.T.copy()
        up = np.array([0.0, 0.0, 1.0])
        period = 1.0 / cfgs[0].rate_hz
        plane_est = np.array([e.est.kind == "plane" for e in envs])
        plane_idx = np.flatnonzero(plane_est)
        any_plane = bool(plane_est.any())
        offset = np.array([e.est.offset for e in envs])
        zest_plane = np.array([e.est.z_plane - e.est.offset * 1.0 for e in envs])
        z_tool0 = np.array([e.z_tool0 for e in envs])
        force_limit = np.array([s.arm.force_limit for s in scns])
        timeout = np.array([s.arm.sensor_timeout for s in scns])
        ke_prev = np.array([float(e.ke_all[0]) for e in envs])
        mounts = [sc.mount for sc in self.scenes]
        models = self.models

        # the inputs of the ticks [i0, i0 + _CHUNK), (_CHUNK, N, 11): f_d, k_e, the tip target
        # at ê = 0, the estimated normal and the planned tool axis at i + 1 (ArmEnv's, after
        # its reset), and the planned tool axes made unit (DiffIK.step_fast's normalisation,
        # its sums), (_CHUNK, N, 3), and their permutations [Z_zxy, Z_yzx] (_CHUNK, N, 6); a
        # chunk at a time, not all n_max ticks at once, into buffers made once (fresh memory
        # costs a page fault per 4 KiB, ~25 µs each on this kind of VM); the controllers are
        # given a copy of f_d (a controller may keep the row it was given)
        inputs = np.empty((_CHUNK, N, 11))
        Z_chunk, Zr_chunk = np.empty((_CHUNK, N, 3)), np.empty((_CHUNK, N, 6))
        # the tip targets and estimated normals contiguous too (the IK's target a tick: two
        # calls on contiguous rows, half the cost on the inputs' strided columns)
        tip_chunk, ns_chunk = np.empty((_CHUNK, N, 3)), np.empty((_CHUNK, N, 3))

        def fill_inputs(i0: int) -> None:
            for k, e in enumerate(envs):
                a, b = min(i0, e.n - 1), min(i0 + _CHUNK, e.n)  # a run past its end: its last
                # the single run's own rows (ArmEnv.inputs: f_d, k_e, tip target, estimated
                # normal and the planned axis made unit once per plan, ik.unit_axes)
                inputs[: b - a, k] = e.inputs[a:b]
                if b - a < _CHUNK:
                    inputs[b - a :, k] = inputs[b - a - 1, k]
            Z_chunk[...] = inputs[:, :, 8:11]
            tip_chunk[...] = inputs[:, :, 2:5]
            ns_chunk[...] = inputs[:, :, 5:8]
            inputs.take(_ZR, axis=2, out=Zr_chunk, mode="clip")  # [Z_zxy, Z_yzx] (valid)

        # IK: one Pinocchio model (one robot per call), the rows of every run's DiffIK
        robots = {e.robot for e in envs}
        if len(robots) != 1:
            raise ConfigError("lockstep: the runs of one call share the robot", field="robot")
        ikr = _IKRows(envs[0].ik, dt, N)
        q_cmd = ikr.q  # (N, 7): the rows' commands (Pinocchio's row views: updated in place)
        q_cmd[:] = self.q_start
        ff = np.asarray(envs[0].robot.kv, dtype=float) / np.asarray(envs[0].robot.kp, dtype=float)
        ff = np.ascontiguousarray(np.broadcast_to(ff, (N, len(ff))))  # tiled: no broadcast

        # controllers: batches over their rows; the recorded columns are the union of the
        # groups' fields (and a plug-in's fd_smooth attribute, as the single loop records it)
        groups = stack(self.controllers)
        e0 = np.array([e.e0 for e in envs])
        for g in groups:
            g.reset(e0[g.rows])
        whole = len(groups) == 1 and np.array_equal(groups[0].rows, np.arange(N))
        names_all: list[str] = []
        getters = []
        for g in groups:
            names = tuple(g.RECORD_FIELDS)
            if (
                isinstance(g, PerRun)
                and "fd_smooth" not in names
                and hasattr(g.controllers[0], "fd_smooth")
            ):
                names += ("fd_smooth",)
            names_all += [n for n in names if n not in names_all]
            getters.append((names, _getter(g, names)))
        self.col_of = {n: 29 + j for j, n in enumerate(names_all)}
        rec_into = _into(getters[0][1]) if whole else None  # the group's fields into a block
        # ... by one call, Δb and Δk per flushed block (ImpedanceBatch.record_cols) where the
        # group offers it
        rec_cols = getattr(groups[0], "record_cols", None) if whole else None
        derive_cols = getattr(groups[0], "derive_cols", None) if rec_cols is not None else None
        if derive_cols is None:
            rec_cols = None
        nf = len(names_all)
        cols_g = [
            np.array([self.col_of[n] - 29 for n in names], dtype=np.intp) for names, _ in getters
        ]

        # the record: each run's rows, (m, 29 + nf) in the layout of avic.envs.arm.run._Rows
        # (its trace's columns are views of them: no copy); a tick's rows are written to
        # a buffer of _CHUNK ticks, (_CHUNK, N, 29 + nf), moved to the record every _CHUNK.
        # One array per run (~0.6 MB), as the single run's: malloc reuses such blocks from
        # call to call, where one (N, m, W) block (~30 MB) is fresh memory every call
        m_rec = np.array(
            [len(range(0, int(n), int(ev))) for n, ev in zip(n_each, every, strict=True)]
        )
        W = 29 + nf
        rec = [np.empty((int(m), W)) for m in m_rec.tolist()]
        # the buffer column by column, (_CHUNK, W, N): a tick's columns are contiguous rows
        # of N (numpy writes an (N, 3) column group strided by W row by row), and each slot's
        # views are made once (a view costs a call); the flush transposes
        buf = np.empty((_CHUNK, W, N))
        slots = [(b, b[:2], b[2:4], b[4], b[5], b[6:13].T, b[13:16].T, b[16:19].T,
                  b[19:22].T, b[22:25], b[25], b[26:29].T, b[29:].T, b[29:].reshape(-1),
                  b[6:16]) for b in buf]  # fmt: skip
        due_buf = np.zeros((_CHUNK, N), dtype=bool)
        c_fill = 0  # ticks in buf
        chunk_all = True  # every run recorded at every tick of buf
        j_rec = np.zeros(N, dtype=np.intp)
        stop = [""] * N
        guard_every = max(1, round(GUARD_PERIOD / dt))
        active = np.ones(N, dtype=bool)
        ids: NDArray[np.intp] | None = None  # None: every run is stepping
        t_fresh = np.zeros(N)
        f_good = np.zeros(N)
        w_f = np.zeros((3, N))  # the held compensated force and torque, sensor axes, (3, N)
        w_t = np.zeros((3, N))
        k_last = -1
        last_sample = math.nan
        ctl_rec = np.zeros((N, nf))
        every_same = bool(np.all(every == every[0]))
        aligned = True  # j_rec equal in every row
        ticks = 0
        # what happens at known ticks: stiffness changes, the ends of shorter runs
        moves = np.zeros(n_max, dtype=bool)
        for e, kp in zip(envs, ke_prev.tolist(), strict=True):
            ke = e.ke_all[: e.n]
            moves[0] |= bool(ke[0] != kp)
            moves[1 : e.n] |= ke[1:] != ke[:-1]
        ke_moves: list[bool] = moves.tolist()
        end_ticks = {int(n) for n in n_each.tolist() if n < n_max}

        def flush() -> None:  # the buffered ticks' rows to the record
            nonlocal c_fill, chunk_all, aligned
            if not c_fill:
                return
            if rec_cols is not None and derive_cols is not None and nf:  # Δb, Δk of the block
                derive_cols(buf[:c_fill, 29:], buf[:c_fill, 4])
            if aligned and chunk_all:  # every run records rows j .. j + c_fill
                j0, j1 = int(j_rec[0]), int(j_rec[0]) + c_fill
                src = buf[:c_fill].transpose(2, 0, 1)  # (N, c_fill, W)
                for rk, sk in zip(rec, src, strict=True):
                    rk[j0:j1] = sk
                j_rec[:] += c_fill
            else:  # each run its due ticks, at its own rows
                aligned = False
                for k in range(N):
                    sel = np.flatnonzero(due_buf[:c_fill, k])
                    if len(sel):
                        j0 = int(j_rec[k])
                        rec[k][j0 : j0 + len(sel)] = buf[sel, :, k]
                        j_rec[k] += len(sel)
            c_fill, chunk_all = 0, True

        any_bias_f, any_bias_t = bool(np.any(bias_f != 0.0)), bool(np.any(bias_t != 0.0))
        if profile is not None:
            c = clock()
            profile.setup += c - c_last
            c_last = c

        for i in range(n_max):
            t = i * dt
            ticks += 1
            ic = i % _CHUNK
            if ic == 0:
                fill_inputs(i)
            # -- 1-2. sense tick i -------------------------------------------------------
            row = inputs[ic]
            f_d, k_e = row[:, 0].copy(), row[:, 1]
            if ke_moves[i]:  # a run's stiffness changes at this tick
                changed = k_e != ke_prev
                for k in np.flatnonzero(changed & active).tolist():
                    set_stiffness(models[k], mounts[k], float(k_e[k]))
                ke_prev = _where(active, k_e, ke_prev)
            if one:  # (else the gather wrote it)
                _copyto(RT9, R.T)
            if simple:
                k_now = 0 if k_last < 0 else math.floor(t / period + 1e-6)
                if k_now > k_last:  # a new sample: the compensated reading (FTSensor.update_values)
                    if g_z:  # m Rᵀg, sensor axes
                        np.multiply(RT9[6:9], gz, out=Wg)
                    else:
                        np.einsum("nji,nj->in", R.reshape(N, 3, 3), grav, out=Wg)
                    Wg *= mass
                    w_f = F.T + Wg
                    if any_bias_f:  # (+ 0.0 changes nothing)
                        w_f += bias_fT
                    # τ + c × W + bias, the scalar's order: (c_yzx W_zxy + τ) - c_zxy W_yzx
                    Wg.take(_ZXY_YZX, axis=0, out=W6, mode="clip")  # (the method: 1.2 us less)
                    np.multiply(com6, W6, out=P6)
                    w_t = np.add(P6[:3], TAU.T)
                    w_t -= P6[3:]
                    if any_bias_t:
                        w_t += bias_tT
                    k_last = k_now
                    last_sample = k_now * period
                sample_t: Any = last_sample
            else:
                ws = np.array([s.update_values(t, a, b, r) for s, a, b, r in
                               zip(sens, F.tolist(), TAU.tolist(), R.tolist(), strict=True)])  # fmt: skip
                w_f, w_t = ws[:, :3].T, ws[:, 3:].T
                sample_t = np.array([s.last_sample_time for s in sens])
            np.multiply(R33, w_f, out=PR)  # the sensor's force in world axes, R w_f
            np.add(PR[:, 0], PR[:, 1], out=FWc)
            FWc += PR[:, 2]
            if profile is not None:
                c = clock()
                sec["sensor"] += c - c_last
                c_last = c
            h = surfaces.at(PT, NT, HZ[0])  # the true height and normal under the tool
            if prox is not None and prox.normal is not None:  # the normal at the contact
                NT[prox_rows] = prox.normal
            if own_segs:
                for sg in own_segs:
                    for k, px in zip(sg.rows.tolist(), sg.proxy_list, strict=True):
                        if px.normal_world is not None:
                            NT[k] = px.normal_world
            # the estimate's height (beside h: one subtraction for the record) and normal
            zest = np.subtract(h, np.multiply(offset, xs[2, 2]), out=HZ[1])
            if one:
                _copyto(FC, FC_live)
            if any_plane:
                NE = NE_x
                _copyto(xs[:, 3], xs[:, 2])
                NE[plane_idx] = up
                _copyto(zest, zest_plane, where=plane_est)
                p = xs * xs[:, _DOT_PAIRS]  # FW·NE, FC·NT, NT·NT, NE·NE (the scalar sums)
            else:
                NE = NT
                p = xs[:, :3] * xs[:, 2:3]  # FW·NT, FC·NT, NT·NT
            dots = p[0] + p[1]  # (4, N) or (3, N): x y z, summed in the scalar code's order
            dots += p[2]
            # f_meas = -FW·NE / |NE|, f_true = -FC·NT / |NT|, (2, N)
            # (into the record's next slot: a tick not recorded leaves it to the next one)
            f2 = np.divide(-dots[:2], np.sqrt(dots[3:1:-1] if any_plane else dots[2:]),
                           out=slots[c_fill][1])  # fmt: skip
            f_meas, f_true = f2[0], f2[1]
            valid = np.isfinite(f_meas)
            t_fresh = _where(valid & active, sample_t, t_fresh)
            if i in end_ticks:  # runs shorter than the longest: done
                active &= ~(n_each <= i)
                ids = np.flatnonzero(active)
            if profile is not None:
                c = clock()
                sec["surface"] += c - c_last
                c_last = c
            # -- 3. controllers (a NaN reading is never passed on) ------------------------
            f_good = _where(valid, f_meas, f_good)
            if whole:  # (its recorded fields are read into the record's block below)
                e_hat = groups[0].step(f_d, f_good)
            else:
                e_hat = np.empty(N)
                for g, (_, get), cg in zip(groups, getters, cols_g, strict=True):
                    e_hat[g.rows] = g.step(f_d[g.rows], f_good[g.rows])
                    if len(cg):
                        ctl_rec[np.ix_(g.rows, cg)] = get()
            if profile is not None:
                c = clock()
                sec["controller"] += c - c_last
                c_last = c
            # -- record (rows of tick i; a non-finite ê stops the run unrecorded) ---------
            fin = np.isfinite(e_hat)
            if every_same:
                due = active & fin if i % int(every[0]) == 0 else None
            else:
                due = active & (i % every == 0) & fin
            age: Arr | None = None
            n_due = 0 if due is None else _any(due)
            if n_due:
                # (N, W): the rows of tick i, and its columns
                (_, _f2, b_xx, b_e, b_c, b_q, b_pt, b_ne, b_fw, b_tw, b_age, b_fc,
                 b_ctl, b_ctl_flat, b_qp) = slots[c_fill]  # fmt: skip
                # (its f_meas, f_true: written there above)
                np.subtract(z_tool0, HZ, out=b_xx)  # x_e, x_ref
                b_e[...] = e_hat
                np.logical_and(NC > 0, f_true > 0.0, out=b_c)
                if QP is not None:  # the joints and the tool tip, adjacent: one copy
                    b_qp[...] = QP
                else:
                    b_q[...] = Q7
                    b_pt[...] = PT
                b_ne[...] = NE
                b_fw[...] = FW
                np.multiply(R33, w_t, out=PR)  # torque, world axes, R w_t (b_tw: (3, N))
                np.add(PR[:, 0], PR[:, 1], out=b_tw)
                b_tw += PR[:, 2]
                age = np.subtract(t, t_fresh, out=b_age)
                b_fc[...] = FC
                if nf and rec_cols is not None:
                    rec_cols(b_ctl_flat)
                elif nf and rec_into is not None:
                    rec_into(b_ctl)
                elif nf:
                    b_ctl[...] = ctl_rec
                due_buf[c_fill] = due
                if chunk_all and n_due != N:
                    chunk_all = False
                c_fill += 1
                if c_fill == _CHUNK:
                    flush()
            if profile is not None:
                c = clock()
                sec["record"] += c - c_last
                c_last = c
            # -- stops (the single run's order: ê, force limit, blind sensor, physics) -----
            if age is None:
                age = t - t_fresh
            alarm = ~fin | (f_true > force_limit) | (age > timeout)
            alarm &= active
            if _any(alarm):
                bad = active & ~fin
                over = active & fin & (f_true > force_limit)
                blind = active & fin & ~over & (t - t_fresh > timeout)
                for k in np.flatnonzero(bad).tolist():
                    stop[k] = f"the controller returned {float(e_hat[k])!r} at t = {t:.3f} s"
                for k in np.flatnonzero(over).tolist():
                    stop[k] = (f"true contact force {float(f_true[k]):.1f} N exceeded the limit "
                               f"{float(force_limit[k]):g} N at t = {t:.3f} s")  # fmt: skip
                for k in np.flatnonzero(blind).tolist():
                    tf = float(t_fresh[k])
                    stop[k] = (f"sensor blind for {1e3 * (t - tf):.0f} ms (no fresh finite reading "
                               f"since t = {tf:.3f} s; arm.sensor_timeout = {float(timeout[k]):g} s) "
                               f"at t = {t:.3f} s")  # fmt: skip
                active &= ~(bad | over | blind)
                ids = np.flatnonzero(active)
            if not _any(active):
                break
            if ids is not None:  # stopped runs hold still (a finite target for the row IK)
                e_hat = _where(active, e_hat, 0.0)
            if profile is not None:
                c = clock()
                sec["stops"] += c - c_last
                c_last = c
            # -- 4. targets on the estimated surface, IK ----------------------------------
            J, X = ikr.kinematics(q_cmd)  # Pinocchio per run
            if profile is not None:
                c = clock()
                sec["pinocchio"] += c - c_last
                c_last = c
            # the tip target at ê = 0 moved ê along −n̂, the planned tool axis (unit)
            P = tip_chunk[ic] - e_hat[:, None] * ns_chunk[ic]
            Z = Z_chunk[ic]
            q_new = ikr.advance(q_cmd, J, X, P, Z, Zr_chunk[ic])
            qd = q_new - q_cmd
            qd /= dt
            u = ff * qd
            u += q_new  # servo_ctrl: q + (kv/kp) qdot
            if ids is None:
                _copyto(q_cmd, q_new)
            else:
                q_cmd[ids] = q_new[ids]
            if profile is not None:
                c = clock()
                sec["ik"] += c - c_last
                c_last = c
            if i % guard_every == 0:  # the collision guard of ArmEnv (tool-only collision)
                for sg in segs:
                    sg.guard(active, t)
                if profile is not None:
                    c = clock()
                    sec["guard"] += c - c_last
                    c_last = c
            # -- 5. physics (each segment's active runs) ------------------------------------
            for sg in segs:
                sg.command(u, None if ids is None else active)
            for _ in range(n_sub):
                if prox is not None:  # the proxies under the tools, then one step
                    prox.update(active[prox_rows])
                for sg in own_segs:
                    sg.update_proxies(active)
                if profile is not None and prox_segs:
                    c = clock()
                    sec["proxy"] += c - c_last
                    c_last = c
                for sg in prox_segs:
                    sg.step(1)
                if profile is not None:
                    c = clock()
                    sec["physics"] += c - c_last
                    c_last = c
            for sg in segs:
                if not sg.proxy_list:
                    sg.step(n_sub)
            if profile is not None:
                c = clock()
                sec["physics"] += c - c_last
                c_last = c
            if not one:
                gather()
                if profile is not None:
                    c = clock()
                    sec["gather"] += c - c_last
                    c_last = c
            # the runs that diverged: a non-finite qpos makes the sum of the gathered first
            # joints non-finite (one test for all segments), then each segment's warnings
            q_finite = math.isfinite(_sum(Q7[:, 0]))
            for sg in segs:
                for k, why in sg.check(t, q_finite):
                    stop[k] = why
                    active[k] = False
            if profile is not None:
                c = clock()
                sec["physics"] += c - c_last
                c_last = c
            n_act = _any(active)
            if n_act != N:
                ids = np.flatnonzero(active)
            if not n_act:
                break
        clearance = _concat([sg.clearance for sg in segs])
        self.clearance = clearance
        flush()
        out = [self._trace(k, rec[k][: j_rec[k]], stop[k]) for k in range(N)]
        if profile is not None:
            for name, v in sec.items():
                profile.seconds[name] = profile.seconds.get(name, 0.0) + v
            profile.ticks += ticks
            profile.runs += N
            profile.finish += clock() - c_last
        return out

    # ------------------------------------------------------------------------------------
    def _trace(self, k: int, R: Arr, stop: str) -> Trace:
        """Run k's trace from its recorded rows ``R`` (m, W) (the columns of ``_Rows.flush``):
        the recorded columns are views of ``R`` (strided: a copy would be fresh memory, a
        page fault per 4 KiB), the derived ones new arrays."""
        env, scn, ctl = self.envs[k], self.scns[k], self.controllers[k]
        every = scn.arm.record_every
        m = R.shape[0]
        fields = tuple(getattr(ctl, "RECORD_FIELDS", ()))
        tick = every * np.arange(m)
        e_hat = R[:, 4]
        breaks = tuple(sorted(set(scn.force.breakpoints) | set(scn.stiffness.breakpoints)))
        col = self.col_of
        ctl_cols = {name: R[:, col[name]] for name in fields}
        fd_raw = env.fd_all[tick]
        if "fd_smooth" in fields or hasattr(ctl, "fd_smooth"):  # the single loop's fd_mode
            fd_smooth = R[:, col["fd_smooth"]]
        else:
            fd_smooth = fd_raw.copy()
        tr = Trace(
            t=env.t_ctl[tick], fd_raw=fd_raw, fd_smooth=fd_smooth, f_meas=R[:, 0],
            f_true=R[:, 1], x=env.z_tool0 - R[:, 15], x_e=R[:, 2], x_ref=R[:, 3], e_hat=e_hat,
            k_e=env.ke_all[tick], contact=R[:, 5] != 0.0, controller=ctl_cols, q=R[:, 6:13],
            p_tool=R[:, 13:16],
            p_ref=env.tip_all[tick + 1] - e_hat[:, None] * env.n_s_all[tick + 1],
            n_est=R[:, 16:19], f_sensor=R[:, 19:22], tau_sensor=R[:, 22:25],
            sensor_age=R[:, 25], f_contact=R[:, 26:29], breakpoints=breaks,
        )  # fmt: skip
        if stop:
            tr = _truncate(tr, m, stop)
        return dataclasses.replace(tr, arm_clearance=float(self.clearance[k]))


class _IKRows:
    """:class:`~avic.envs.arm.ik.DiffIK` (free heading, from the last command) for N runs:
    Pinocchio per run (:meth:`kinematics`), the step's arithmetic on rows (:meth:`advance`),
    its constants from the IK's config (``DiffIK.__init__``'s expressions)."""

    def __init__(self, ik: Any, dt: float, n: int) -> None:
        kin, cfg = ik.kin, ik.cfg
        if cfg.heading != "free" or cfg.use_measured:
            raise ConfigError("lockstep IK: heading = free, use_measured = false only", field="ik")
        self.pm, self.fid = kin.model, kin.fid_tool
        # Pinocchio's pass per run: one computeFrameJacobian (LOCAL); its backward pass
        # leaves the world placement of the frame in data.iMf[0] (a live reference: no
        # updateFramePlacement, no second forward pass), checked by
        # kinematics.local_pass_pose (as the single run's DiffIK.step_fast); a Pinocchio
        # that does otherwise gets the three calls
        # Pinocchio's pass per run: one computeFrameJacobian (LOCAL); its backward pass
        # leaves the world placement of the frame in data.iMf[0], read through a live view
        # (kinematics.local_pass_pose: no updateFramePlacement, no second forward pass, no
        # SE3 or 4x4 made), as the single run's DiffIK.step_fast; a Pinocchio that does
        # otherwise gets the three calls. (One Data per row, whose N views one concatenate
        # would gather, was slower in the tick: 48 Data of ~230 kB crowd the caches.)
        self.pdata = kin.model.createData()
        self._pose = local_pass_pose(kin.model, self.pdata, self.fid, kin.q_home)
        self.fast_pin = self._pose is not None
        self.q = np.zeros((n, kin.nq))  # the rows' joint commands (a q0 not it is copied in)
        self._q_rows = list(self.q)  # views made once
        self.X = np.zeros((n, 12))  # the tool placements: R column-major (9), p (3)
        self.Rc = np.zeros((n, 3, 3))  # R, contiguous (advance)
        self.dq_max = cfg.velocity_scale * np.asarray(kin.model.velocityLimit, float) * dt
        self.min_dq = float(np.min(self.dq_max))
        self.c_post = cfg.posture_gain * dt
        self.c_qhome = self.c_post * kin.q_home
        self.lo, self.hi = kin.q_lower + cfg.joint_margin, kin.q_upper - cfg.joint_margin
        # the limits tiled to the rows (the clip's operands of one shape)
        self.lo_n = np.ascontiguousarray(np.broadcast_to(self.lo, (n, kin.nq)))
        self.hi_n = np.ascontiguousarray(np.broadcast_to(self.hi, (n, kin.nq)))
        w = cfg.rotation_weight
        # the solver of a run near a singularity (LeanDLS's damped path)
        self.dls = LeanDLS(5, kin.nq, cfg.damping, cfg.damping_max, cfg.singular_threshold,
                           (1.0, 1.0, 1.0, w, w))  # fmt: skip
        winv2 = 1.0 / self.dls.weights**2  # (5,)
        self.sh_test = -(self.dls.threshold**2) * np.diag(winv2)
        self.sh_damp = self.dls.damping**2 * np.diag(winv2)
        self.lim_p, self.lim_w, self.g = cfg.max_speed * dt, cfg.max_angular_speed * dt, cfg.gain
        # squared norms at most these have a norm below the limit (a margin far above rounding)
        self.lim_p2, self.lim_w2 = (self.lim_p**2 * (1.0 - 1e-9), self.lim_w**2 * (1.0 - 1e-9))
        nv = kin.model.nv
        self.lim2 = np.array([self.lim_p2, self.lim_w2])
        self.ew = np.zeros((n, 2, 3))
        self.J = np.zeros((n, 6, nv))
        self.Jt, self.Gp = np.zeros((n, nv, 6)), np.zeros((n, 6, 6))
        # the two systems' stacks system-major, (2, n, ...): each system's n matrices and
        # right-hand sides contiguous (the solve gufunc solves matrix by matrix either way)
        self.rhs = np.zeros((2, n, 5))  # (vectors: the solve1 gufunc, ~4 us a tick below solve's)
        self.mats, self.test = np.zeros((2, n, 5, 5)), np.zeros((n, 5, 5))
        self.u1 = np.ones((n, 6))
        self.X6, self.T6, self.ax = np.zeros((n, 6)), np.zeros((n, 6)), np.zeros((n, 3))
        self.post, self.dq = np.zeros((n, nv)), np.zeros((n, nv, 1))
        # the constants tiled to the rows (contiguous operands of one shape)
        self.damp_n = np.ascontiguousarray(np.broadcast_to(self.sh_damp, (n, 5, 5)))
        self.test_n = np.ascontiguousarray(np.broadcast_to(self.sh_test, (n, 5, 5)))
        self.cqh_n = np.ascontiguousarray(np.broadcast_to(self.c_qhome, (n, nv)))
        self.ncp_n = np.full((n, nv), -self.c_post)
        self._views: dict[int, tuple[Any, ...]] = {}

    def kinematics(self, q: Arr) -> tuple[Arr, Arr]:
        """One Pinocchio pass per row of ``q`` (N, 7): the tool-frame (LOCAL) Jacobians
        (N, 6, 7) (rows 0-4 the task; buffers, :meth:`advance` writes row 5) and the tool
        placements (N, 12): the rotation column-major (9: its columns x, y, z in world
        axes), then the position (3) [m]."""
        pm, pdata, fid = self.pm, self.pdata, self.fid
        n = len(q)
        if q is not self.q:
            self.q[:n] = q
        qs = self._q_rows[:n] if n < len(self._q_rows) else self._q_rows
        J, X = self.J[:n], self.X[:n]
        Js: list[Arr] = []
        add_j = Js.append
        if self.fast_pin:
            cfj, pose = pin.computeFrameJacobian, self._pose
            for k, qk in enumerate(qs):
                add_j(cfj(pm, pdata, qk, fid, _LOCAL))
                X[k] = pose  # the live view of data.iMf[0]
        else:
            cjj, gfj = pin.computeJointJacobians, pin.getFrameJacobian
            ufp = pin.updateFramePlacement
            for k, qk in enumerate(qs):
                cjj(pm, pdata, qk)
                add_j(gfj(pm, pdata, fid, _LOCAL))
                M = ufp(pm, pdata, fid)
                X[k, :9] = M.rotation.ravel(order="F")
                X[k, 9:] = M.translation
        # (a concatenate into a buffer: 1.6x np.array's speed)
        _concat(Js, out=J.reshape(6 * n, -1))
        return J, X

    def _bufs(self, n: int) -> tuple[Any, ...]:
        """The scratch views of :meth:`advance` for ``n`` rows (made once per n)."""
        v = self._views.get(n)
        if v is None:
            ew = self.ew[:n]
            mats, rhs = self.mats[:, :n], self.rhs[:, :n]
            v = (ew, ew[:, 0], ew[:, 1], self.J[:n, 5], self.Jt[:n], self.Gp[:n],
                 self.Gp[:n, :5, :5], self.Gp[:n, :5, 5], mats, mats[0], mats[1],
                 self.test[:n], rhs, rhs[0], rhs[1], self.u1[:n],
                 self.u1[:n, :5], self.Rc[:n], self.X6[:n], self.T6[:n], self.ax[:n],
                 self.post[:n], self.damp_n[:n], self.test_n[:n], self.cqh_n[:n],
                 self.ncp_n[:n], self.dq[:n], self.dq[:n, :, 0])  # fmt: skip
            self._views[n] = v
        return v

    def advance(self, q0: Arr, J: Arr, X: Arr, P: Arr, Z: Arr, Zr: Arr | None = None) -> Arr:
        """:meth:`avic.envs.arm.ik.DiffIK.step_fast` (free heading) on rows: the new joint
        commands (N, 7) from the commands ``q0`` (N, 7), the tool-frame Jacobians ``J``
        (N, 6, 7) of :meth:`kinematics` (rows 0-4 the task; row 5, about the tool axis, is
        overwritten with the posture step, as the single run's ``LeanDLS.solve_rows``) and
        tool placements ``X`` (N, 12) (:meth:`kinematics`' layout) at ``q0``, the targets
        ``P`` (N, 3) [m] and unit tool axes ``Z`` (N, 3) (``Zr``: their components permuted,
        ``[Z_zxy, Z_yzx]`` (N, 6), if known). The result is a buffer (the next call
        overwrites it).

        Operands are kept contiguous and of one shape where it matters (constants tiled to
        (N, ...)): a numpy call on small strided or broadcast operands loops over its rows
        (1-3x the call's cost at N = 48)."""
        n = len(q0)
        (ew, e_p, w, J5, Jt, Gp, Gp55, Gp5, mats, Gd, G, test, rhs, e, rhs_post, u1, u1h, R,
         X6, T6, ax, _post, damp, tshift, cqh, ncp, dq3, dq) = self._bufs(n)  # fmt: skip
        lim_p, lim_w, g = self.lim_p, self.lim_w, self.g
        # the errors: position e_p = P - p, tilt w (tilt_error): the rotation vector turning
        # the tool axis (R's column z, X[:, 6:9]) onto Z, w = atan2(|z x Z|, z.Z) (z x Z)/|z x Z|
        np.subtract(P, X[:, 9:], out=e_p)
        if Zr is None:
            Zr = _concat([Z[:, _ZXY], Z[:, _YZX]], axis=1)
        X.take(_ZT6, axis=1, out=X6, mode="clip")  # [z_yzx, z_zxy] (valid: no check)
        np.multiply(X6, Zr, out=T6)
        np.subtract(T6[:, :3], T6[:, 3:], out=ax)  # z x Z
        s = np.sqrt(np.vecdot(ax, ax))
        c = np.vecdot(X[:, 6:9], Z)
        small = s < 1e-12
        if _any(small):  # aligned (no tilt) or antiparallel (pi about the tool x axis)
            kw = np.arctan2(s, c) / _where(small, 1.0, s)
            np.multiply(ax, kw[:, None], out=w)
            flip = small & ~(c > 0.0)
            w[small] = 0.0
            w[flip] = math.pi * X[flip, 0:3]
        else:
            np.multiply(ax, (np.arctan2(s, c) / s)[:, None], out=w)
        # both limited, to max_speed dt and max_angular_speed dt: e min(1, lim / |e|) (a factor
        # 1 is exact); squared norms below lim² (less a margin) need no square root
        n2 = np.vecdot(ew, ew)  # (n, 2): |e_p|², |w|²
        if _any(n2 > self.lim2):
            for j, lim in ((0, lim_p), (1, lim_w)):
                nj = np.sqrt(n2[:, j])
                if _any(nj > lim):
                    ew[:, j] *= np.minimum(1.0, lim / np.maximum(nj, _TINY))[:, None]
        _copyto(R, X[:, :9].reshape(n, 3, 3).transpose(0, 2, 1))  # (n, 3, 3): R, contiguous
        # LeanDLS.solve_rows on rows: with Jp = [A; dq_postᵀ] (J, its row 5 the posture step
        # c (q_home - q0)), one Gram matrix Jp Jpᵀ (n, 6, 6) gives G = A Aᵀ and A dq_post;
        # x_e = (G + d² W⁻²)⁻¹ ê, x_post = G⁻¹ A dq_post where G − t² W⁻² is positive
        # definite (the smallest singular value above t), and one product Jpᵀ [x_e − x_post; 1]
        # gives Aᵀ (x_e − x_post) + dq_post
        np.multiply(q0, ncp, out=J5)  # -c q0 + c q_home into row 5
        J5 += cqh
        _copyto(Jt, J.transpose(0, 2, 1))  # (n, 7, 6): a contiguous operand (3x matmul speed)
        np.matmul(J, Jt, out=Gp)  # (n, 6, 6)
        # contiguous operands: numpy's linalg and ufuncs on strided 4-D views cost 1.5-3x
        _copyto(G, Gp55)  # (mats (2, n, 5, 5): G + d² W⁻², G)
        np.add(G, damp, out=Gd)
        np.add(G, tshift, out=test)  # G − t² W⁻²
        # the errors in tool axes: R^T e_p, and the tilt about x and y (the weight is in the
        # solve), times the gain: the right-hand side of the first solve
        et = np.matmul(ew, R)  # (n, 2, 3): R^T e_p, R^T w
        np.multiply(et.reshape(n, 6)[:, :5], g, out=e)
        rhs_post[...] = Gp5
        ok = _pos_def(test)
        all_ok = _any(ok) == n
        if all_ok:
            x = _solve(mats, rhs)
            np.subtract(x[0], x[1], out=u1h)
        else:
            u1h[...] = 0.0
            if _any(ok):
                x = _solve(mats[:, ok], rhs[:, ok])
                u1[ok, :5] = x[0] - x[1]
        np.matmul(Jt, u1[:, :, None], out=dq3)  # (n, 7, 1)
        if not all_ok:
            dls = self.dls
            for k in np.flatnonzero(~ok).tolist():  # near a singularity: LeanDLS itself
                dq[k] = dls.solve(np.ascontiguousarray(J[k, :5]), e[k].tolist(), J[k, 5].copy())
        # joint speed limits (uniform scaling by the largest |dq_i| / dq_max_i above 1), then
        # the joint limits; a row whose |dq| are all below min(dq_max) has a ratio <= 1
        a = np.abs(dq)
        if _max(a, axis=None) > self.min_dq:  # (any |dq_i| above: NaN is neither)
            ratio = np.maximum.reduce(a / self.dq_max, axis=1)
            scale = ~(ratio <= 1.0)
            if _any(scale):
                dq[scale] /= ratio[scale, None]
        dq += q0
        if n == len(self.lo_n):
            return _uclip(dq, self.lo_n, self.hi_n, out=dq)
        return _uclip(dq, self.lo, self.hi, out=dq)


# the number of true rows: a test "any" 4x faster than .any(); numpy's C function without
# its Python wrapper where it has it (0.06 against 0.23 us, ~15 calls a tick)
_any = getattr(getattr(np, "_core", None), "_multiarray_umath", np).count_nonzero
_sum = np.add.reduce  # (the ufunc's reduce: 0.6 against 1.5 us for .sum() on 48 values)
_max = np.maximum.reduce
_CHUNK = 64  # ticks per chunk of the inputs and of the record buffer
_TINY = 1e-300  # |e| floor in a limit's ratio (any |e| below the limit gives the factor 1)
_YZX = np.array([1, 2, 0])
_ZXY_YZX = np.array([2, 0, 1, 1, 2, 0])  # [x_zxy, x_yzx] of an (N, 3)
_ZT6 = np.array([7, 8, 6, 8, 6, 7])  # R's column z (X[:, 6:9]) permuted: [z_yzx, z_zxy]
_DOT_PAIRS = np.array([3, 2, 2, 3])  # the partners of (FW, FC, NT, NE) in the dot products
_ZXY = np.array([2, 0, 1])
_uclip = (getattr(np, "_core", None) or np.core).umath.clip  # the ufunc, as avic.envs.arm.ik
# numpy's functions without their __array_function__ dispatch (~0.15-0.3 us a call: ~20 calls
# a tick), where numpy has them so (NEP 18's ``_implementation``: the same C function)
_concat = getattr(np.concatenate, "_implementation", np.concatenate)
_copyto = getattr(np.copyto, "_implementation", np.copyto)
_where = getattr(np.where, "_implementation", np.where)
_ZR = np.array([10, 8, 9, 9, 10, 8])  # the inputs' planned axis (columns 8-10): [Z_zxy, Z_yzx]


def _pos_def(M: Arr) -> NDArray[np.bool_]:
    """Rows of (N, m, m) symmetric matrices that are positive definite (a Cholesky
    factorisation succeeds, as ``mju_cholFactor`` in :class:`LeanDLS`)."""
    if _CHOL is not None:  # numpy's gufunc: a failed row's factor is NaN (no exception)
        with np.errstate(invalid="ignore"):
            L = _CHOL(M)
        return ~np.isnan(L[:, 0, 0])
    try:
        np.linalg.cholesky(M)
        return np.ones(M.shape[0], dtype=bool)
    except np.linalg.LinAlgError:
        out = np.zeros(M.shape[0], dtype=bool)
        for k in range(M.shape[0]):
            try:
                np.linalg.cholesky(M[k])
                out[k] = True
            except np.linalg.LinAlgError:
                pass
        return out


def _solve(a: Arr, b: Arr) -> Arr:
    """``numpy.linalg.solve`` of stacked systems ``a`` (..., m, m), ``b`` (..., m) vectors
    (the gufunc itself where numpy has it: its wrapper's checks cost more than the 48
    solves' share of a tick)."""
    if _SOLVE1 is not None:
        x: Arr = _SOLVE1(a, b)
        return x
    return np.asarray(np.linalg.solve(a, b[..., None])[..., 0], dtype=np.float64)


# numpy's linalg gufuncs (private; the wrappers are the fallback): the Cholesky test of every
# row in one call without the wrapper's exception, and the solve without its checks
_ULA = getattr(np.linalg, "_umath_linalg", None)
_CHOL = getattr(_ULA, "cholesky_lo", None)
_SOLVE1 = getattr(_ULA, "solve1", None)


def _into(get: Any) -> Any:
    """``out -> None``: a getter's result written into ``out`` (by the getter itself if it
    takes ``out``: a plug-in's batch may not)."""
    try:
        takes_out = "out" in inspect.signature(get).parameters
    except (TypeError, ValueError):
        takes_out = False
    if takes_out:
        return get

    def into(out: Arr) -> None:
        out[:] = get()

    return into


def _getter(g: Any, names: tuple[str, ...]) -> Any:
    """``(out=None) -> (len(rows), len(names))``: a group's recorded fields after its step
    (into ``out`` if given)."""
    if not isinstance(g, PerRun) or tuple(names) == tuple(g.RECORD_FIELDS):
        return g.record
    ctls = g.controllers

    def get(out: Arr | None = None) -> Arr:
        a = np.array([[float(getattr(c, n)) for n in names] for c in ctls]).reshape(
            len(ctls), len(names)
        )
        if out is None:
            return a
        out[:] = a
        return out

    return get


class _Segment:
    """The runs of one scene on one ``mujoco.batch.Batch`` (per-run fields expanded).

    ``rows`` are the runs' indices in the lockstep (consecutive); :meth:`views` gives what
    the tick reads (sensor force and torque, the sensor's rotation, the tool tip, the true
    contact force on the surface bodies, the contact count, the arm's joints),
    :meth:`command` and :meth:`step` advance the active runs with the servo commands,
    :meth:`check` reports the runs that diverged.
    """

    def __init__(self, rows: Sequence[int], scene: ArmScene, states: list[Arr],
                 springs: list[tuple[float, float]], nthread: int) -> None:  # fmt: skip
        self.rows = np.asarray(rows, dtype=np.intp)
        self.a, self.b = int(self.rows[0]), int(self.rows[-1]) + 1
        n = len(rows)
        sc = scene
        batch = self.batch = mujoco.batch.Batch(sc.model, n, nthread=nthread)
        # Batch.step's C call without its Python wrapper (the ids' checks, the nsim property:
        # ~1.5 us a call, a call per segment and step), where the bindings have it as
        # pinned (mujoco 4.1: ``_b.step(ids, nstep, stage) -> failures``, ``status`` live)
        raw = getattr(batch, "_b", None)
        self._raw_step = getattr(raw, "step", None)
        status = getattr(batch, "status", None)
        self._status: Arr = status if isinstance(status, np.ndarray) else np.zeros(0)
        if not isinstance(status, np.ndarray):
            self._raw_step = None
        batch.state[:] = np.array(states)
        # per-run model fields (expanded): the spring, and the contact proxy's pose
        stiff, damp = batch.expand("jnt_stiffness"), batch.expand("dof_damping")
        jid, dof = sc.mount.joint_id, sc.mount.dof_adr
        stiff[:, jid] = [a for a, _ in springs]
        damp[:, dof] = [b for _, b in springs]
        self.proxy_list: list[Any] = []
        extra: dict[str, Any] = {}
        if sc.proxy is not None:  # fresh per run, as a single run's freshly built scene
            self.proxy_list = [copy.copy(sc.proxy) for _ in range(n)]
            for p in self.proxy_list:
                p.reset()
            self.body_pos, self.body_quat = batch.expand("body_pos"), batch.expand("body_quat")
            extra = {"body_pos": self.body_pos, "body_quat": self.body_quat}
            p0 = sc.proxy
            self._pb, self._pp, self._pg = p0.body_id, p0.parent_id, p0.tool_geom
            # the surface body turns only if a joint of it or an ancestor does: its
            # rotation is then the same bits at every step (read once by _ProxyRows)
            self.fixed_parent = _fixed_orientation(sc.model, p0.parent_id, p0.body_id)
        # stand-ins of each run's MjModel for set_stiffness and ContactProxy.update: the rows
        # of the expanded fields
        self.model_rows = [
            _Row(jnt_stiffness=stiff[j], dof_damping=damp[j], opt=sc.model.opt,
                 **{name: a[j] for name, a in extra.items()})
            for j in range(n)
        ]  # fmt: skip
        # the collision guard of ArmEnv: the links' collisions (off after the reset) per run
        self.link_geoms, self.guard_geoms = list(sc.link_geoms), list(sc.guard_geoms)
        self.link_contype = np.array(sc.link_contype, dtype=np.int32)
        self.links_on = np.full(n, not sc.link_geoms)
        self.clearance = np.full(n, math.inf)
        self.contype = batch.expand("geom_contype") if sc.link_geoms else None
        self._gd = mujoco.MjData(sc.model)  # the poses of one run, for mj_geomDistance
        self._gmodel = sc.model
        # the single run's pre-check (ArmEnv.reset built it for this scene): pair k is
        # beyond the margin on run j when (W @ geom_xpos[j, :G])[k] >= b[k]
        W, b, _, _ = scene_guard_bounds(sc)
        self._guard_Wt, self._guard_b, self._guard_G = W.T.copy(), b, W.shape[1] // 3
        # bound before the first call (a field bound later reads zero until the next one)
        self.qpos, self.ctrl, sd, xmat, xpos, cfrc, self.ncon = (batch.bind(f) for f in (
            "qpos", "ctrl", "sensordata", "site_xmat", "site_xpos", "cfrc_ext", "ncon"))  # fmt: skip
        self.gxpos, self.gxmat = batch.bind("geom_xpos"), batch.bind("geom_xmat")
        self.bxpos, self.bxmat = batch.bind("xpos"), batch.bind("xmat")
        self.time = batch.bind("time")
        if self.proxy_list:  # the proxies' inputs (live views of the bound fields)
            self._pg_view = self.gxpos[:, self._pg]
            self._pp_view, self._rp_view = self.bxpos[:, self._pp], self.bxmat[:, self._pp]
        self.prox_views = (
            [_TimeRow(self.gxpos[k], self.bxpos[k], self.bxmat[k], self.time, k) for k in range(n)]
            if self.proxy_list else []
        )  # fmt: skip
        self.F = sd[:, sc.adr_force : sc.adr_force + 3]
        self.TAU = sd[:, sc.adr_torque : sc.adr_torque + 3]
        # both as one view where the torque follows the force (the usual sensor order)
        adjacent = sc.adr_torque == sc.adr_force + 3
        self.FT: Arr | None = sd[:, sc.adr_force : sc.adr_force + 6] if adjacent else None
        self.R = xmat[:, sc.site_ft]
        self.PT = xpos[:, sc.site_tool]
        bodies = sorted({int(sc.model.geom_bodyid[g]) for g in sc.surface_geoms})
        self.cfrc, self.bodies = cfrc, bodies
        self._fc_view = cfrc[:, bodies[0], 3:] if len(bodies) == 1 else None  # live
        self.Q7 = self.qpos[:, :7]
        self.warn = batch.warning
        self._warn1 = self.warn[:, :, 1]  # the warning counters, (n, mjNWARNING)
        self._q0 = self.qpos[:, 0]
        self._ids: NDArray[np.intp] | None = None
        self._idle = False
        self._all = np.ones(n, dtype=bool)
        batch.forward()  # the derived fields of each run's start (its reset's mj_forward)

    def _fc(self) -> Arr:
        if self._fc_view is not None:
            return self._fc_view
        return self.cfrc[:, self.bodies, 3:].sum(axis=1)

    def views(self) -> tuple[Arr, ...]:
        """The live (n, ...) views (cfrc_ext of several surface bodies is summed, a copy)."""
        return self.F, self.TAU, self.R, self.PT, self._fc(), self.ncon, self.Q7

    # -- the contact proxies' inputs and outputs (_ProxyRows), or each run's own ------------
    def p_tool_geom(self) -> Arr:
        return self._pg_view

    def p_parent(self) -> Arr:
        return self._pp_view

    def R_parent(self) -> Arr:
        return self._rp_view

    def set_proxy(self, pos: Arr, quat: Arr) -> None:
        self.body_pos[:, self._pb] = pos
        self.body_quat[:, self._pb] = quat

    def update_proxies(self, active: NDArray[np.bool_]) -> None:
        """Each active run's own :meth:`ContactProxy.update` (a kind :class:`_ProxyRows`
        does not cover)."""
        live = active[self.a : self.b]
        for k in np.flatnonzero(live).tolist():
            self.proxy_list[k].update(self.model_rows[k], self.prox_views[k])

    # -- the collision guard ----------------------------------------------------------------
    def guard(self, active: NDArray[np.bool_], t: float) -> None:
        """:meth:`ArmEnv._guard` for the active runs: the links' smallest distance to the
        surface geoms (``mj_geomDistance`` on the run's poses, one physics step old, capped
        at ``GUARD_MARGIN``); a run's links collide from the first time one is nearer.

        A pair the single run's pre-check (:func:`avic.envs.arm.run.guard_bounds`, the same
        table) places beyond the margin is not measured: its capped distance is the margin,
        what ``mj_geomDistance`` would return."""
        if not self.link_geoms:
            return
        act = np.flatnonzero(active[self.a : self.b])
        if not len(act):
            return
        n, G = len(self.rows), self._guard_G
        xpos = self.gxpos[:, :G].reshape(n, 3 * G)  # (n, 3 G)
        # the pairs (link li, surface geom si) the pre-check cannot place beyond the margin,
        # as (run, li * S + si), by run
        rk, pk = np.nonzero(xpos @ self._guard_Wt < self._guard_b)
        clear = self.clearance
        clear[act] = np.minimum(clear[act], GUARD_MARGIN)  # a run's distances are capped
        if not len(rk):
            return
        live = active[self.a : self.b]
        gd, model = self._gd, self._gmodel
        dist = mujoco.mj_geomDistance
        links, guards = self.link_geoms, self.guard_geoms
        S = len(guards)
        gxpos, gxmat = gd.geom_xpos, gd.geom_xmat
        pk_l = pk.tolist()
        j = 0
        for k, pairs in itertools.groupby(rk.tolist()):  # (rk is sorted)
            j1 = j + sum(1 for _ in pairs)
            if live[k]:
                near = GUARD_MARGIN
                gxpos[:], gxmat[:] = self.gxpos[k], self.gxmat[k]  # run k's poses (all geoms)
                for pair in pk_l[j:j1]:
                    li, si = divmod(pair, S)
                    d = dist(model, gd, links[li], guards[si], GUARD_MARGIN, None)
                    if d < near:
                        near = d
                self._guard_done(k, near)
            j = j1

    def _guard_done(self, k: int, near: float) -> None:
        """Run k's smallest capped distance this guard tick: its clearance, and its links'
        collisions from the first time one is nearer than the margin."""
        if near < self.clearance[k]:
            self.clearance[k] = near
        if near < GUARD_MARGIN and not self.links_on[k]:
            assert self.contype is not None
            self.contype[k, self.link_geoms] = self.link_contype
            self.links_on[k] = True

    # -- physics ----------------------------------------------------------------------------
    def command(self, u: Arr, active: NDArray[np.bool_] | None) -> None:
        """The servo commands ``u`` (N, 7) to this segment's active runs (the next steps
        advance those only; ``active`` None: every run is)."""
        self._errors: list[tuple[int, str]] = []
        if active is None:
            self._idle = False
            self._act = self._all
            self._ids = None
            self.ctrl[:, :7] = u[self.a : self.b]
            return
        act = active[self.a : self.b]
        n_act = _any(act)
        self._idle = not n_act
        self._act = act
        if self._idle:
            return
        if n_act == len(act):
            self._ids = None
            self.ctrl[:, :7] = u[self.a : self.b]
        else:
            self._ids = ids = np.flatnonzero(act)
            self.ctrl[ids, :7] = u[self.a + ids]

    def step(self, nstep: int) -> None:
        """``nstep`` physics steps of the commanded runs (a run that fails is reported by
        :meth:`check`)."""
        if self._idle:
            return
        raw = self._raw_step
        if raw is not None:  # the C call itself: ids sorted, unique, in range (flatnonzero)
            ids = self._ids
            if raw(None if ids is None else ids.astype(np.int32), nstep, 0):
                sel = np.arange(len(self.rows)) if ids is None else ids  # the wrapper's _check
                for k in sel[self._status[sel] != 0].tolist():
                    self._errors.append((int(k), self.batch.error(k) or "MuJoCo error"))
            return
        try:
            self.batch.step(self._ids, nstep=nstep)
        except mujoco.batch.SimulationError as err:
            for k in err.ids.tolist():  # simulations of this batch
                self._errors.append((int(k), self.batch.error(k) or "MuJoCo error"))

    def check(self, t: float, q_finite: bool | None = None) -> list[tuple[int, str]]:
        """The commanded runs that diverged in this tick's steps (lockstep rows, reason);
        ``q_finite``: every run's first joint is finite (the caller's test of all segments at
        once; None: this segment's own)."""
        if self._idle:
            return []
        if q_finite is None:
            q_finite = math.isfinite(self._q0.sum())
        if not self._errors and q_finite and not _any(self._warn1):
            return []  # (a non-finite qpos makes the sum non-finite; a false alarm is sorted below)
        out = [(self.a + k, f"simulation diverged at t = {t:.3f} s ({why})")
               for k, why in self._errors]  # fmt: skip
        warn = self._warn1
        bad = ~np.isfinite(self._q0)
        if _any(warn) or _any(bad):
            bad |= (warn != 0).any(axis=1)
            done = {k for k, _ in out}
            for k in np.flatnonzero(bad & self._act).tolist():
                if self.a + k in done:
                    continue
                names = [mujoco.mjtWarning(w).name for w in np.flatnonzero(warn[k])]
                out.append((self.a + k, f"simulation diverged at t = {t:.3f} s "
                            f"({', '.join(names) or 'NaN state'})"))  # fmt: skip
        return out


class _Row:
    """One simulation's rows of expanded model fields, as an MjModel-like object."""

    def __init__(self, **fields: Any) -> None:
        self.__dict__.update(fields)


class _TimeRow:
    """A simulation's poses and its (live) time (an MjData stand-in for
    :meth:`ContactProxy.update`)."""

    def __init__(self, geom_xpos: Arr, xpos: Arr, xmat: Arr, time: Arr, k: int) -> None:
        self.geom_xpos, self.xpos, self.xmat, self._time, self._k = geom_xpos, xpos, xmat, time, k

    @property
    def time(self) -> float:
        return float(self._time[self._k])


def _ft(sg: _Segment) -> Arr:
    """A segment's force and torque readings as one (n, 6) view (adjacent in sensordata)."""
    if sg.FT is None:
        raise ValueError("lockstep: the force and torque readings are not adjacent")
    return sg.FT


def _no_clock() -> float:
    return 0.0


# ----------------------------------------------------------------------------------------
# the surfaces under the tools and the height-field contact proxies, on rows


def _wave_terms(s: Surface) -> tuple[float, tuple[tuple[float, float, float, float], ...]] | None:
    """``(t, ((k, φ, A, A k), ...))`` of a surface whose local height is
    ``f = t u + Σ A sin(k u + φ)`` as the base classes' scalar code evaluates it
    (:class:`LinearSurface` and :class:`WaveSurface` kinds that keep their methods), from
    its public description with the expressions of their ``_setup``; ``None`` for any other
    kind (it is evaluated by its own scalar calls, per run)."""
    cls = type(s)
    if (cls.local_height_at is LinearSurface.local_height_at
            and cls.height_normal_at is LinearSurface.height_normal_at):  # fmt: skip
        return math.tan(math.radians(s.mean_slope_deg())), ()
    if (cls.local_height_at is WaveSurface.local_height_at
            and cls.height_normal_at is Surface.height_normal_at):  # fmt: skip
        assert isinstance(s, WaveSurface)
        waves = []
        for a, lam, ph in s.waves():
            k = 2.0 * math.pi / lam
            waves.append((k, math.radians(ph), a, a * k))
        return math.tan(math.radians(s.mean_slope_deg())), tuple(waves)
    return None


class _WaveRows:
    """The local height ``f(u)`` and slope ``f_u(u)`` of wave-family surfaces, one per row:
    the scalar ``local_height_at`` on (n,) rows, term by term in its order (sin and cos are
    numpy's, equal to ``math``'s to the last bit on the platforms we measured; a row with
    fewer waves is padded with zero terms, which add exactly 0.0)."""

    def __init__(self, terms: Sequence[tuple[float, tuple[tuple[float, float, float, float], ...]]]) -> None:  # fmt: skip
        n = len(terms)
        self.W = W = max((len(w) for _, w in terms), default=0)
        self.t = np.array([t for t, _ in terms])
        self.K, self.PH, self.A, self.AK = (np.zeros((n, W)) for _ in range(4))
        for j, (_, waves) in enumerate(terms):
            for w, (k, ph, a, ak) in enumerate(waves):
                self.K[j, w], self.PH[j, w], self.A[j, w], self.AK[j, w] = k, ph, a, ak
        # the buffers of at(): its terms (n, 2, W), their sums (n, 2) and the views of both
        self.S, self.acc = np.zeros((n, 2, W)), np.zeros((n, 2))
        self.S_w = [self.S[:, :, w] for w in range(W)]
        self.S_sin, self.S_cos = self.S[:, 0], self.S[:, 1]
        self.AAK = np.stack([self.A, self.AK], axis=1)  # (n, 2, W), as S
        self.acc_f, self.acc_fu = self.acc[:, 0], self.acc[:, 1]

    def at(self, u: Arr) -> tuple[Arr, Arr]:
        """``(f, f_u)`` (n,) at local ``u`` (n,) [m] (``f_v`` is 0 for this family): views of
        a buffer, valid until the next call."""
        if not self.W:
            return self.t * u, self.t
        arg = u[:, None] * self.K
        arg += self.PH
        # self.S (n, 2, W): A sin(arg), A k cos(arg)
        np.sin(arg, out=self.S_sin)
        np.cos(arg, out=self.S_cos)
        np.multiply(self.S, self.AAK, out=self.S)  # [A sin; A k cos]: both in one call
        acc = self.acc  # (n, 2): f = t u + Σ A sin, f_u = t + Σ A k cos, term by term
        np.multiply(self.t, u, out=self.acc_f)
        _copyto(self.acc_fu, self.t)
        for Sw in self.S_w:
            acc += Sw
        return self.acc_f, self.acc_fu


class _Surfaces:
    """The true surface under each run's tool, as the single run's ``height_normal_at``:
    the wave family (plane, slope, sinusoid, complex) for all rows at once (:class:`_WaveRows`),
    any other kind by its own scalar call per run."""

    def __init__(self, surfaces: Sequence[Surface]) -> None:
        terms = [_wave_terms(s) for s in surfaces]
        self.rows: _WaveRows | None = None
        self.calls = [s.height_normal_at for s in surfaces]
        if all(tm is not None for tm in terms):
            self.rows = _WaveRows([tm for tm in terms if tm is not None])
            self.cxy = np.array([s.center_xy for s in surfaces], dtype=float)  # (n, 2)
            self.c = np.array([math.cos(s.yaw) for s in surfaces])
            self.s = np.array([math.sin(s.yaw) for s in surfaces])
            self.cs = np.stack([self.c, self.s])  # (2, n)
            self.cxy_c = np.ascontiguousarray(self.cxy.T)  # (2, n)
            self.z0 = np.array([float(s.config.z0) for s in surfaces])

    def at(self, p: Arr, n: Arr, out: Arr | None = None) -> Arr:
        """Height (n,) [m] under the world points ``p`` (n, 3) [m] (their x and y), into
        ``out`` (n,) if given, and returned; the unit outward normals into ``n`` (n, 3)."""
        if out is None:
            out = np.empty(len(p))
        wr = self.rows
        if wr is None:
            hn = np.array([f(a, b) for f, (a, b, _) in zip(self.calls, p.tolist(), strict=True)])
            n[:] = hn[:, 1:]
            out[:] = hn[:, 0]
            return out
        # component by component, (2, n) rows
        d = p.T[:2] - self.cxy_c  # x - c_x, y - c_y
        d *= self.cs  # (c (x - c_x), s (y - c_y))
        u = d[0] + d[1]
        f, fu = wr.at(u)
        g = self.cs * fu  # c f_u - s f_v, s f_u + c f_v with f_v = 0
        g2 = g * g
        den = 1.0 + g2[0]
        den += g2[1]
        inv = 1.0 / np.sqrt(den)
        nT = n.T
        np.multiply(g, -inv, out=nT[:2])  # -(g inv), exactly
        nT[2] = inv
        return np.add(self.z0, f, out=out)


class _ProxyRows:
    """:meth:`ContactProxy.update` for the runs on height fields, all at once: each run's
    proxy box moved to the tangent plane under its tool's sphere centre before every
    physics step (the same fixed-point iteration, row by row in its order; a row stops
    iterating where the single run's would, so its foot is the single run's).

    ``segs`` are the segments with a proxy (their rows consecutive, in order); the proxies'
    surfaces must be of the wave family (:func:`_wave_terms`)."""

    def __init__(self, segs: Sequence[_Segment]) -> None:
        self.segs = list(segs)
        px = [p for sg in segs for p in sg.proxy_list]
        terms = [_wave_terms(p.surface) for p in px]
        self.surf = _WaveRows([tm for tm in terms if tm is not None])
        self.n = n = len(px)
        self.hu = np.array([0.5 * p.surface.config.size[0] for p in px])
        self.hv = np.array([0.5 * p.surface.config.size[1] for p in px])
        self.thick = np.array([p.half_thickness for p in px])
        self.far = np.array([p.far for p in px])
        self.tol = np.array([p.tol for p in px])
        iters = {p.max_iter for p in px}
        if len(iters) != 1:
            raise ConfigError("lockstep: the contact proxies differ in max_iter", field="proxy")
        self.max_iter = iters.pop()
        self.one = len(segs) == 1
        self.nhu, self.nhv = -self.hu, -self.hv
        if not (np.all(self.hu > 0.0) and np.all(self.hv > 0.0)):
            raise ConfigError("lockstep: a height field of zero size", field="surface")
        # the state of ContactProxy.reset: no last position (the first update neither
        # extrapolates nor warm-starts), foot at the origin
        self.first = True
        self.last = np.zeros((n, 3))
        self.fl_u, self.fl_v, self.fp_u, self.fp_v = (np.zeros(n) for _ in range(4))
        self.normal: Arr | None = None  # (n, 3) world, after the first update
        self.pos, self.quat = np.zeros((n, 3)), np.zeros((n, 4))
        self.nl = np.zeros((n, 3))  # the local normal (n_u, n_v = 0, n_w)
        # surface bodies that cannot turn (slide mounts): their rotations read once, now
        self.fixed = all(getattr(sg, "fixed_parent", False) for sg in segs)
        self.Rt: Arr | None = None
        self.ident = False
        if self.fixed:
            self.Rt = _concat([sg.R_parent() for sg in segs]).reshape(n, 3, 3)
            self.RtT = np.ascontiguousarray(self.Rt.transpose(0, 2, 1))
            # unrotated bodies (the paper's scenes): R^T x and R n are x and n themselves
            # (einsum's sums 1 x_i + 0 x_j are x_i: the same values)
            self.ident = bool(np.array_equal(self.Rt, np.broadcast_to(np.eye(3), self.Rt.shape)))
        self.Rb = np.zeros((n, 9))  # the rotations of bodies that can turn, each update
        # c - p_body, (n, 3), by segment (the live views of its inputs): two buffers in turn
        # (the last update's is kept as self.last)
        self._D = (np.zeros((n, 3)), np.zeros((n, 3)))
        self._diff = []
        for D in self._D:
            ops, a = [], 0
            for sg in segs:
                b = a + len(sg.rows)
                ops.append((sg.p_tool_geom(), sg.p_parent(), D[a:b]))
                a = b
            self._diff.append(ops)
        self._turn = 0

    def _inputs(self) -> tuple[Arr, Arr | None]:
        """The tool sphere centres less the surface bodies' positions and (unless fixed) the
        bodies' rotations, (n, 3), (n, 9)."""
        self._turn ^= 1
        for C, B, d in self._diff[self._turn]:
            np.subtract(C, B, out=d)
        D = self._D[self._turn]
        if self.fixed:
            return D, None
        _concat([sg.R_parent() for sg in self.segs], out=self.Rb)
        return D, self.Rb

    def update(self, live: NDArray[np.bool_]) -> None:
        """Move the proxies of the rows ``live`` (n,) (the others are not stepped: their
        values are computed and ignored)."""
        D, Rb = self._inputs()  # tool sphere centres less the bodies' positions, rotations
        n = self.n
        Rt = self.Rt if Rb is None else Rb.reshape(n, 3, 3)
        assert Rt is not None
        # R^T (c - p_body): the sphere centre in the body frame (the scalar code's sums)
        c = D if self.ident else np.einsum("nji,nj->ni", Rt, D)
        if self.first:  # no last position: no extrapolation, the foot starts under c
            self.first = False
            cx = c
            u, v = c[:, 0], c[:, 1]
        else:  # a live run's time advanced since its last update: extrapolate one step,
            # warm-start from the last foot moved on by its last step
            cx = 2.0 * c
            cx -= self.last
            u = 2.0 * self.fl_u
            u -= self.fp_u
            v = 2.0 * self.fl_v
            v -= self.fp_v
        self.last = c
        self.fp_u, self.fp_v = self.fl_u, self.fl_v
        cu, cv, cw = cx[:, 0], cx[:, 1], cx[:, 2]
        hu, hv, nhu, nhv, far, tol = self.hu, self.hv, self.nhu, self.nhv, self.far, self.tol
        # f_v = 0 for this family: n_v = -0, the next v is c_v and only |c_v - v| enters the
        # test (the first iteration's v is the warm start, clipped; later ones c_v, clipped)
        # min(hv, max(-hv, v)) by the clip ufunc: min(max(x, lo), hi), NaN kept, as the two
        # calls (the bounds are nonzero: no signed zero to choose; one call less each)
        v = v1 = _uclip(v, nhv, hv)
        dv = np.abs(cv - v)
        u = _uclip(u, nhu, hu)
        done = ~live
        done0: NDArray[np.bool_] | None = None
        last_it = self.max_iter - 1
        for it in range(self.max_iter):
            f, fu = self.surf.at(u)
            inv = 1.0 / np.sqrt(1.0 + fu * fu)  # n = (-f_u, -f_v, 1) / |.|
            nu = fu * inv
            np.negative(nu, out=nu)
            d = (cu - u) * nu  # (c - foot)·n (the v term adds zeros)
            d += (cw - f) * inv
            un = cu - d * nu
            conv = np.abs(un - u)
            conv += dv
            done = done | (conv < tol) | (d > far)
            if _any(done) == n:
                break
            if it == last_it:  # the scalar loop ran out: the last (u, v), unclipped
                u = _where(done, u, un)
                v = _where(done, v, cv)
                break
            if it == 0:
                done0 = done
                v = _uclip(cv, nhv, hv)
                dv = np.abs(cv - v)
            u = _uclip(_where(done, u, un), nhu, hu)
        if done0 is not None:  # rows done in the first iteration keep its v
            v = _where(done0, v1, v)
        self.fl_u, self.fl_v = u, v
        t = self.thick
        pos, quat = self.pos, self.quat
        np.subtract(u, t * nu, out=pos[:, 0])  # the box's centre: the foot less t along n
        pos[:, 1] = v  # v - t n_v, n_v = -0
        np.subtract(f, t * inv, out=pos[:, 2])
        onep = 1.0 + inv  # the rotation taking +z to n: (1 + n_w, -n_v, n_u, 0) normalised
        q = 1.0 / np.sqrt(2.0 * onep)
        np.multiply(onep, q, out=quat[:, 0])  # quat[:, 1] = -n_v q = 0, quat[:, 3] = 0
        np.multiply(nu, q, out=quat[:, 2])
        nl = self.nl
        nl[:, 0] = nu
        nl[:, 2] = inv
        if self.ident:
            self.normal = nl  # (its rows are rewritten by the next update only)
        else:
            RtT = self.RtT if Rb is None else np.ascontiguousarray(Rt.transpose(0, 2, 1))
            self.normal = np.einsum("nji,nj->ni", RtT, nl)
        if self.one:
            self.segs[0].set_proxy(pos, quat)
            return
        a = 0
        for sg in self.segs:
            b = a + len(sg.rows)
            sg.set_proxy(pos[a:b], quat[a:b])
            a = b
