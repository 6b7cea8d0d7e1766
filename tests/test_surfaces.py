"""Surface geometry (closed forms, normals by finite differences), the height-field build
checked by ray casting, the resolution rule, and a 1 s pressing run for every kind."""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pytest
from avic.core.config import Config, from_dict, param, to_dict
from avic.core.errors import ConfigError, SurfaceError
from avic.envs.arm.contact import contact_reading
from avic.envs.arm.mount import MountConfig
from avic.envs.arm.surface_mount import add_to_spec
from avic.geometry.surfaces import (
    MAX_CONTACTS_PER_PAIR,
    ComplexSurface,
    FreeformSurface,
    HFieldRule,
    PlaneSurface,
    SinusoidSurface,
    SlopeSurface,
    Surface,
    SurfaceConfig,
    SurfaceKind,
    check_hfield_resolution,
    hfield_samples,
    make_surface,
    suggest_resolution,
)

R_TOOL = 0.02
CENTER = (0.45, -0.05)

ALL_KINDS: dict[str, SurfaceConfig] = {
    "plane": PlaneSurface(z0=0.2),
    "slope": SlopeSurface(z0=0.2, angle=12.0, direction=35.0),
    "sinusoid": SinusoidSurface(z0=0.2, amplitude=0.006, wavelength=0.12, direction=-20.0),
    "complex": ComplexSurface(z0=0.2, direction=10.0),
    "freeform": FreeformSurface(z0=0.2, rms_height=0.003, correlation_length=0.06, seed=3),
}
HFIELD_KINDS = ["sinusoid", "complex", "freeform"]  # written here, checked below


def _points(surface: Surface, n: int = 64, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Random world points over the patch, away from its edges."""
    rng = np.random.default_rng(seed)
    lu, lv = surface.config.size
    u = rng.uniform(-0.45 * lu, 0.45 * lu, n)
    v = rng.uniform(-0.45 * lv, 0.45 * lv, n)
    c, s = math.cos(surface.yaw), math.sin(surface.yaw)
    return surface.center_xy[0] + c * u - s * v, surface.center_xy[1] + s * u + c * v


# ----------------------------------------------------------------------------------------
# configs


@dataclasses.dataclass(frozen=True, kw_only=True)
class _Scenario(Config):
    surface: SurfaceKind = param(default_factory=PlaneSurface, doc="the surface")


def test_height_field_kinds_are_the_curved_ones() -> None:
    assert [k for k, c in ALL_KINDS.items() if c.HFIELD] == HFIELD_KINDS


@pytest.mark.parametrize("name", list(ALL_KINDS))
def test_tagged_union_round_trip(name: str) -> None:
    cfg = ALL_KINDS[name]
    data = {"surface": to_dict(cfg)}
    assert data["surface"]["kind"] == name
    assert from_dict(_Scenario, data).surface == cfg


def test_toml_style_slope_loads_and_bad_values_name_the_field() -> None:
    sc = from_dict(_Scenario, {"surface": {"kind": "slope", "angle": 5, "direction": 90}})
    assert isinstance(sc.surface, SlopeSurface)
    assert sc.surface.angle == 5.0
    with pytest.raises(ConfigError) as e:
        from_dict(_Scenario, {"surface": {"kind": "sinusoid", "amplitude": -0.01}})
    assert e.value.field == "surface.amplitude"
    with pytest.raises(ConfigError) as e:
        from_dict(_Scenario, {"surface": {"kind": "freeform", "resolution": [1, 5]}})
    assert e.value.field == "surface.resolution"
    with pytest.raises(ConfigError):
        from_dict(_Scenario, {"surface": {"kind": "wobbly"}})


# ----------------------------------------------------------------------------------------
# analytic geometry


def test_plane_and_slope_closed_forms() -> None:
    p = Surface(PlaneSurface(z0=0.3), CENTER)
    x, y = _points(p)
    np.testing.assert_allclose(p.height(x, y), 0.3)
    np.testing.assert_allclose(p.normal(x, y), np.tile([0.0, 0.0, 1.0], (len(x), 1)))

    th, psi = math.radians(12.0), math.radians(35.0)
    s = Surface(SlopeSurface(z0=0.3, angle=12.0, direction=35.0), CENTER)
    x, y = _points(s)
    along = (x - CENTER[0]) * math.cos(psi) + (y - CENTER[1]) * math.sin(psi)
    np.testing.assert_allclose(s.height(x, y), 0.3 + math.tan(th) * along, atol=1e-15)
    n = np.array([-math.sin(th) * math.cos(psi), -math.sin(th) * math.sin(psi), math.cos(th)])
    np.testing.assert_allclose(s.normal(x, y), np.tile(n, (len(x), 1)), atol=1e-15)
    np.testing.assert_allclose(s.mount_axis_world, n, atol=1e-15)


def test_sinusoid_and_complex_closed_forms() -> None:
    cfg = SinusoidSurface(z0=0.1, amplitude=0.004, wavelength=0.08, phase=30.0, direction=90.0)
    s = Surface(cfg, CENTER)
    x, y = _points(s)
    u = y - CENTER[1]  # direction 90°: u along +y
    np.testing.assert_allclose(
        s.height(x, y), 0.1 + 0.004 * np.sin(2 * np.pi * u / 0.08 + np.radians(30)), atol=1e-15
    )
    c = ComplexSurface(z0=0.0, angle=5.0, amplitude1=0.003, wavelength1=0.2, amplitude2=0.001)
    s = Surface(c, (0.0, 0.0))
    u = np.linspace(-0.3, 0.3, 11)
    expect = (
        math.tan(math.radians(5.0)) * u
        + 0.003 * np.sin(2 * np.pi * u / 0.2)
        + 0.001 * np.sin(2 * np.pi * u / 0.05)
    )
    np.testing.assert_allclose(s.height(u, 0.0 * u), expect, atol=1e-15)


@pytest.mark.parametrize("name", list(ALL_KINDS))
def test_normal_is_normalised_gradient_by_finite_differences(name: str) -> None:
    s = Surface(ALL_KINDS[name], CENTER)
    x, y = _points(s, 40)
    h = 1e-6
    gx = (s.height(x + h, y) - s.height(x - h, y)) / (2 * h)
    gy = (s.height(x, y + h) - s.height(x, y - h)) / (2 * h)
    expect = np.stack((-gx, -gy, np.ones_like(gx)), axis=-1)
    expect /= np.linalg.norm(expect, axis=-1, keepdims=True)
    n = s.normal(x, y)
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0, atol=1e-14)
    assert np.all(n[:, 2] > 0)
    np.testing.assert_allclose(n, expect, atol=1e-7)
    # vectorised over any shape
    assert s.normal(x.reshape(5, 8), y.reshape(5, 8)).shape == (5, 8, 3)
    assert s.height(float(x[0]), float(y[0])).shape == ()


@pytest.mark.parametrize("name", HFIELD_KINDS)
def test_hessian_and_curvature_bounds(name: str) -> None:
    s = Surface(ALL_KINDS[name], CENTER)
    lu, lv = s.config.size
    U, V = np.meshgrid(np.linspace(-lu / 2, lu / 2, 61), np.linspace(-lv / 2, lv / 2, 41))
    h = 1e-5
    _, fu_p, _ = s.local_height(U + h, V)
    _, fu_m, _ = s.local_height(U - h, V)
    _, fu_vp, fv_vp = s.local_height(U, V + h)
    _, fu_vm, fv_vm = s.local_height(U, V - h)
    huu, huv, hvv = s.local_hessian(U, V)
    scale = max(1.0, float(np.abs(huu).max()))
    np.testing.assert_allclose(huu, (fu_p - fu_m) / (2 * h), atol=1e-5 * scale)
    np.testing.assert_allclose(huv, (fu_vp - fu_vm) / (2 * h), atol=1e-5 * scale)
    np.testing.assert_allclose(hvv, (fv_vp - fv_vm) / (2 * h), atol=1e-5 * scale)
    m_bound, kappa = s.curvature_bounds()
    eig = np.linalg.eigvalsh(np.stack([np.stack([huu, huv], -1), np.stack([huv, hvv], -1)], -1))
    assert np.abs(eig).max() <= m_bound * (1 + 1e-9)
    assert eig.max() <= kappa * (1 + 1e-9)


def test_freeform_grid_sums_equal_the_direct_sum() -> None:
    """The separable grid evaluation (two matrix products) against the sum of cosines
    written out point by point (tolerance: rounding of two summation orders)."""
    from avic.geometry.surfaces.freeform import grid_sums

    rng = np.random.default_rng(1)
    n = 300
    kx, ky, ph = rng.normal(0, 40, n), rng.normal(0, 40, n), rng.uniform(0, 2 * np.pi, n)
    w = rng.normal(size=(2, n))
    u, v = np.linspace(-0.4, 0.3, 23), np.linspace(-0.2, 0.25, 17)
    c, s_ = grid_sums(u, v, kx, ky, ph, w, w[::-1])
    arg = u[None, :, None] * kx + v[:, None, None] * ky + ph  # (nv, nu, n)
    for i in range(2):
        np.testing.assert_allclose(c[i], np.cos(arg) @ w[i], atol=1e-12 * np.abs(w[i]).sum())
        np.testing.assert_allclose(s_[i], np.sin(arg) @ w[1 - i], atol=1e-12 * np.abs(w).sum())
    surf = make_surface(FreeformSurface(n_modes=200, seed=4))
    U, V = np.meshgrid(u, v)
    np.testing.assert_allclose(surf.local_height_grid(u, v), surf.local_height(U, V)[0],
                               atol=1e-15)  # fmt: skip


@pytest.mark.parametrize(("n_modes", "ell"), [(64, 0.08), (4096, 0.08), (512, 0.03)])
def test_freeform_curvature_bounds_hold_between_grid_points(n_modes: int, ell: float) -> None:
    """The bounds are rigorous (grid extremes plus a Taylor remainder): never below the
    Hessian's eigenvalues on a grid 5× finer than the bound's own, offset from it, and not
    loose by more than a third (the fine grid by the grid sums, checked against the direct
    sum above)."""
    from avic.geometry.surfaces.freeform import curvature_grid, grid_sums

    cfg = FreeformSurface(n_modes=n_modes, correlation_length=ell, size=(0.3, 0.2), seed=2)
    s = make_surface(cfg)
    nu, nv = curvature_grid(cfg)
    m = s.modes
    w = -np.stack([m.amplitude * m.kx**2, m.amplitude * m.kx * m.ky, m.amplitude * m.ky**2])
    u, v = np.linspace(-0.15, 0.15, 5 * nu + 1), np.linspace(-0.1, 0.1, 5 * nv + 1)
    huu, huv, hvv = grid_sums(u, v, m.kx, m.ky, m.phase, w)[0]
    eig = np.linalg.eigvalsh(np.stack([np.stack([huu, huv], -1), np.stack([huv, hvv], -1)], -1))
    m_bound, kappa = s.curvature_bounds()
    assert np.abs(eig).max() <= m_bound
    assert eig.max() <= kappa
    assert m_bound < 1.35 * np.abs(eig).max()


def test_freeform_is_seeded_zero_mean_with_requested_rms() -> None:
    cfg = FreeformSurface(rms_height=0.003, correlation_length=0.05, seed=7)
    a, b = make_surface(cfg), make_surface(cfg)
    other = make_surface(cfg.replace(seed=8))
    x, y = np.meshgrid(np.linspace(-0.3, 0.3, 129), np.linspace(-0.2, 0.2, 129))
    za = a.height(x, y)
    assert np.array_equal(za, b.height(x, y))
    assert not np.allclose(za, other.height(x, y))
    assert abs(za.mean()) < 1e-12
    assert np.sqrt(np.mean(za**2)) == pytest.approx(0.003, rel=1e-9)


def test_complex_matches_the_time_profile() -> None:
    rate, a1, f1, a2, f2, speed, gap = 0.003, 0.002, 0.5, 0.0005, 3.0, 0.05, 0.01
    u0, z_start = -0.2, 0.15
    c = ComplexSurface.from_time_profile(
        rate=rate, a1=a1, f1=f1, a2=a2, f2=f2, speed=speed, u_start=u0, z_start=z_start,
        direction=0.0,
    )  # fmt: skip
    s = Surface(c, (0.0, 0.0))
    t = np.linspace(0.0, 6.0, 200)
    x_e = gap + rate * t + a1 * np.sin(2 * np.pi * f1 * t) + a2 * np.sin(2 * np.pi * f2 * t)
    z = s.height(u0 + speed * t, 0.0 * t)
    np.testing.assert_allclose(z, z_start - (x_e - gap), atol=1e-12)
    with pytest.raises(ConfigError) as e:
        ComplexSurface.from_time_profile(rate=0, a1=0, f1=1, a2=0, f2=1, speed=0.0)
    assert e.value.field == "speed"


# ----------------------------------------------------------------------------------------
# height-field rule


def test_too_fine_for_the_contact_cap_names_field_limit_and_suggestion() -> None:
    cfg = SinusoidSurface(amplitude=0.005, wavelength=0.1, resolution=(401, 601))
    with pytest.raises(SurfaceError) as e:
        check_hfield_resolution(cfg, tool_radius=R_TOOL)
    msg = str(e.value)
    assert e.value.field == "resolution"
    assert f"mjMAXCONPAIR = {MAX_CONTACTS_PER_PAIR}" in msg
    assert "try resolution = [" in msg
    # and the suggestion is accepted
    plan = check_hfield_resolution(
        cfg, suggest_resolution(cfg, tool_radius=R_TOOL), tool_radius=R_TOOL
    )
    assert plan.contacts_bound <= MAX_CONTACTS_PER_PAIR


def test_too_coarse_for_the_shape_is_refused() -> None:
    cfg = SinusoidSurface(amplitude=0.005, wavelength=0.1, resolution=(21, 31))
    with pytest.raises(SurfaceError) as e:
        check_hfield_resolution(cfg, tool_radius=R_TOOL)
    assert e.value.field == "resolution"
    assert "max_interp_error" in str(e.value)
    # a looser tolerance accepts it
    check_hfield_resolution(cfg, tool_radius=R_TOOL, rule=HFieldRule(max_interp_error=2e-3))


def test_valleys_sharper_than_the_tool_are_refused() -> None:
    cfg = SinusoidSurface(amplitude=0.02, wavelength=0.05)  # curvature 316 1/m > 1/R = 50
    with pytest.raises(SurfaceError) as e:
        check_hfield_resolution(cfg, tool_radius=R_TOOL)
    assert e.value.field == "amplitude"


def test_no_fitting_resolution_is_a_surface_error() -> None:
    cfg = SinusoidSurface(amplitude=0.0025, wavelength=0.05)  # fits the tool, but needs
    with pytest.raises(SurfaceError, match="no height-field resolution fits"):  # tiny cells
        suggest_resolution(cfg, tool_radius=R_TOOL)


def test_plane_is_not_a_height_field() -> None:
    with pytest.raises(SurfaceError):
        check_hfield_resolution(PlaneSurface(), tool_radius=R_TOOL)


@pytest.mark.parametrize("name", HFIELD_KINDS)
def test_hfield_matches_analytic_height_by_ray_casting(name: str) -> None:
    cfg = ALL_KINDS[name]
    spec = mujoco.MjSpec()
    spec.option.timestep = 0.001
    sm = add_to_spec(spec, cfg, center_xy=CENTER, k_e=1e4, tool_radius=R_TOOL)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    plan = sm.hfield
    assert plan is not None
    hid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_HFIELD, sm.hfield_name)
    assert (model.hfield_nrow[hid], model.hfield_ncol[hid]) == (plan.nrow, plan.ncol)
    s = sm.surface
    x, y = _points(s, 300, seed=1)
    # float32 storage of the normalised data
    tol = plan.interp_error + 2e-7 * model.hfield_size[hid, 2] + 1e-9
    geomid = np.zeros(1, np.int32)
    err = np.empty(len(x))
    for i, (xi, yi) in enumerate(zip(x, y, strict=True)):
        d = mujoco.mj_ray(
            model, data, np.array([xi, yi, 2.0]), np.array([0.0, 0.0, -1.0]), None, 1, -1, geomid
        )
        assert geomid[0] == model.geom("surface_geom").id  # the drawn height field
        err[i] = 2.0 - d - s.height(xi, yi)
    assert np.abs(err).max() <= tol
    # and at the samples themselves the field is exact (up to float32)
    u, v, f = hfield_samples(s, plan.nrow, plan.ncol)
    c, sn = math.cos(s.yaw), math.sin(s.yaw)
    r, k = plan.nrow // 3, plan.ncol // 3
    xs = CENTER[0] + c * u[k] - sn * v[r]
    ys = CENTER[1] + sn * u[k] + c * v[r]
    d = mujoco.mj_ray(
        model, data, np.array([xs, ys, 2.0]), np.array([0, 0, -1.0]), None, 1, -1, geomid
    )
    assert 2.0 - d == pytest.approx(cfg.z0 + f[r, k], abs=2e-7 * model.hfield_size[hid, 2] + 1e-12)


@pytest.mark.parametrize("name", ["slope", "complex"])
def test_displaced_height_follows_the_mount(name: str) -> None:
    spec = mujoco.MjSpec()
    spec.option.timestep = 0.001
    sm = add_to_spec(spec, ALL_KINDS[name], center_xy=CENTER, k_e=1e4, tool_radius=R_TOOL)
    model = spec.compile()
    data = mujoco.MjData(model)
    h = sm.bind(model)
    data.qpos[h.qpos_adr] = -0.01  # pushed 1 cm in along the mount axis
    mujoco.mj_forward(model, data)
    x, y = _points(sm.surface, 20, seed=4)
    tol = sm.hfield.interp_error + 1e-7 if sm.hfield else 1e-12
    geomid = np.zeros(1, np.int32)
    for xi, yi in zip(x, y, strict=True):
        d = mujoco.mj_ray(
            model, data, np.array([xi, yi, 2.0]), np.array([0.0, 0.0, -1.0]), None, 1, -1, geomid
        )
        assert 2.0 - d == pytest.approx(sm.surface.displaced_height(xi, yi, -0.01), abs=tol)


# ----------------------------------------------------------------------------------------
# every kind in a tiny scene: a sphere pressed and dragged for 1 s


def _drag_scene(cfg: SurfaceConfig, k_e: float = 14000.0, mount: MountConfig | None = None):
    spec = mujoco.MjSpec()
    spec.option.timestep = 0.001
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    sm = add_to_spec(spec, cfg, center_xy=CENTER, k_e=k_e, tool_radius=R_TOOL, mount=mount)
    s = sm.surface
    x0, y0 = CENTER[0] - 0.1 * math.cos(s.yaw), CENTER[1] - 0.1 * math.sin(s.yaw)
    z0 = float(s.height(x0, y0)) + R_TOOL + 0.002
    tool = spec.worldbody.add_body(
        name="tool", pos=[x0, y0, z0], mass=1.5, inertia=[1e-3] * 3, explicitinertial=True
    )
    for axis, name in (([1, 0, 0], "tx"), ([0, 1, 0], "ty"), ([0, 0, 1], "tz")):
        j = tool.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_SLIDE, axis=axis)
        j.damping = [80.0, 0, 0]
        a = spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        a.gainprm[0] = 1.0
    tool.add_geom(name="tool_geom", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[R_TOOL, 0, 0])
    model = spec.compile()
    return model, mujoco.MjData(model), sm, (x0, y0)


@pytest.mark.parametrize(
    ("name", "contact"),
    [(k, "proxy") for k in ALL_KINDS] + [(k, "hfield") for k in HFIELD_KINDS],
)
def test_every_kind_simulates_one_second_without_warnings(name: str, contact: str) -> None:
    """Press with 20 N and drag at 0.1 m/s along the surface direction for 1 s, frictionless
    (the closed forms below have no friction).

    Boxes give a constant force. On a height field itself (``hfield_contact = "hfield"``)
    the tool, whose path turns at every facet edge, leaves the hard contact for single 1 ms
    steps when it rolls over a grid vertex (a faceting artifact, < 1 % of steps); the
    tangent-plane proxy (the default) has no such step. The force also varies with the
    tool's own damping along the waves."""
    cfg = ALL_KINDS[name].replace(friction=0.0)
    model, data, sm, _ = _drag_scene(cfg, mount=MountConfig(hfield_contact=contact))
    h = sm.bind(model)
    tool = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "tool_geom")
    proxy = sm.bind_proxy(model, tool)
    yaw = sm.surface.yaw
    forces, ncon_max = [], 0
    for i in range(1000):
        t = i * model.opt.timestep
        s = min(1.0, t / 0.2) * 0.1 * t  # ease in, then 0.1 m/s along the direction
        dx, dy = s * math.cos(yaw), s * math.sin(yaw)  # slide joints: offsets from (x0, y0)
        data.ctrl[0] = 3000.0 * (dx - data.qpos[1]) - 100.0 * data.qvel[1]
        data.ctrl[1] = 3000.0 * (dy - data.qpos[2]) - 100.0 * data.qvel[2]
        data.ctrl[2] = -20.0 + 1.5 * 9.81  # press with 20 N, tool weight compensated
        if proxy is None:
            mujoco.mj_step(model, data)
        else:
            proxy.step(model, data)
        r = contact_reading(model, data, tool, h.geom_ids)
        ncon_max = max(ncon_max, r.n_contacts)
        if t > 0.3:
            forces.append(r.normal_force)
    assert all(w.number == 0 for w in data.warning), [w.number for w in data.warning]
    assert np.all(np.isfinite(data.qpos))
    assert np.all(np.isfinite(data.qvel))
    assert ncon_max < MAX_CONTACTS_PER_PAIR
    f = np.asarray(forces)
    lost = f <= 0.0
    if cfg.HFIELD:
        if proxy is not None:  # one smooth contact: never lost, no single-step spike
            assert not lost.any()
            med = np.array([np.median(f[max(0, i - 10) : i + 11]) for i in range(len(f))])
            assert np.max(np.abs(f - med)) < 2.0
        assert lost.mean() < 0.02
        streak = max(
            (len(x) for x in "".join("1" if v else "0" for v in lost).split("0")), default=0
        )
        assert streak <= 2
        assert f.mean() == pytest.approx(20.0, rel=0.05)
    else:
        # z balance: N cos θ = 20 N + damping 80 N·s/m × climb rate 0.1 tan θ m/s
        th = math.radians(getattr(cfg, "angle", 0.0))
        expect = (20.0 + 80.0 * 0.1 * math.tan(th)) / math.cos(th)
        assert not lost.any()
        assert f.std() < 0.05
        assert f.mean() == pytest.approx(expect, rel=2e-3)
