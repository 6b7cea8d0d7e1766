"""A gymnasium wrapper of both levels (the optional extra ``gym``: ``pip install avic-sim[gym]``).

:class:`ForceTrackingEnv` turns a scenario into a ``gymnasium.Env`` whose agent commands
the normal offset ê, the same command the impedance controllers give::

    import gymnasium
    from avic.envs.gym import ForceTrackingEnv
    from avic.scenario import resolve

    env = ForceTrackingEnv(resolve("plane-constant"))  # the scenario's level
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

Observation space: ``Box(low, high, shape=(5,), float64)``, per step (one loop period):

=====  ===================================================  ================  =========
index  what                                                 unit              bounds
=====  ===================================================  ================  =========
0      f_d, the desired normal force                        N                 ±1e4
1      f_meas, the measured normal force (the last finite   N                 ±1e4
       reading while the sensor gives none)
2      Δf = f_d − f_meas                                    N                 ±2e4
3      e, the tool relative to the estimated surface along  m                 ±1
       its normal into it (what ê commands)
4      progress t / duration                                -                 [0, 1]
=====  ===================================================  ================  =========

Values beyond the bounds are clipped into them. Action space: ``Box(-e_max, e_max,
shape=(1,), float64)``: ê [m] for the next period (``e_max`` = 5 cm by default; the
1-D model's x_c = x̂_e + ê, the arm's target the path point on the estimated surface
moved ê along −n̂).

Reward: ``−(Δf / f_scale)²`` (``f_scale`` = 20 N) per step, on the *measured* force (what
a real cell knows); ``info`` holds the true force (``f_true``), contact and the stop
reason. An episode ends ``truncated`` when the scenario's duration is over and
``terminated`` when the run stops (divergence, the arm's force limit, a non-finite action).
The 1-D model is deterministic; on the arm ``reset(seed=s)`` seeds the sensor noise.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium
import numpy as np
from avic.envs.env import Obs
from gymnasium import spaces

F_BOUND = 1e4  # [N] the observation bound of forces
E_BOUND = 1.0  # [m] the observation bound of e


class ForceTrackingEnv(gymnasium.Env):
    """A scenario as a gymnasium environment (module docstring: spaces and reward).

    Args:
        scenario: an ``avic.scenario.Scenario``.
        level: ``"1d"`` or ``"arm"``; default the scenario's.
        e_max: the action bound [m].
        f_scale: the force of the reward's scale [N].
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012 (gymnasium's declaration)

    def __init__(self, scenario: Any, level: str | None = None, *, e_max: float = 0.05,
                 f_scale: float = 20.0) -> None:  # fmt: skip
        scn = scenario.with_level(level) if level is not None else scenario
        self.scenario = scn
        self.level = scn.level
        if self.level == "arm":
            from avic.envs.arm.run import ArmEnv, build_scene

            self._env: Any = ArmEnv(scene=build_scene(scn))  # compiled once, reset per episode
        else:
            from avic.envs.oned import OneDEnv

            self._env = OneDEnv()
        self.f_scale = float(f_scale)
        hi = np.array([F_BOUND, F_BOUND, 2 * F_BOUND, E_BOUND, 1.0])
        lo = np.array([-F_BOUND, -F_BOUND, -2 * F_BOUND, -E_BOUND, 0.0])
        self.observation_space = spaces.Box(lo, hi, dtype=np.float64)
        self.action_space = spaces.Box(-e_max, e_max, shape=(1,), dtype=np.float64)
        self._lo, self._hi = lo, hi
        self._f_held = 0.0
        self._duration = float(scn.duration)

    def _vector(self, o: Obs) -> np.ndarray:
        if math.isfinite(o.f_meas):
            self._f_held = o.f_meas
        f = self._f_held
        e = o.e if math.isfinite(o.e) else 0.0
        v = np.array([o.f_d, f, o.f_d - f, e, min(1.0, o.t / self._duration)])
        return np.clip(v, self._lo, self._hi)

    def _info(self, o: Obs) -> dict[str, Any]:
        return {"t": o.t, "f_true": o.f_true, "in_contact": o.in_contact,
                "sensor_valid": o.sensor_valid, "stop_reason": o.stop_reason}  # fmt: skip

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._f_held = 0.0
        o = self._env.reset(self.scenario, seed=seed)
        return self._vector(o), self._info(o)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        e_hat = float(np.asarray(action, dtype=float).reshape(-1)[0])
        o = self._env.step(e_hat)
        v = self._vector(o)
        reward = -float((v[2] / self.f_scale) ** 2)
        return v, reward, o.terminated, o.truncated, self._info(o)
