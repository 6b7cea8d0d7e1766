"""What the Rerun view shows, read back from a saved recording (``rerun.chunk.RrdReader``):
the task in 3D (paths lifted above the surface, a force arrow that stands out of the tool, the
coverage map, a camera on the wiped area), one view per signal with its unit, the run's text
with its metrics, recordings told apart by name."""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest
from avic.core.config import to_dict
from avic.core.trace import Trace
from avic.envs.arm.run import build_scene
from avic.recorder import record_trace
from avic.recorder.task import FORCE_SCALE, PATH_LIFT
from avic.scenario import resolve
from rerun.chunk import RrdReader
from rrd import blueprint_value, blueprint_views, read_rows
from test_recorder import make_trace


@pytest.fixture(scope="module")
def slope() -> tuple[Any, dict[str, Any]]:
    """The arm-slope scene (a tilted plane: heights vary along the path) and its scenario."""
    scn = resolve("arm-slope")
    return build_scene(scn), to_dict(scn)


def _static(path: Path, entity: str, column: str) -> Any:
    """The static value of a column as the viewer sees it: the last one logged."""
    found: list[Any] = []
    for c in RrdReader(path).stream():
        if c.entity_path == entity and c.is_static:
            rb = c.to_record_batch()
            if column in rb.schema.names:
                found.append(rb.column(column).to_pylist()[-1])
    assert found, f"no static {entity} {column}"
    return found[-1]


def _temporal(path: Path, entity: str, column: str) -> tuple[np.ndarray, list[Any]]:
    """(times [ns], values) of a temporal column, sorted by time."""
    t: list[int] = []
    v: list[Any] = []
    for c in RrdReader(path).stream():
        if c.entity_path != entity or c.is_static:
            continue
        rb = c.to_record_batch()
        if column not in rb.schema.names:
            continue
        t += [int(x) for x in rb.column("sim_time").cast("int64").to_pylist()]
        v += rb.column(column).to_pylist()
    order = np.argsort(t, kind="stable")
    return np.asarray(t)[order], [v[i] for i in order]


def _on_surface_trace(scene: Any, n: int = 600) -> Trace:
    """A synthetic arm trace whose tool tip moves 2 mm inside the slope along its normal."""
    tr = make_trace(n, arm=True)
    surf = scene.surface
    cx, cy = 0.5, 0.0
    x = cx - 0.05 + 0.1 * np.arange(n) / n
    y = np.full(n, cy)
    z = surf.height(x, y)
    nrm = np.asarray(surf.normal(x, y), dtype=float).reshape(n, 3)
    p = np.column_stack((x, y, z)) - 0.002 * nrm
    return Trace(**{**tr.__dict__, "p_tool": p, "p_ref": p, "n_est": nrm,
                    "x": 0.002 + 0.0 * tr.t, "x_e": 0.0 * tr.t})  # fmt: skip


@pytest.fixture(scope="module")
def slope_rrd(tmp_path_factory: pytest.TempPathFactory, slope: tuple[Any, dict[str, Any]]) -> tuple[Path, Trace]:  # fmt: skip
    scene, scn = slope
    trace = _on_surface_trace(scene)
    out = tmp_path_factory.mktemp("view") / "slope.rrd"
    record_trace(trace, scene.model, f"save={out}", "arm-slope", scenario=scn)
    return out, trace


def test_paths_are_lifted_above_the_surface(slope: tuple[Any, dict[str, Any]],
                                            slope_rrd: tuple[Path, Trace]) -> None:  # fmt: skip
    scene, scn = slope
    out, trace = slope_rrd
    # the planned path: the scenario's path on the surface, PATH_LIFT above it (vertically)
    planned = np.asarray(_static(out, "/world/path/planned", "LineStrips3D:strips")[0])
    assert len(planned) > 10
    h = scene.surface.height(planned[:, 0], planned[:, 1])  # the analytic surface
    np.testing.assert_allclose(planned[:, 2] - h, PATH_LIFT, atol=2e-4)  # mesh of the slope
    start = np.asarray(scn["arm"]["surface_center"]) + np.asarray(scn["path"]["start"])
    np.testing.assert_allclose(planned[0, :2], start, atol=1e-6)
    # the actual path: the tool tip lifted along the normal, above the surface by the lift
    # minus the tip's 2 mm inside it
    _, strips = _temporal(out, "/world/path/actual", "LineStrips3D:strips")
    actual = np.asarray(strips[-1][0])
    expected = trace.p_tool + PATH_LIFT * trace.n_est
    np.testing.assert_allclose(actual, expected, atol=1e-6)  # float32 in the file
    above = np.einsum("ij,ij->i", actual - np.column_stack(
        (actual[:, :2], scene.surface.height(actual[:, 0], actual[:, 1]))), trace.n_est)  # fmt: skip
    assert np.all(above > 0.5 * (PATH_LIFT - 0.002))


def test_force_arrow_stands_out_of_the_tool(slope: tuple[Any, dict[str, Any]],
                                            slope_rrd: tuple[Path, Trace]) -> None:  # fmt: skip
    scene, _ = slope
    out, trace = slope_rrd
    g = mujoco.mj_name2id(scene.model, mujoco.mjtObj.mjOBJ_GEOM, "tool_sphere")
    radius = float(scene.model.geom_size[g][0])
    t, vec = _temporal(out, "/world/contact_force", "Arrows3D:vectors")
    _, origins = _temporal(out, "/world/contact_force", "Arrows3D:origins")
    rows = np.round(t / 1e9 / 0.005).astype(int)  # 200 Hz trace
    vec = np.asarray([v[0] for v in vec])
    org = np.asarray([o[0] for o in origins])
    length = np.linalg.norm(vec, axis=1)
    f = trace.f_true[rows]
    np.testing.assert_allclose(length, f * FORCE_SCALE, rtol=1e-5)  # float32
    at_desired = np.abs(f - trace.fd_raw[rows]) < 0.5
    assert at_desired.any()
    assert np.all(length[at_desired] > radius)  # 10 N -> 30 mm, the sphere is 20 mm
    # along the normal, from a foot outside the tool sphere
    n = trace.n_est[rows]
    np.testing.assert_allclose(vec / length[:, None], n, atol=1e-5)
    centre = trace.p_tool[rows] + radius * n
    assert np.all(np.linalg.norm(org - centre, axis=1) > radius)


def test_coverage_map_colours_the_wiped_area(slope_rrd: tuple[Path, Trace]) -> None:
    out, trace = slope_rrd
    _, vs = _temporal(out, "/world/coverage", "Mesh3D:vertex_positions")
    _, tris = _temporal(out, "/world/coverage", "Mesh3D:triangle_indices")
    _, cols = _temporal(out, "/world/coverage", "Mesh3D:vertex_colors")
    n_tri = [len(x) for x in tris]
    assert n_tri[-1] > 0
    assert n_tri == sorted(n_tri)  # it only grows
    verts = np.asarray(vs[-1])
    used = np.unique(np.asarray(tris[-1]).ravel())
    assert used.max() < len(verts)
    # every touched vertex lies within the tool's footprint of some contact point
    tip = trace.p_tool[trace.contact]
    d = np.min(np.linalg.norm(verts[used, None, :2] - tip[None, ::5, :2], axis=2), axis=1)
    assert np.all(d < math.sqrt(2 * 0.02 * 0.002) + 0.005)
    # colours follow received / desired force under the footprint (half the tool radius),
    # computed here from every contact row: red minus blue rises with it (0xRRGGBBAA)
    c = np.asarray(cols[-1], dtype=np.uint64)
    assert c.shape == (len(verts),)
    r, b = ((c >> 24) & 255).astype(float), ((c >> 8) & 255).astype(float)
    rows = np.flatnonzero(trace.contact)
    near = np.linalg.norm(verts[:, None, :2] - trace.p_tool[None, rows, :2], axis=2) <= 0.01
    ratio = (near * trace.f_true[rows]).sum(1) / np.maximum(
        (near * trace.fd_raw[rows]).sum(1), 1e-9
    )
    ok = near.sum(1) > 10
    rank = lambda x: np.argsort(np.argsort(x))  # noqa: E731
    rho = np.corrcoef(rank((r - b)[ok]), rank(ratio[ok]))[0, 1]
    assert rho > 0.8
    assert ((r - b)[ok][ratio[ok] > 1.1] > 0).all()
    assert ((r - b)[ok][ratio[ok] < 0.9] < 0).all()


def test_camera_frames_the_wiped_area(slope: tuple[Any, dict[str, Any]],
                                      slope_rrd: tuple[Path, Trace]) -> None:  # fmt: skip
    _, scn = slope
    out, _ = slope_rrd
    reader = RrdReader(out)
    eye = target = None
    for store in reader.blueprints():
        for c in reader.stream(store=store):
            rb = c.to_record_batch()
            if "EyeControls3D:look_target" in rb.schema.names:
                target = np.asarray(rb.column("EyeControls3D:look_target").to_pylist()[-1][0])
                eye = np.asarray(rb.column("EyeControls3D:position").to_pylist()[-1][0])
    assert eye is not None
    assert target is not None
    center = np.asarray(scn["arm"]["surface_center"])
    start = center + np.asarray(scn["path"]["start"])
    path = scn["path"]  # a line along x: the run reaches speed * (duration - wipe_start)
    reach = min(path["length"], path["speed"] * (scn["duration"] - path["wipe_start"]))
    end = start + np.array([reach, 0.0])
    # 1 cm: the path's time law ramps the speed up and down (the reach is a little shorter)
    np.testing.assert_allclose(target[:2], (start + end) / 2, atol=0.01)
    assert np.linalg.norm(eye - target) < 0.6  # close: the path fills the view, not the arm


def test_each_signal_has_its_own_view(slope_rrd: tuple[Path, Trace]) -> None:
    out, _ = slope_rrd
    views = blueprint_views(out)
    for origin, unit in (("/force", "[N]"), ("/force_error", "[N]"), ("/sigma", "[-]"),
                         ("/adaptive", "[N]"), ("/command", "[mm]"),
                         ("/integral", "[N s]"), ("/joints", "[rad]")):  # fmt: skip
        assert views[origin][0] == "TimeSeries", origin
        assert unit in views[origin][1], origin
    assert views["/contact"][0] == "StateTimeline"
    assert views["/world"][0] == "3D"
    assert views["/run/info"][0] == "TextDocument"
    # every logged series lies under exactly one view's origin
    rows, _ = read_rows(out)
    series = [p for p in rows if not p.startswith(("/world", "/__"))]
    for p in series:
        owners = [o for o in views if p == o or p.startswith(o + "/")]
        assert len(owners) == 1, (p, owners)
    # Δb, the spiking quotient, is gone; the bounded adaptive terms are there
    assert not any("delta_b" in p for p in rows)
    assert {"/adaptive/b_gamma_b", "/adaptive/k_gamma_k", "/adaptive/compensation"} <= set(rows)
    assert blueprint_value(out, "/time_panel", "TimePanelBlueprint:timeline") == "sim_time"
    for panel in ("/time_panel", "/blueprint_panel", "/selection_panel"):
        state = blueprint_value(out, panel, "TimePanelBlueprint:state"
                                if panel == "/time_panel" else "PanelBlueprint:state")  # fmt: skip
        assert state == 2, panel  # PanelState.Collapsed


def test_adaptive_terms_are_b_gamma_b_and_k_gamma_k(slope: tuple[Any, dict[str, Any]],
                                                    slope_rrd: tuple[Path, Trace]) -> None:  # fmt: skip
    _, scn = slope
    out, trace = slope_rrd
    b, k = scn["controller"]["b"], scn["controller"]["k"]
    from test_recorder import column

    np.testing.assert_allclose(column(out, "/adaptive/compensation", "Scalars:scalars"),
                               b * trace.controller["gamma_b"] + k * trace.controller["gamma_k"],
                               rtol=1e-12)  # fmt: skip


def test_text_view_has_scenario_and_metrics(slope_rrd: tuple[Path, Trace]) -> None:
    out, trace = slope_rrd
    text = _static(out, "/run/info", "TextDocument:text")[0]
    assert "arm-slope" in text
    assert "pid_p_avic" in text
    assert "RMSE [N]" in text
    # RMSE of the true force from the first contact on, computed here
    i0 = int(np.argmax(trace.contact))
    rmse = math.sqrt(float(np.mean((trace.f_true[i0:] - trace.fd_raw[i0:]) ** 2)))
    m = re.search(r"\| RMSE \[N\] \| ([0-9.eE+-]+) \|", text)
    assert m is not None
    assert float(m.group(1)) == pytest.approx(rmse, rel=1e-3)


def test_recordings_are_told_apart(tmp_path: Path) -> None:
    names = []
    for kind, seed in (("aic", 0), ("avic", 0), ("aic", 1)):
        scn = to_dict(resolve("plane-constant").with_controller(kind).replace(seed=seed))
        out = tmp_path / f"{kind}{seed}.rrd"
        record_trace(make_trace(20, arm=False), None, f"save={out}", "plane-constant",
                     scenario=scn)  # fmt: skip
        name = _static(out, "/__properties", "RecordingInfo:name")[0]
        assert kind in name
        assert f"seed {seed}" in name
        names.append(name)
        assert RrdReader(out).recordings()[0].recording_id.startswith(f"plane-constant-{kind}")
    assert len(set(names)) == 3
