"""Coulomb friction between tool and surface, and the height fields' tangent-plane contact,
on the arm's own loop (short runs): the dragged tool stays in contact, the drag is μ F_n,
the force carries no single-step artefacts, and the trace records the contact force vector.

Expected values come from Coulomb's law (|F_t| = μ F_n while sliding), from a brute-force
minimum distance over the analytic surface (the proxy), and from the thresholds of issue 12.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from avic.envs.arm.run import build_scene, simulate_arm
from avic.scenario import arm_scenarios


def _run(surface: str, speed: float, mu: float, duration: float = 1.5, **path):
    scn = arm_scenarios()[f"arm-{surface}"]
    scn = scn.replace(
        duration=duration,
        surface=scn.surface.replace(friction=mu),
        path=scn.path.replace(speed=speed, length=0.3, start=(-0.15, 0.0), **path),
    )
    return scn, simulate_arm(scn)


def _window(tr, after: float = 0.3):
    i0 = int(np.argmax(tr.contact))
    assert tr.contact[i0], "no contact"
    return i0, tr.t > tr.t[i0] + after


def _drag(tr, sel):
    n = tr.n_est[sel]
    fc = tr.f_contact[sel]
    fn = -(fc * n).sum(axis=1)
    ft = fc + fn[:, None] * n
    return np.linalg.norm(ft, axis=1), fn


@pytest.mark.parametrize("speed", [0.02, 0.1])
def test_plane_drag_is_coulomb_and_contact_holds(speed: float) -> None:
    mu = 0.3
    _, tr = _run("plane", speed, mu)
    assert tr.f_contact is not None
    i0, win = _window(tr)
    assert np.mean(~tr.contact[i0:]) < 1e-3  # contact lost in < 0.1 % of steps
    ft, fn = _drag(tr, win)
    assert np.mean(ft) / np.mean(fn) == pytest.approx(mu, rel=0.1)
    # the drag opposes the motion (+x): the tool pushes the surface along +x
    assert np.mean(tr.f_contact[win, 0]) > 0.5 * mu * np.mean(fn)
    # the F/T sensor sees the drag too (it acts on the tool body)
    assert np.mean(tr.f_sensor[win, 0]) == pytest.approx(np.mean(tr.f_contact[win, 0]), rel=0.15)


def test_frictionless_surface_has_no_drag_and_condim_1() -> None:
    scn, tr = _run("plane", 0.1, 0.0, duration=1.2)
    _, win = _window(tr)
    ft, fn = _drag(tr, win)
    assert np.max(ft) < 1e-6 * np.max(fn) + 1e-9
    sc = build_scene(scn)
    assert int(sc.model.geom_condim[sc.surface_geoms[0]]) == 1
    sc2 = build_scene(scn.replace(surface=scn.surface.replace(friction=0.4)))
    g = sc2.surface_geoms[0]
    assert int(sc2.model.geom_condim[g]) == 3
    assert sc2.model.geom_friction[g, 0] == pytest.approx(0.4)
    assert sc2.model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC


def test_tracking_error_with_friction_and_sensor_noise() -> None:
    """arm-plane's settings (20 N, 0.2 N sensor noise) with μ = 0.3: mean |true error| over the
    last second <= 0.2 N."""
    scn = arm_scenarios()["arm-plane"]
    assert scn.arm.sensor.noise_force_std == pytest.approx(0.2)
    tr = simulate_arm(scn.replace(duration=2.5, surface=scn.surface.replace(friction=0.3)))
    last = tr.t > tr.t[-1] - 1.0
    assert np.mean(np.abs(tr.f_true[last] - tr.fd_raw[last])) <= 0.2


@pytest.mark.parametrize("surface", ["sinusoid", "freeform"])
def test_height_field_force_has_no_single_step_artefacts(surface: str) -> None:
    _, tr = _run(surface, 0.1, 0.3, duration=1.6)
    i0, win = _window(tr)
    f = tr.f_true
    med = np.array([np.median(f[max(0, i - 10) : i + 11]) for i in range(len(f))])  # 21 ms
    assert np.max(np.abs(f - med)[win]) <= 2.0
    assert np.mean(~tr.contact[i0:]) < 1e-3


def test_proxy_plane_is_tangent_to_the_analytic_surface() -> None:
    """The proxy's top face passes through the closest surface point to the sphere centre
    with the surface normal there: its distance to the centre equals the minimum over a
    dense sample of the analytic surface (brute force, independent of the iteration)."""
    scn = arm_scenarios()["arm-sinusoid"]
    sc = build_scene(scn)
    m, d = sc.model, sc.data
    p = sc.proxy
    assert p is not None
    geo = sc.surface
    R = float(m.geom_size[sc.tool_geom][0])
    for x in (0.41, 0.45, 0.48):
        d.qpos[:] = m.qpos0  # place the tool by moving the surface body under it instead
        mujoco.mj_forward(m, d)
        c = d.geom_xpos[sc.tool_geom].copy()
        shift = np.array([c[0] - x, 0.0, c[2] - float(geo.height(x, c[1])) - R - 0.003])
        body = p.parent_id
        m.body_pos[body] += shift
        mujoco.mj_forward(m, d)
        p.reset()
        p.update(m, d)
        mujoco.mj_forward(m, d)
        g = m.body_geomadr[p.body_id]
        n = d.geom_xmat[g].reshape(3, 3)[:, 2]
        top = d.geom_xpos[g] + p.half_thickness * n
        plane_dist = float((c - top) @ n)
        # brute force over the surface (moved with the body) along the line through c
        u = np.linspace(c[0] - 0.02, c[0] + 0.02, 40001) - shift[0]
        z = geo.height(u, np.full_like(u, c[1])) + shift[2]
        dmin = float(np.min(np.hypot(u + shift[0] - c[0], z - c[2])))
        assert plane_dist == pytest.approx(dmin, abs=2e-8)
        m.body_pos[body] -= shift
