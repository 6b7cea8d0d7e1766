"""The environment API of both levels: ``reset(scenario, seed) -> Obs``, ``step(action) -> Obs``.

:class:`avic.envs.oned.OneDEnv` (the paper's 1-D contact model) and
:class:`avic.envs.arm.run.ArmEnv` (the MuJoCo Panda) own the plant; the caller owns the
controller, so a researcher can reset the arm, observe it and act from Python (RL, MPC,
another command interface). The CLI's loops (``simulate``, ``simulate_arm``) are thin
loops over these environments with a :class:`avic.controllers.ForceController`::

    env = OneDEnv()                       # or ArmEnv()
    obs = env.reset(scenario, seed=0)
    controller.reset(e0=env.e0)
    while not obs.done:
        e_hat = controller.step(obs.f_d, obs.f_meas)
        obs = env.step(e_hat)             # a float is a NormalOffset

One step is one loop period ``env.dt``. An observation is taken at the start of a period
(time ``obs.t``), the action is held over it, and the next observation is that of the next
period. Actions:

* :class:`NormalOffset` (or a bare float) ê [m]: what the controllers return, the commanded
  position relative to the estimated surface along its normal into it (the 1-D model:
  x_c = x̂_e + ê; the arm: the path point on the estimated surface moved ê along −n̂, the
  tool axis along −n̂);
* :class:`ToolTarget`: a Cartesian target, the tool position and axis in world [m] (the
  1-D model: the position x_c along the normal, ``position`` a float).

Normal coordinates (``x``, ``x_e``, ``x_ref``) are those of the trace: the 1-D model's x
grows into the surface; on the arm they are vertical offsets from the tool's start height.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class NormalOffset:
    """Action: ê [m] along the estimated surface normal into the surface."""

    e_hat: float


@dataclass(frozen=True, slots=True)
class ToolTarget:
    """Action: a Cartesian tool target.

    Attributes:
        position: the tool tip in world [m] (3,); on the 1-D level the position x_c [m]
            along the normal (a float).
        axis: the tool axis in world (3,), pointing into the surface (any positive
            length); ``None``: along −n̂ of the estimated surface at the target. The 1-D
            level has none.
    """

    position: Vec3 | float
    axis: Vec3 | None = None


Action = NormalOffset | ToolTarget | float


@dataclass(frozen=True)
class Obs:
    """What an environment shows at the start of a loop period.

    Attributes:
        t: time [s].
        f_d: desired normal force at ``t`` [N] (the scenario's profile, capped on the arm
            at ``arm.fd_limit``).
        k_e: environment stiffness at ``t`` [N/m].
        f_meas: measured normal force [N], positive pressing: the F/T sensor's force
            projected on the estimated normal (NaN when the sensor gives none); the 1-D
            model measures the true force.
        f_true: true normal contact force [N].
        x, x_e, x_ref: the tool, the true surface under it and its estimate [m], normal
            coordinates (module docstring).
        e: the tool's position relative to the estimated surface, along its normal into it
            [m] (x − x_ref): what ê commands.
        in_contact: the tool touches the surface with a positive force.
        sensor_valid: ``f_meas`` is a finite number.
        saturated: the true force exceeds the safety limit (the arm's ``force_limit``; the
            next step retracts and stops).
        sensor_age: time since the last fresh, finite sensor sample [s] (the arm stops
            when it exceeds ``arm.sensor_timeout``; 0 on the 1-D level).
        done: the run is over: its time is up (``stop_reason`` empty) or it stopped.
        stop_reason: why it stopped early ("" if it did not).
        p_tool: tool tip position in world [m] (3,) (arm only).
        n_est: outward unit normal of the estimated surface under the tool (3,) (arm only).
        p_est: the estimated surface point under the tool in world [m] (3,) (arm only).
        f_sensor: the measured force (gravity-compensated, filtered, delayed) in world [N]
            (3,), the force on the surface (arm only).
        tau_sensor: the measured torque in world [N m] (3,) (arm only).
        f_contact: the true contact force the tool exerts on the surface, world [N] (3,)
            (normal and tangential: friction) (arm only).
        q, qd: joint positions [rad] and velocities [rad/s] (7,) (arm only).
    """

    t: float
    f_d: float
    k_e: float
    f_meas: float
    f_true: float
    x: float
    x_e: float
    x_ref: float
    e: float
    in_contact: bool
    sensor_valid: bool = True
    saturated: bool = False
    sensor_age: float = 0.0
    done: bool = False
    stop_reason: str = ""
    p_tool: Vec3 | None = None
    n_est: Vec3 | None = None
    p_est: Vec3 | None = None
    f_sensor: Vec3 | None = None
    tau_sensor: Vec3 | None = None
    f_contact: Vec3 | None = None
    q: tuple[float, ...] | None = None
    qd: tuple[float, ...] | None = None

    @property
    def truncated(self) -> bool:
        """Done because the run's time is up."""
        return self.done and not self.stop_reason

    @property
    def terminated(self) -> bool:
        """Done because the run stopped early (diverged, safety limit, bad action)."""
        return self.done and bool(self.stop_reason)


_new = object.__new__
_set = object.__setattr__


def make_obs(
    t: float, f_d: float, k_e: float, f_meas: float, f_true: float, x: float, x_e: float,
    x_ref: float, e: float, in_contact: bool, sensor_valid: bool, saturated: bool,
    sensor_age: float, done: bool, stop_reason: str, p_tool: Vec3 | None, n_est: Vec3 | None,
    p_est: Vec3 | None, f_sensor: Vec3 | None, tau_sensor: Vec3 | None,
    f_contact: Vec3 | None, q: tuple[float, ...] | None, qd: tuple[float, ...] | None,
) -> Obs:  # fmt: skip
    """``Obs(...)`` with every field given in order, built without the frozen ``__init__``'s
    23 ``object.__setattr__`` calls (the same object at a third of the cost: the arm loop
    builds one per tick; ``tests/test_env.py``)."""
    o = _new(Obs)
    _set(o, "__dict__", {
        "t": t, "f_d": f_d, "k_e": k_e, "f_meas": f_meas, "f_true": f_true, "x": x,
        "x_e": x_e, "x_ref": x_ref, "e": e, "in_contact": in_contact,
        "sensor_valid": sensor_valid, "saturated": saturated, "sensor_age": sensor_age,
        "done": done, "stop_reason": stop_reason, "p_tool": p_tool, "n_est": n_est,
        "p_est": p_est, "f_sensor": f_sensor, "tau_sensor": tau_sensor, "f_contact": f_contact,
        "q": q, "qd": qd,
    })  # fmt: skip
    return o


class Env(Protocol):
    """What both environments offer."""

    @property
    def dt(self) -> float:
        """The loop period [s]: one step."""
        ...

    @property
    def e0(self) -> float:
        """ê at the start [m] (reset a controller with it)."""
        ...

    def reset(self, scenario: object, seed: int | None = None) -> Obs:
        """Start a run of ``scenario``; ``seed`` replaces the scenario's seed."""
        ...

    def step(self, action: Action) -> Obs:
        """Hold ``action`` for one period; the observation of the next one."""
        ...


def normal_offset(action: Action) -> float | None:
    """ê [m] of a :class:`NormalOffset` or a bare number; ``None`` for a :class:`ToolTarget`."""
    if isinstance(action, NormalOffset):
        return action.e_hat
    if isinstance(action, ToolTarget):
        return None
    if isinstance(action, bool) or not isinstance(action, (int, float)):
        raise TypeError(f"an action is a float (ê), NormalOffset or ToolTarget, not {action!r}")
    return float(action)
