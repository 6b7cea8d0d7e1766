"""Runs streamed to the Rerun viewer (rerun-sdk 0.41): live, or saved to an ``.rrd`` file.

The simulation loops never import this module (nor rerun). A :class:`RerunRecorder` is an
*observer* (:class:`avic.envs.observer.RunObserver`): the loop calls ``start(info)``, then
``update(trace, i0, i1)`` as rows are filled, then ``finish(trace)``, with plain numpy data.
:func:`record_trace` does the three at once for a finished run.

Modes (the CLI form, parsed by :func:`parse_mode`):

* ``spawn``: start a Rerun viewer (the ``rerun`` executable on the PATH) and stream to it;
* ``connect`` / ``connect=ADDR``: stream to a running viewer over gRPC; ``ADDR`` is a Rerun
  URL ``rerun+http://HOST:PORT/proxy`` (also ``rerun://``, ``rerun+https://``) or a bare
  ``HOST:PORT``; the default is ``rerun+http://127.0.0.1:9876/proxy``;
* ``save=FILE``: write an ``.rrd`` file, atomically (to a hidden temporary file in the same
  folder, renamed to ``FILE`` at ``finish``; a run that never finishes leaves no file).

Entity paths (a contract: keep them stable). Timeline ``sim_time`` (a duration, seconds of
simulated time). Time series are ``rr.Scalars``, one sample per trace row:

======================  ==========================================================  ======
path                    value                                                       unit
======================  ==========================================================  ======
/force/fd_raw           desired force, raw ``trace.fd_raw``                         N
/force/fd_smooth        desired force after the NTD, ``trace.fd_smooth``            N
/force/measured         measured normal force ``trace.f_meas``                      N
/force/true             true contact force ``trace.f_true``                         N
/contact                tool touching the surface (0 / 1)                           -
/controller/sigma       update rate σ, ``controller["sigma"]``                      -
/controller/delta_b     damping variation Δb, ``controller["delta_b"]``             N s/m
/controller/delta_k     stiffness variation Δk, ``controller["delta_k"]``           N/m
/controller/integral    PID integral term, ``controller["integral"]``               N s
/controller/e_hat       the command ê, ``trace.e_hat`` **in millimetres**           mm
/joints/q0 ../q6        joint positions ``trace.q[:, i]`` (arm only)                rad
======================  ==========================================================  ======

A controller series missing from ``trace.controller`` is not logged.

3D scene (arm runs with a model only), under ``/world`` (MuJoCo's world frame, z up, metres):

* ``/world/<body>/<geom>``: static ``rr.Mesh3D`` of every *visible* geom (group 0, 1 or 2,
  MuJoCo's default visible groups, and alpha > 0), in body-local coordinates. Mesh geoms
  come from ``mesh_vert``/``mesh_face`` with MuJoCo's normals, height fields are
  triangulated (subsampled to at most ``HFIELD_MAX`` samples per axis), primitives
  (plane, sphere, capsule, ellipsoid, cylinder, box) are tessellated.
* ``/world/<body>``: ``rr.Transform3D`` (translation, quaternion) of the body in the world.
  Bodies driven by the 7 arm joints get one per 3D frame, computed from ``trace.q`` with
  ``mujoco.mj_kinematics`` on a scratch ``MjData`` (other joints stay at ``qpos0``); other
  bodies get one static transform (at ``qpos0``). 3D frames are decimated to at most
  ``frame_rate`` (50 Hz by default), always including the last row.
* ``/world/tool_point``: ``rr.Points3D``, the tool tip ``p_tool`` per 3D frame.
* ``/world/contact_force``: ``rr.Arrows3D`` at ``p_tool``, vector ``f_true · n_est ·
  force_scale`` (the surface's force on the tool, outward), **1 mm per N** by default.
* ``/world/path/reference`` (``p_ref``) and ``/world/path/actual`` (``p_tool``):
  ``rr.LineStrips3D``, a growing strip: the path so far every ``path_period`` (1 s) of
  simulated time (at most ``PATH_MAX_POINTS`` points), and the full-resolution path at the
  last row at ``finish``.

Run information: ``/run/scenario`` (static ``rr.TextDocument``, the scenario as JSON) and
``/run/summary`` (static, written at ``finish``: rows, duration, stop reason, breakpoints).

Default blueprint (:func:`default_blueprint`): arm runs show a 3D view of ``/world`` beside
a column with a time-series view ``Force`` (``/force/**`` and ``/contact``) above tabs
``Controller`` (``/controller/**``) and ``Joints`` (``/joints/**``); 1-D runs show only
``Force`` above ``Controller``.

Cost: time series are sent with ``rr.send_columns`` (one call per entity per flushed chunk,
never one per sample). ``update`` buffers: it sends when ``flush_rows`` rows are pending,
or, in the live modes, when ``live_period`` seconds of wall time have passed since the last
send (the viewer then lags the run by at most that); ``finish`` sends the rest.

Modules: :mod:`~avic.recorder.modes` (where the data goes), :mod:`~avic.recorder.blueprint`
(the default layout), :mod:`~avic.recorder.meshes` (the scene's geometry),
:mod:`~avic.recorder.poses` (body poses from joint positions),
:mod:`~avic.recorder.recorder` (:class:`RerunRecorder`, :func:`record_trace`).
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
