"""The arm's controller rule: how a controller written for the paper's 1-D loop runs on the
position-servoed arm (docs/arm.md, "One rule from the paper to the arm").

:func:`arm_controller` is applied identically to every controller kind when a 1-D scenario
runs on the arm (``avic compare --level arm``, ``avic run SCENARIO --level arm``); the raw
Table 1 gains stay available as the ``paper-raw`` suite. All of it follows from one number,
the bandwidth ω_s the arm's position servo follows (``arm.servo_bandwidth``, 100 rad/s):

1. approach cap: ``max_rate`` = 20 mm/s (with the controller's anti-windup): the impedance
   filter may not drive the tool into the surface faster than the arm can stop it;
2. derivative filter: ``derivative_cutoff`` = 30 Hz (≈ ω_s / (2π) · 2): the measured-force
   derivative is sensor noise above what the servo can act on;
3. derivative gain bound: k_d ≤ ((k + k_e k_p) / (ω_s / 5) − b) / k_e, so that the slow
   contact pole −(k + k_e k_p) / (b + k_e k_d) stays at least ω_s / 5 (a force loop that
   settles in ~0.25 s instead of the 2 s that Table 1's k_d = 2 gives once the mass is
   raised); k_e is the scenario's largest stiffness;
4. the mass rule (in the loop, ``arm.mass_rule = "auto"``): m is raised until the fastest
   contact pole is below ω_s;
5. the path starts where contact is made (:func:`approach_time`): the capped approach needs
   (gap + f_d / k_e) / max_rate to cross the start gap and build f_d (0.6 s for the paper
   cases: 10 mm + 2 mm at 20 mm/s); the tool waits at the path start until then and starts
   from rest with the smooth time law (``ARM_PATH_ACCEL``, ``ARM_PATH_JERK``: 0.23 s to the
   paper's 15 cm/s), instead of wiping the first 7-9 cm in the air.

Settings a controller already has (a cap, a filter) are kept; gains other than k_d are
Table 1's. Parts 1-3 are what the arm's own default controller
(``avic.scenario.ARM_PID_P_AVIC``: k_d = 0.2, 20 mm/s, 30 Hz) was tuned to by hand; the
rule gives k_d = 0.19 for PID-P-AVIC at 10 000 N/m.
"""

from __future__ import annotations

import math
from typing import TypeVar

import numpy as np
from avic.controllers import ImpedanceConfig

ARM_MAX_RATE = 0.02  # [m/s] approach cap
ARM_PATH_ACCEL = 1.0  # [m/s²] peak acceleration of a mapped path's start (smooth time law)
ARM_PATH_JERK = 20.0  # [m/s³] its peak jerk: 0.23 s from rest to 15 cm/s
ARM_DERIVATIVE_CUTOFF = 30.0  # [Hz] low-pass on the measured-force derivative
SLOW_POLE_FRACTION = 0.2  # the slow contact pole is kept at >= this fraction of ω_s

C = TypeVar("C", bound=ImpedanceConfig)


def max_derivative_gain(cfg: ImpedanceConfig, k_e: float, bandwidth: float) -> float:
    """Largest k_d [s] whose slow contact pole −(k + k_e k_p)/(b + k_e k_d) is at least
    ``SLOW_POLE_FRACTION`` · ``bandwidth`` [rad/s] at stiffness ``k_e`` [N/m] (>= 0)."""
    target = SLOW_POLE_FRACTION * bandwidth
    return max(0.0, ((cfg.k + k_e * cfg.k_p) / target - cfg.b) / k_e)


def arm_controller(cfg: C, k_e: float, bandwidth: float) -> C:
    """The paper controller ``cfg`` mapped to the arm by the rule of the module docstring
    (the mass rule, part 4, is applied by the loop). A controller outside the impedance
    family (a plug-in kind) is returned as it is: the rule needs its gains."""
    if not hasattr(cfg, "max_rate") or not hasattr(cfg, "k_d"):
        return cfg
    return cfg.replace(
        max_rate=cfg.max_rate or ARM_MAX_RATE,
        derivative_cutoff=cfg.derivative_cutoff or ARM_DERIVATIVE_CUTOFF,
        k_d=min(cfg.k_d, max_derivative_gain(cfg, k_e, bandwidth)),
    )


def approach_time(scn, max_rate: float) -> float:  # scn: avic.envs.scenario.Scenario
    """Time [s] an approach capped at ``max_rate`` [m/s] needs from the start gap to f_d:
    (arm.gap + f_d(0) / k_e(0)) / max_rate, the gap and then the surface's deflection under
    f_d (rule part 5; inf without a cap)."""
    if not max_rate > 0.0:
        return math.inf
    f_d = max(0.0, float(np.asarray(scn.force(np.zeros(1)), dtype=float)[0]))
    k_e = float(scn.stiffness.values[0])
    return (scn.arm.gap + f_d / k_e) / max_rate


def apply_arm_rule(scn):  # scn: avic.envs.scenario.Scenario
    """Rule parts 1-3 and 5 on a 1-D scenario moved to the arm (its level and controller
    set): the controller mapped by :func:`arm_controller` and the path started where the
    capped approach makes contact (:func:`approach_time`). The suites (``avic compare
    --level arm``) and :func:`arm_scenario` both apply it."""
    k_e = float(max(scn.stiffness.values))
    ctl = arm_controller(scn.controller, k_e, scn.arm.servo_bandwidth)
    out = scn.replace(controller=ctl)
    t_a = approach_time(out, float(getattr(ctl, "max_rate", 0.0) or 0.0))
    path = out.path
    if math.isfinite(t_a) and path.kind != "hold" and path.wipe_start < t_a:
        path = path.replace(wipe_start=math.ceil(t_a * 1e3) / 1e3)
        if path.time_law == "constant":  # start from rest (issue 12: smooth paths)
            path = path.replace(time_law="smooth", accel=ARM_PATH_ACCEL, jerk=ARM_PATH_JERK)
        out = out.replace(path=path)
    return out


def arm_scenario(scn, *, rule: bool = True):  # scn: avic.envs.scenario.Scenario
    """A scenario on the arm: a 1-D scenario moved to the arm gets the arm's rule
    (:func:`apply_arm_rule`) unless ``rule`` is False (the raw gains and path); an arm
    scenario is returned as it is."""
    if scn.level == "arm":
        return scn
    out = scn.with_level("arm")
    return apply_arm_rule(out) if rule else out
