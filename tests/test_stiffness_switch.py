"""A stiffness switch of Eq. 34 on the arm is a clean step of the force: no contact drop
after it and no ringing (docs/surfaces-and-sensor.md, "Stiffness switches")."""

from __future__ import annotations

import numpy as np
import pytest
from avic.envs.arm.defaults import arm_scenario
from avic.envs.arm.run import simulate_arm
from avic.envs.scenario import StiffnessSchedule
from avic.geometry.surfaces import PlaneSurface
from avic.health import assess, segment_median
from avic.scenario import resolve


def _after_switch(tr, t_s: float) -> tuple[bool, float]:
    """(in contact on every sample of the 30 ms after the switch at t_s, largest departure
    of the true force from its 20 ms median within its segment there [N])."""
    w = (tr.t > t_s) & (tr.t < t_s + 0.03)
    f = np.asarray(tr.f_true)
    dev = np.abs(f - segment_median(f, tr.t, tr.breakpoints, 21))
    return bool(tr.contact[w].all()), float(dev[w].max())


@pytest.mark.parametrize("mu", [0.0, 0.3])
def test_plane_stiffness_switch_keeps_contact(mu: float) -> None:
    """arm-stiffness-change's first switch (10 000 -> 14 000 N/m at 1.5 s, 5 cm/s). The
    frictionless box with a hard contact lost contact for one step 5 ms after it and hit
    back at 30 N (departure 25 N)."""
    scn = resolve("arm-stiffness-change")
    scn = scn.replace(duration=1.6, surface=scn.surface.replace(friction=mu),
                      stiffness=StiffnessSchedule(values=(1e4, 1.4e4), times=(1.5,)))  # fmt: skip
    tr = simulate_arm(scn)
    touching, dev = _after_switch(tr, 1.5)
    assert touching
    assert dev <= 2.0
    # the force did step: +40 % at the deflection of the moment, within a few steps
    f = np.asarray(tr.f_true)
    i = int(np.searchsorted(tr.t, 1.5))
    assert f[i + 1 : i + 6].max() == pytest.approx(1.4 * f[i], rel=0.1)


@pytest.mark.parametrize("surface", ["plane", "complex"])
def test_paper_stiffness_switch_while_sliding_fast_does_not_ring(surface: str) -> None:
    """Table 6 on the arm (15 cm/s, friction 0.3), up to just after its first switch
    (0.7 s): the force steps and then follows the controller; at the former contact time
    constant (3 ms) it rang with a period of 3 steps (departures of 5-6 N)."""
    scn = arm_scenario(resolve("stiffness-change-constant"))
    if surface == "plane":
        scn = scn.replace(surface=PlaneSurface())
    scn = scn.replace(duration=0.8)
    tr = simulate_arm(scn)
    touching, dev = _after_switch(tr, 0.7)
    assert touching
    assert dev <= 2.0
    assert "spikes" not in assess(tr, "arm").suspect_checks
