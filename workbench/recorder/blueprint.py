"""The default layout of the viewer (Rerun blueprint) for each level."""

from __future__ import annotations

import rerun.blueprint as rrb

# ----------------------------------------------------------------------------------------
# blueprint


def default_blueprint(level: str, *, world: bool | None = None) -> rrb.Blueprint:
    """The default layout: see the module docstring.

    Args:
        level: ``"1d"`` or ``"arm"``.
        world: whether there is a ``/world`` to show (default: ``level == "arm"``).
    """
    if world is None:
        world = level == "arm"
    force = rrb.TimeSeriesView(name="Force", origin="/", contents=["+ /force/**", "+ /contact"])
    controller = rrb.TimeSeriesView(name="Controller", origin="/controller")
    if level != "arm":
        return rrb.Blueprint(rrb.Vertical(force, controller), collapse_panels=False)
    joints = rrb.TimeSeriesView(name="Joints", origin="/joints")
    column = rrb.Vertical(force, rrb.Tabs(controller, joints), row_shares=[1, 1])
    if not world:
        return rrb.Blueprint(column, collapse_panels=False)
    scene = rrb.Spatial3DView(name="Arm", origin="/world")
    return rrb.Blueprint(rrb.Horizontal(scene, column, column_shares=[3, 2]), collapse_panels=False)
