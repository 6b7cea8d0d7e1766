"""Fault injection on the arm: every fault ends with bounded true force or a clean stop,
and the run's files are still written (docs/robustness.md)."""

import json
import math

import numpy as np
import pytest
from avic.envs.arm.faults import FaultConfig, SensorFaults
from avic.geometry.profiles import ForceProfile, StiffnessSchedule
from avic.runner import run, write_run
from avic.scenario import arm_scenarios

BASE = arm_scenarios()


def _faulty(surface: str, fault: str):
    scn = BASE[f"arm-{surface}"].replace(duration=1.6)
    arm = scn.arm
    if fault == "dropout":
        arm = arm.replace(faults=FaultConfig(dropout=((0.9, 1.1),)))
    elif fault == "spikes":
        arm = arm.replace(faults=FaultConfig(spikes=(1.0, 1.2), spike_force=200.0))
    elif fault == "bias_jump":
        arm = arm.replace(faults=FaultConfig(bias_jump_time=1.0, bias_jump_force=5.0))
    elif fault == "nan":
        arm = arm.replace(faults=FaultConfig(nan=((1.0, 1.1),)))
    elif fault == "delay":
        arm = arm.replace(sensor=arm.sensor.replace(delay_samples=20))
    elif fault == "gap":
        arm = arm.replace(faults=FaultConfig(surface_shift=((1.0, 1.2, -0.005),)))
    elif fault == "lifted":
        arm = arm.replace(faults=FaultConfig(surface_shift=((1.0, 1.2, 0.002),)))
    elif fault == "stiffness_x3":
        scn = scn.replace(stiffness=StiffnessSchedule(values=(10000.0, 30000.0), times=(1.0,)))
    elif fault == "fd_jump":
        scn = scn.replace(force=ForceProfile(offset=(20.0, 400.0), times=(1.0,)))
    return scn.replace(arm=arm)


FAULTS = ("dropout", "spikes", "bias_jump", "nan", "delay", "gap", "lifted", "stiffness_x3",
          "fd_jump")  # fmt: skip


@pytest.mark.parametrize("surface", ["plane", "freeform"])
@pytest.mark.parametrize("fault", FAULTS)
def test_fault_ends_bounded_or_stops_cleanly(tmp_path, surface, fault):
    scn = _faulty(surface, fault)
    res = run(scn)
    tr = res.trace
    limit = scn.arm.force_limit
    assert np.all(np.isfinite(tr.e_hat))  # the controller never emits NaN or Inf
    assert np.all(np.isfinite(tr.controller["u"]))
    if tr.stop_reason:
        assert any(w in tr.stop_reason for w in ("limit", "diverged", "sensor blind"))
    else:
        assert tr.f_true.max() <= limit
    if fault == "fd_jump":
        assert tr.fd_raw.max() == scn.arm.fd_limit  # capped
    write_run(res, tmp_path, plots=False)
    rec = json.loads((tmp_path / "metrics.json").read_text())
    assert rec["status"] == res.status
    assert math.isfinite(rec["metrics_true"]["peak_force"])


def test_sensor_faults_pure():
    f = SensorFaults(FaultConfig(dropout=((1.0, 2.0),), nan=((3.0, 4.0),), spikes=(5.0,),
                                 bias_jump_time=6.0, bias_jump_force=2.0), period=0.01)  # fmt: skip
    w = np.arange(6.0)
    assert np.array_equal(f.apply(0.5, w), w)
    assert np.array_equal(f.apply(1.5, w + 1), w)  # held during the dropout
    assert np.isnan(f.apply(3.5, w)).all()
    assert f.apply(5.0, w)[2] == 2.0 + 200.0
    assert f.apply(5.02, w)[2] == 2.0  # one reading only
    assert f.apply(7.0, w)[2] == 4.0
