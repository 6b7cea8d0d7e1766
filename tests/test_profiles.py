"""The time profiles (avic.geometry.profiles): the desired force f_d(t), the stiffness
k_e(t) and the 1-D surface x_e(t), against the paper's equations evaluated by hand, and
their refusals (each names its field)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from avic.core.errors import ConfigError
from avic.geometry.profiles import (
    PROFILE_KINDS,
    ComplexProfile,
    ForceProfile,
    PlaneProfile,
    SinusoidProfile,
    SlopeProfile,
    StiffnessSchedule,
)


def test_force_steps_of_eq_35_switch_at_their_times() -> None:
    """Eq. 35: 20 N, 35 N from 0.8 s, 45 N from 1.6 s (a segment covers [t_i-1, t_i))."""
    fd = ForceProfile(offset=(20.0, 35.0, 45.0), times=(0.8, 1.6))
    t = np.array([0.0, 0.7999, 0.8, 1.2, 1.5999, 1.6, 2.0])
    np.testing.assert_array_equal(fd(t), [20, 20, 35, 35, 35, 45, 45])
    assert fd(t).dtype == np.float64
    assert fd.breakpoints == (0.8, 1.6)


def test_force_sinusoids_per_segment_use_absolute_time() -> None:
    """Table 1's sinusoid 20 + 5 sin(2 t); per segment each its own, in absolute time; an
    empty omega is 0 rad/s (a constant offset + 0)."""
    fd = ForceProfile(offset=(20.0,), amplitude=(5.0,), omega=(2.0,))
    for t in (0.0, 0.3, 1.7):
        assert fd(np.array([t]))[0] == pytest.approx(20.0 + 5.0 * math.sin(2.0 * t), abs=1e-12)
    two = ForceProfile(offset=(20.0, 30.0), amplitude=(5.0, 2.0), omega=(2.0, 10.0), times=(1.0,))
    got = two(np.array([0.5, 1.5]))
    np.testing.assert_allclose(got, [20 + 5 * math.sin(1.0), 30 + 2 * math.sin(15.0)], atol=1e-12)
    flat = ForceProfile(offset=(20.0, 30.0), amplitude=(5.0, 2.0), times=(1.0,))
    np.testing.assert_array_equal(flat(np.array([0.5, 1.5])), [20.0, 30.0])
    # an integer time array is times in seconds all the same
    np.testing.assert_array_equal(ForceProfile(offset=(7.0,))(np.array([0, 1])), [7.0, 7.0])


@pytest.mark.parametrize(
    ("kwargs", "field", "words"),
    [
        ({"offset": ()}, "offset", "needs at least one value"),
        ({"offset": (20.0, 30.0), "times": (1.0,), "amplitude": (5.0,)}, "amplitude",
         "needs 0 or 2 values (one per segment), got 1"),
        ({"offset": (20.0, 30.0), "times": (1.0,), "amplitude": (1.0, 1.0), "omega": (1.0,)},
         "omega", "needs 0 or 2 values (one per segment), got 1"),
        ({"offset": (20.0, 30.0)}, "times", "needs 1 switching time(s) for 2 segments, got 0"),
        ({"offset": (20.0,), "times": (1.0,)}, "times",
         "needs 0 switching time(s) for 1 segments, got 1"),
        ({"offset": (1.0, 2.0, 3.0), "times": (1.0, 1.0)}, "times",
         "must be positive and strictly increasing, got (1.0, 1.0)"),
        ({"offset": (1.0, 2.0, 3.0), "times": (1.5, 1.0)}, "times",
         "must be positive and strictly increasing, got (1.5, 1.0)"),
        ({"offset": (1.0, 2.0), "times": (0.0,)}, "times",
         "must be positive and strictly increasing, got (0.0,)"),
        ({"offset": (20.0,), "amplitude": (20.5,), "omega": (1.0,)}, "amplitude",
         "offset - amplitude must stay >= 0 (a pulling force)"),
    ],
)  # fmt: skip
def test_force_profile_refusals_name_the_field(kwargs: dict, field: str, words: str) -> None:
    with pytest.raises(ConfigError) as e:
        ForceProfile(**kwargs)
    assert e.value.field == field
    assert str(e.value) == f"{field}: {words}"


def test_force_profile_boundaries_are_allowed() -> None:
    """offset = amplitude (touching 0 N) is a pushing force; one switching time for two."""
    fd = ForceProfile(offset=(20.0,), amplitude=(20.0,), omega=(1.0,))
    assert fd(np.array([-math.pi / 2]))[0] == pytest.approx(0.0, abs=1e-12)
    assert ForceProfile(offset=(1.0, 2.0), times=(1e-9,)).breakpoints == (1e-9,)
    # no amplitude: any offset >= 0 is a force, 0.5 N and 0 N included
    assert ForceProfile(offset=(0.5, 0.0), times=(1.0,))(np.array([0.0, 2.0])).tolist() == [0.5, 0]


def test_stiffness_schedule_of_eq_34() -> None:
    """Eq. 34: 10 000, 14 000 from 0.7 s, 18 000 N/m from 1.2 s."""
    ke = StiffnessSchedule(values=(1e4, 1.4e4, 1.8e4), times=(0.7, 1.2))
    t = np.array([0, 0.6999, 0.7, 1.0, 1.2, 3.0])  # (ints and floats mixed: seconds)
    np.testing.assert_array_equal(ke(t), [1e4, 1e4, 1.4e4, 1.4e4, 1.8e4, 1.8e4])
    assert ke.breakpoints == (0.7, 1.2)
    assert StiffnessSchedule(values=(5000.0,))(np.array([0.0, 9.0])).tolist() == [5e3, 5e3]
    with pytest.raises(ConfigError) as e:
        StiffnessSchedule(values=())
    assert e.value.field == "values"
    assert str(e.value).endswith("needs at least one value")
    with pytest.raises(ConfigError) as e:
        StiffnessSchedule(values=(1e4, 2e4))
    assert e.value.field == "times"
    assert "needs 1 switching time(s) for 2 values, got 0" in str(e.value)


def test_1d_surface_profiles_by_hand() -> None:
    t = np.array([0, 1])  # integer seconds: the profiles are float all the same
    assert PlaneProfile(gap=0.02)(t).tolist() == [0.02, 0.02]
    assert PlaneProfile(gap=0.02)(t).dtype == np.float64
    np.testing.assert_allclose(SlopeProfile(gap=0.01, rate=0.004)(t), [0.01, 0.014], atol=1e-15)
    s = SinusoidProfile(gap=0.01, amplitude=0.002, frequency=2.0)
    tt = np.array([0.0, 0.125, 0.2])  # sin(2π 2 t): 0, 1 at t = 1/8, sin(0.8π)
    np.testing.assert_allclose(s(tt), [0.01, 0.012, 0.01 + 0.002 * math.sin(0.8 * math.pi)],
                               atol=1e-15)  # fmt: skip
    c = ComplexProfile(gap=0.01, rate=0.003, a1=0.002, f1=0.5, a2=0.0005, f2=3.0)
    for x in (0.0, 0.25, 1.3):
        want = (0.01 + 0.003 * x + 0.002 * math.sin(2 * math.pi * 0.5 * x)
                + 0.0005 * math.sin(2 * math.pi * 3.0 * x))  # fmt: skip
        assert c(np.array([x]))[0] == pytest.approx(want, abs=1e-15)
    assert c(np.array([1, 2])).dtype == np.float64
    assert set(PROFILE_KINDS) == {"plane", "slope", "sinusoid", "complex"}
    assert all(k == PROFILE_KINDS[k].KIND for k in PROFILE_KINDS)
