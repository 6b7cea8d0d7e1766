"""The default layout of the viewer (Rerun blueprint): the 3D task view and the run's text
on the left, one time-series view per quantity on the right, the side panels collapsed, the
timeline ``sim_time``, every time axis fixed to the run's duration (so a live stream shows
seconds from the start, not a date, before data arrives).
"""

from __future__ import annotations

from collections.abc import Sequence

import rerun.blueprint as rrb
from avic.recorder.modes import TIMELINE
from avic.recorder.signals import SignalView
from avic.recorder.task import Camera

#: Views in the first signal column (the force side); the rest go to the second.
FORCE_SIDE = ("/force", "/force_error", "/contact", "/tangential", "/stiffness")
#: The joints go into a tab behind the last view of the second column.
TABBED = ("/joints",)


def _time_axis(duration: float | None) -> rrb.TimeAxis | None:
    if duration is None or not duration > 0:
        return None
    return rrb.TimeAxis(
        view_range=rrb.TimeRange(
            start=rrb.TimeRangeBoundary.absolute(seconds=0.0),
            end=rrb.TimeRangeBoundary.absolute(seconds=float(duration)),
        )
    )


def series_view(view: SignalView, duration: float | None) -> rrb.TimeSeriesView:
    """A time-series view of one quantity; a legend only with more than one series, in the
    view's corner (away from the contact transient at the start and the steady lines)."""
    legend = (
        rrb.PlotLegend(corner=getattr(rrb.Corner2D, view.legend), visible=True)
        if len(view.series) > 1 and view.legend != "hidden"
        else rrb.PlotLegend(visible=False)
    )
    return rrb.TimeSeriesView(
        name=view.name,
        origin=view.origin,
        plot_legend=legend,
        axis_x=_time_axis(duration),
    )


def default_blueprint(
    level: str,
    *,
    world: bool | None = None,
    views: Sequence[SignalView] = (),
    camera: Camera | None = None,
    duration: float | None = None,
) -> rrb.Blueprint:
    """The default layout.

    Args:
        level: ``"1d"`` or ``"arm"``.
        world: whether there is a ``/world`` to show (default: ``level == "arm"``).
        views: the time-series views (:func:`avic.recorder.signals.signal_views`).
        camera: the 3D view's initial eye and target.
        duration: the run's length [s] (the time axes' range).
    """
    if world is None:
        world = level == "arm"
    contact = rrb.StateTimelineView(name="Contact", origin="/contact")
    left_sig: list[rrb.View | rrb.Container] = []
    right_sig: list[rrb.View | rrb.Container] = []
    tabbed: list[rrb.View] = []
    for v in views:
        sv = series_view(v, duration)
        if v.origin in TABBED:
            tabbed.append(sv)
        elif v.origin in FORCE_SIDE:
            left_sig.append(sv)
        else:
            right_sig.append(sv)
        if v.origin == "/force_error":
            left_sig.append(contact)
    if contact not in left_sig:
        left_sig.append(contact)
    if tabbed and right_sig:
        right_sig[-1:] = [rrb.Tabs(right_sig[-1], *tabbed)]
    elif tabbed:
        right_sig.append(rrb.Tabs(*tabbed))
    shares_l = [0.45 if isinstance(c, rrb.StateTimelineView) else 1.0 for c in left_sig]
    col_l = rrb.Vertical(*left_sig, row_shares=shares_l)
    text = rrb.TextDocumentView(name="Run", origin="/run/info")
    panels = (
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline=TIMELINE),
    )
    columns: list[rrb.Container | rrb.View] = [col_l]
    if right_sig:
        columns.append(rrb.Vertical(*right_sig))
    if world:
        eye = (
            rrb.EyeControls3D(
                position=camera.eye.tolist(), look_target=camera.target.tolist(),
                eye_up=[0.0, 0.0, 1.0],
            )
            if camera is not None
            else None
        )  # fmt: skip
        scene = rrb.Spatial3DView(name="Task (3D)", origin="/world", eye_controls=eye)
        left = rrb.Vertical(scene, text, row_shares=[5, 2])
        root = rrb.Horizontal(left, *columns, column_shares=[4] + [3] * len(columns))
    else:
        root = rrb.Horizontal(*columns, text, column_shares=[3] * len(columns) + [2])
    return rrb.Blueprint(root, *panels)
