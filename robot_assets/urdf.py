"""Locating the example-robot-data Panda and deriving the 7-DoF arm URDF from it.

Nothing here imports MuJoCo or Pinocchio: both model builders consume the same URDF text
produced by :func:`arm_urdf_text`, so the two models share every kinematic and inertial
number by construction.

The upstream ``panda.urdf`` (franka_ros, via example-robot-data) describes the arm, a
zero-mass flange link ``panda_link8`` and the Franka Hand with two prismatic fingers. The
arm URDF used in this project keeps ``panda_link0`` ... ``panda_link8`` and drops the hand,
its TCP frame and the fingers: the cleaning tool (see :mod:`avic.robot_assets.tool`) is mounted on
the flange instead. ``<visual>`` elements are dropped too (their meshes are COLLADA ``.dae``
files, which MuJoCo cannot read); the collision STL meshes serve as visual geometry as well.
"""

from __future__ import annotations

import functools
import importlib.metadata
import os
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

from avic.core.errors import AssetError

#: Path of the Panda URDF below example-robot-data's ``share`` folder.
_URDF_SUFFIX = ("example-robot-data", "robots", "panda_description", "urdf", "panda.urdf")
#: Environment variable that may point at a ``panda.urdf`` to use instead of the installed one.
ENV_URDF = "AVIC_PANDA_URDF"

#: Links and joints of the Franka Hand that the arm model drops.
_HAND_LINKS = ("panda_hand", "panda_hand_tcp", "panda_leftfinger", "panda_rightfinger")
_HAND_JOINTS = (
    "panda_hand_joint",
    "panda_hand_tcp_joint",
    "panda_finger_joint1",
    "panda_finger_joint2",
)

#: The seven actuated joints, base to wrist.
ARM_JOINTS: tuple[str, ...] = tuple(f"panda_joint{i}" for i in range(1, 8))
#: Link names kept in the arm model (``panda_link8`` is the flange frame, zero mass).
ARM_LINKS: tuple[str, ...] = tuple(f"panda_link{i}" for i in range(9))
#: The flange link: the sensor is welded to it.
FLANGE_LINK = "panda_link8"


def _candidates() -> list[Path]:
    """Possible locations of ``panda.urdf``, most specific first."""
    out: list[Path] = []
    env = os.environ.get(ENV_URDF)
    if env:
        out.append(Path(env))
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        dist = None
    if dist is not None:
        suffix = "/".join(_URDF_SUFFIX)
        for f in dist.files or ():
            if str(f).replace("\\", "/").endswith(suffix):
                out.append(Path(str(dist.locate_file(f))))
    # cmeel wheels install under <site-packages>/cmeel.prefix/share; ROS-style installs under
    # <prefix>/share.
    roots = [Path(p) / "cmeel.prefix" for p in sys.path if p] + [Path(sys.prefix)]
    for root in roots:
        out.append(root.joinpath("share", *_URDF_SUFFIX))
    return out


@functools.cache
def panda_urdf_path() -> Path:
    """Absolute path of the example-robot-data ``panda.urdf``.

    Looked up, in order: the ``AVIC_PANDA_URDF`` environment variable, the files of the
    installed ``example-robot-data`` distribution, ``cmeel.prefix/share`` on ``sys.path``
    and ``sys.prefix/share``.

    Raises:
        AssetError: no readable URDF was found, or its collision meshes are missing.
    """
    tried = []
    for p in _candidates():
        tried.append(str(p))
        if p.is_file():
            mesh_dir = p.parent.parent / "meshes" / "collision"
            if not (mesh_dir / "link0.stl").is_file():
                raise AssetError(
                    f"Panda URDF found at {p}, but its collision meshes are not in {mesh_dir}"
                )
            return p.resolve()
    raise AssetError(
        "cannot find the example-robot-data Panda URDF; install `example-robot-data` "
        f"or set {ENV_URDF}. Tried: " + ", ".join(tried[:6])
    )


def panda_mesh_dir() -> Path:
    """Folder of the Panda collision meshes (``link0.stl`` ... ``link7.stl``)."""
    return panda_urdf_path().parent.parent / "meshes" / "collision"


def _strip_hand(root: ET.Element) -> None:
    """Drop the hand, its TCP, the fingers and all ``<visual>`` elements in place."""
    for el in list(root):
        if (el.tag == "link" and el.get("name") in _HAND_LINKS) or (
            el.tag == "joint" and el.get("name") in _HAND_JOINTS
        ):
            root.remove(el)
    for link in root.iter("link"):
        for vis in link.findall("visual"):
            link.remove(vis)
    names = {el.get("name") for el in root if el.tag in ("link", "joint")}
    missing = [n for n in (*ARM_LINKS, *ARM_JOINTS) if n not in names]
    if missing:
        raise AssetError(f"{panda_urdf_path()} lacks the Panda links/joints {missing}")


@functools.cache
def _arm_tree_text() -> str:
    try:
        root = ET.fromstring(panda_urdf_path().read_text(encoding="utf-8"))
    except (OSError, ET.ParseError) as e:
        raise AssetError(f"cannot read the Panda URDF {panda_urdf_path()}: {e}") from e
    _strip_hand(root)
    return ET.tostring(root, encoding="unicode")


def arm_urdf_text() -> str:
    """URDF text of the 7-DoF arm (links 0-8, no hand, no fingers, no visuals).

    Mesh file names keep their ``package://`` form; Pinocchio's model parser does not read
    them and the MuJoCo variant (:func:`mujoco_urdf_text`) resolves them by file name.
    """
    return _arm_tree_text()


def mujoco_urdf_text() -> str:
    """:func:`arm_urdf_text` with a ``<mujoco><compiler/></mujoco>`` extension element.

    MuJoCo's URDF importer cannot resolve ``package://`` URIs. With ``strippath="true"``
    it keeps only the file name (``link0.stl``) and finds it in ``meshdir``, which is set to
    the absolute collision-mesh folder. ``fusestatic="false"`` keeps ``panda_link8`` (the
    flange) a body of its own; ``discardvisual="true"`` is moot because the visuals are gone.
    """
    root = ET.fromstring(_arm_tree_text())
    ext = ET.Element("mujoco")
    ET.SubElement(
        ext,
        "compiler",
        {
            "meshdir": str(panda_mesh_dir()),
            "strippath": "true",
            "fusestatic": "false",
            "discardvisual": "true",
            "balanceinertia": "false",
            "angle": "radian",
        },
    )
    root.insert(0, ext)
    return ET.tostring(root, encoding="unicode")
