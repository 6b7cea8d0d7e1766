"""Runs streamed to the Rerun viewer (rerun-sdk 0.46): live, served to a browser, or saved
to an ``.rrd`` file. ``docs/rerun.md`` describes the modes, every entity path (a contract:
keep them stable) and the default layout.

The simulation loops never import this module (nor rerun). A :class:`RerunRecorder` is an
*observer* (:class:`avic.envs.observer.RunObserver`): the loop calls ``start(info)``, then
``update(trace, i0, i1)`` as rows are filled, then ``finish(trace)``, with plain numpy data.
:func:`record_trace` does the three at once for a finished run.

Modes (the CLI form, parsed by :func:`parse_mode`, checked before the run by
:func:`avic.recorder.modes.check_mode_here`): ``spawn`` (a native viewer; needs a display),
``connect[=ADDR]`` (a running viewer; fails in one line if none listens), ``serve[=PORT]``
(Rerun's web viewer and a gRPC server from this process, for headless and remote machines),
``save=FILE.rrd`` (atomically, at ``finish``).

Timeline ``sim_time`` (a duration, seconds of simulated time). Time series (one view per
quantity, :mod:`~avic.recorder.signals`): ``/force/*``, ``/force_error/*``, ``/contact``
(state changes), ``/tangential/*``, ``/sigma/*`` (with the Routh bounds), ``/adaptive/*``
(b·Γ_b, k·Γ_k and their sum), ``/command/e_hat`` [mm], ``/integral/value``,
``/stiffness/k_e`` (when it changes), ``/joints/q0..6``. 3D (:mod:`~avic.recorder.task`):
``/world/<body>/<geom>`` meshes posed by ``/world/<body>`` transforms, ``/world/path/planned``
and ``/world/path/actual`` lifted :data:`~avic.recorder.task.PATH_LIFT` along the normal,
``/world/contact/*``, ``/world/contact_force``, ``/world/force/*`` (the force gauge beside the
tool), ``/world/coverage`` (the coverage map). Text (:mod:`~avic.recorder.context`):
``/run/info`` (scenario, then metrics and health), ``/run/scenario`` (JSON), ``/run/summary``.

Modules: :mod:`~avic.recorder.modes` (where the data goes), :mod:`~avic.recorder.blueprint`
(the default layout), :mod:`~avic.recorder.signals` (the time series),
:mod:`~avic.recorder.task` (the task in 3D), :mod:`~avic.recorder.context` (names and
texts), :mod:`~avic.recorder.meshes` (the scene's geometry), :mod:`~avic.recorder.poses`
(body poses from joint positions), :mod:`~avic.recorder.recorder` (:class:`RerunRecorder`,
:func:`record_trace`).
"""

from __future__ import annotations

from avic.recorder.blueprint import (
    default_blueprint,
)
from avic.recorder.meshes import (
    HFIELD_MAX,
    PLANE_DEFAULT_HALF,
    VISIBLE_GROUPS,
    GeomMesh,
    body_entity,
    hfield_mesh,
    primitive_mesh,
    visible_geoms,
    world_meshes,
)
from avic.recorder.modes import (
    APPLICATION_ID,
    DEFAULT_URL,
    FLUSH_TIMEOUT,
    TIMELINE,
    URL_SCHEMES,
    RecorderMode,
    check_save_path,
    parse_mode,
)
from avic.recorder.poses import (
    BodyPoses,
)
from avic.recorder.recorder import (
    PATH_MAX_POINTS,
    RerunRecorder,
    record_trace,
)

__all__ = [
    "APPLICATION_ID",
    "DEFAULT_URL",
    "FLUSH_TIMEOUT",
    "HFIELD_MAX",
    "PATH_MAX_POINTS",
    "PLANE_DEFAULT_HALF",
    "TIMELINE",
    "URL_SCHEMES",
    "VISIBLE_GROUPS",
    "BodyPoses",
    "GeomMesh",
    "RecorderMode",
    "RerunRecorder",
    "body_entity",
    "check_save_path",
    "default_blueprint",
    "hfield_mesh",
    "parse_mode",
    "primitive_mesh",
    "record_trace",
    "visible_geoms",
    "world_meshes",
]
