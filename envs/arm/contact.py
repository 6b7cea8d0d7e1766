"""Ground-truth contact forces between the tool and a surface on its spring mount.

The surface hangs on the spring mount of :mod:`avic.envs.arm.mount`; these functions sum
MuJoCo's tool-surface contact forces (``mj_contactForce``, rotated to world): the true
normal force the trace records beside the measured one, and whether the tool touches.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

Vec3 = NDArray[np.float64]


def coulomb_friction(
    v_rel_world: Vec3, n_world: Vec3, normal_force: float, mu: float, v_eps: float = 1e-3
) -> Vec3:
    """Regularised Coulomb friction on the tool [N], world frame (for ``condim = 1``).

    ``-μ F_n v_t / sqrt(|v_t|² + v_eps²)`` with ``v_t`` the tangential part of the tool's
    velocity relative to the surface [m/s] and ``F_n >= 0`` the pressing force [N]. Apply it
    to the tool at the contact point (and its opposite to the surface body) if wanted.
    """
    v = np.asarray(v_rel_world, dtype=float)
    n = np.asarray(n_world, dtype=float)
    n = n / np.linalg.norm(n)
    v_t = v - (v @ n) * n
    scale = mu * max(0.0, float(normal_force)) / math.sqrt(float(v_t @ v_t) + v_eps * v_eps)
    return -scale * v_t


@dataclass(frozen=True, eq=False)
class ContactReading:
    """Ground-truth contact between the tool and the surface at one instant.

    Attributes:
        force_world: total contact force exerted *by the tool on the surface*, world
            frame [N] (3,) (same sign convention as the compensated F/T sensor).
        normal_force: pressing force [N], >= 0 (see :func:`contact_normal_force`).
        n_contacts: number of tool-surface contacts.
        in_contact: at least one contact carries a positive normal force.
    """

    force_world: Vec3
    normal_force: float
    n_contacts: int
    in_contact: bool


def contact_reading(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    tool_geom_id: int,
    surface_geom_ids: tuple[int, ...] | list[int],
    n_world: Vec3 | None = None,
) -> ContactReading:
    """Sum the MuJoCo contact forces (``mj_contactForce``, rotated to world) between the
    tool geom and the surface geoms.

    Args:
        n_world: outward surface normal to project the total force on; ``None`` sums each
            contact's own normal force (its normal is the local geometric normal).
    """
    ncon = int(data.ncon)
    f_world = np.zeros(3)
    f_normal = 0.0
    count = 0
    if ncon:
        geoms = data.contact.geom[:ncon]
        surf = np.asarray(surface_geom_ids)
        g1, g2 = geoms[:, 0], geoms[:, 1]
        hit = ((g1 == tool_geom_id) & np.isin(g2, surf)) | (
            (g2 == tool_geom_id) & np.isin(g1, surf)
        )
        idx = np.flatnonzero(hit)
        count = len(idx)
        buf = np.zeros(6)
        frames = data.contact.frame
        for i in idx:
            mujoco.mj_contactForce(model, data, int(i), buf)
            frame = frames[i].reshape(3, 3)
            f = frame.T @ buf[:3]  # force of geom1 on geom2, world frame
            if g1[i] != tool_geom_id:  # tool is geom2: the tool's force on the surface is -f
                f = -f
            f_world += f
            f_normal += buf[0]
    if n_world is not None:
        n = np.asarray(n_world, dtype=float)
        f_normal = -float(f_world @ n) / float(np.linalg.norm(n))
    return ContactReading(
        force_world=f_world,
        normal_force=f_normal,
        n_contacts=count,
        in_contact=bool(count and f_normal > 0.0),
    )


def contact_force_world(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    tool_geom_id: int,
    surface_geom_ids: frozenset[int] | set[int],
    buf: NDArray[np.float64],
) -> tuple[float, float, float, int]:
    """Fast path of :func:`contact_reading`'s total force, for the loop: the sum over the
    tool-surface contacts of ``mj_contactForce`` rotated to world (normal and friction
    parts), as the force *the tool exerts on the surface*, on plain floats.

    Args:
        surface_geom_ids: the surface geoms as a set (membership test per contact).
        buf: a scratch array of 6 floats for ``mj_contactForce``.

    Returns:
        ``(f_x, f_y, f_z [N], n_contacts)`` in world axes (pressing down: ``f_z < 0``; the
        drag of a tool sliding along +x: ``f_x > 0``).
    """
    fx = fy = fz = 0.0
    count = 0
    ncon = data.ncon
    if ncon:
        con = data.contact
        frames = None
        for i, (g1, g2) in enumerate(con.geom.tolist()):
            if g1 == tool_geom_id:
                if g2 not in surface_geom_ids:
                    continue
                sign = 1.0
            elif g2 == tool_geom_id and g1 in surface_geom_ids:
                sign = -1.0  # tool is geom2: the tool's force on the surface is -f
            else:
                continue
            count += 1
            mujoco.mj_contactForce(model, data, i, buf)
            if frames is None:
                frames = con.frame.tolist()
            r = frames[i]  # rows: normal, tangent 1, tangent 2 (world)
            b0, b1, b2, _, _, _ = buf.tolist()
            f0 = r[0] * b0 + r[3] * b1 + r[6] * b2  # frame.T @ buf[:3]
            f1 = r[1] * b0 + r[4] * b1 + r[7] * b2
            f2 = r[2] * b0 + r[5] * b1 + r[8] * b2
            if sign < 0.0:
                f0, f1, f2 = -f0, -f1, -f2
            fx += f0
            fy += f1
            fz += f2
    return fx, fy, fz, count


def contact_force_total(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    tool_geom_id: int,
    surface_geom_ids: frozenset[int] | set[int],
    fc: Sequence[float],
    buf: NDArray[np.float64],
    contacts=None,  # mujoco's contact list view (data.contact), held: it follows ncon
) -> tuple[float, float, float, int]:
    """:func:`contact_force_world` from what MuJoCo has already summed, for the loop.

    When every contact of the step is a tool-surface one (the common case: with the arm's
    links filtered out of collisions, nothing else touches), the sum over them is the
    contact force on the surface bodies, ``data.cfrc_ext[body, 3:]`` (world axes; computed
    by ``mj_rnePostConstraint`` every step, which the F/T sensor needs anyway): one read
    instead of ``mj_contactForce`` and a rotation per contact. Any other contact (an arm
    link on the surface, the stem, another body) falls back to :func:`contact_force_world`.
    The two agree to rounding (``tests/test_fastpaths.py``); without ``xfrc_applied`` on
    the surface bodies (nothing in this package sets it).

    Args:
        fc: ``data.cfrc_ext[b, 3:6]`` of each body holding surface geoms, 3 floats a body
            one after the other (the loop has them in the row it reads, ROW_FC on).
        buf: a scratch array of 6 floats for the fallback.
        contacts: ``data.contact`` taken once (a live view of the first ``ncon`` contacts;
            making it costs ~0.3 µs a call).

    Returns:
        ``(f_x, f_y, f_z [N], n_contacts)`` as :func:`contact_force_world`.
    """
    ncon = data.ncon
    if not ncon:
        return 0.0, 0.0, 0.0, 0
    for g1, g2 in (data.contact if contacts is None else contacts).geom.tolist():
        if not (
            (g1 == tool_geom_id and g2 in surface_geom_ids)
            or (g2 == tool_geom_id and g1 in surface_geom_ids)
        ):
            return contact_force_world(model, data, tool_geom_id, surface_geom_ids, buf)
    if len(fc) == 3:
        return fc[0], fc[1], fc[2], ncon
    fx = fy = fz = 0.0
    for o in range(0, len(fc), 3):
        fx += fc[o]
        fy += fc[o + 1]
        fz += fc[o + 2]
    return fx, fy, fz, ncon


def contact_normal_along(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    tool_geom_id: int,
    surface_geom_ids: frozenset[int] | set[int],
    nx: float,
    ny: float,
    nz: float,
    buf: NDArray[np.float64],
) -> tuple[float, bool]:
    """Fast path of :func:`contact_reading` with ``n_world = (nx, ny, nz)``, for the loop.

    The same sum (:func:`contact_force_world`) projected on the normal, on plain floats,
    without numpy per contact (``tests/test_fastpaths.py`` checks it against
    :func:`contact_reading`).

    Args:
        surface_geom_ids: the surface geoms as a set (membership test per contact).
        nx, ny, nz: outward surface normal (any positive length).
        buf: a scratch array of 6 floats for ``mj_contactForce``.

    Returns:
        ``(normal_force [N], in_contact)``: ``-F·n/|n|`` and "at least one contact and a
        positive pressing force", as ``contact_reading(...).normal_force`` / ``.in_contact``.
    """
    fx, fy, fz, count = contact_force_world(model, data, tool_geom_id, surface_geom_ids, buf)
    f_normal = -(fx * nx + fy * ny + fz * nz) / math.sqrt(nx * nx + ny * ny + nz * nz)
    return f_normal, bool(count and f_normal > 0.0)


def contact_normal_force(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    tool_geom_id: int,
    surface_geom_ids: tuple[int, ...] | list[int],
    n_world: Vec3 | None = None,
) -> float:
    """Ground-truth pressing force between tool and surface [N], positive = pressing.

    Without ``n_world``: the sum of the contacts' normal forces (each along its own
    contact normal). With ``n_world`` (outward surface normal): ``-F·n`` for the total
    force F the tool exerts on the surface.
    """
    return contact_reading(model, data, tool_geom_id, surface_geom_ids, n_world).normal_force


def tool_in_contact(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    tool_geom_id: int,
    surface_geom_ids: tuple[int, ...] | list[int],
) -> bool:
    """True when the tool touches the surface with a positive normal force."""
    return contact_reading(model, data, tool_geom_id, surface_geom_ids).in_contact
