"""Where a recording goes: the viewer spawned here, a running viewer, or a file."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from avic.core.errors import ConfigError, OutputError

APPLICATION_ID = "avic-sim"
TIMELINE = "sim_time"
DEFAULT_URL = "rerun+http://127.0.0.1:9876/proxy"
URL_SCHEMES = ("rerun://", "rerun+http://", "rerun+https://")
#: How long ``finish`` waits for a live viewer to take the data [s].
FLUSH_TIMEOUT = 10.0
# ----------------------------------------------------------------------------------------
# modes


@dataclass(frozen=True)
class RecorderMode:
    """Where a recording goes.

    Attributes:
        kind: ``"spawn"``, ``"connect"`` or ``"save"``.
        url: the gRPC URL (``connect``), else ``None``.
        path: the ``.rrd`` file (``save``), else ``None``.
    """

    kind: Literal["spawn", "connect", "save"]
    url: str | None = None
    path: Path | None = None

    @property
    def live(self) -> bool:
        """Whether a viewer watches while the run goes on."""
        return self.kind != "save"


def parse_mode(mode: str | RecorderMode) -> RecorderMode:
    """Parse the CLI form ``spawn``, ``connect``, ``connect=ADDR`` or ``save=FILE``.

    Raises:
        ConfigError: an unknown mode or a malformed address.
        OutputError: ``FILE`` is a folder, its folder does not exist or is not writable, or
            it does not end in ``.rrd``.
    """
    if isinstance(mode, RecorderMode):
        return mode
    if not isinstance(mode, str):
        raise ConfigError(f"expected a string, got {type(mode).__name__}", field="rerun")
    kind, sep, arg = mode.strip().partition("=")
    kind = kind.strip().lower()
    arg = arg.strip()
    if kind == "spawn" and not sep:
        return RecorderMode("spawn")
    if kind == "connect":
        return RecorderMode("connect", url=_parse_url(arg) if sep else DEFAULT_URL)
    if kind == "save":
        if not arg:
            raise OutputError("rerun save=FILE: no file given")
        return RecorderMode("save", path=check_save_path(arg))
    raise ConfigError(
        f"unknown mode {mode!r}; use spawn, connect, connect=ADDR or save=FILE.rrd",
        field="rerun",
    )


def _parse_url(addr: str) -> str:
    if not addr:
        raise ConfigError("connect=ADDR: empty address", field="rerun")
    if "://" not in addr:
        host, _, port = addr.rpartition(":")
        if not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise ConfigError(
                f"connect={addr}: expected HOST:PORT or a URL like {DEFAULT_URL}", field="rerun"
            )
        return f"rerun+http://{host}:{port}/proxy"
    if not addr.startswith(URL_SCHEMES):
        raise ConfigError(
            f"connect={addr}: the scheme must be one of {', '.join(URL_SCHEMES)}", field="rerun"
        )
    rest = addr.split("://", 1)[1]
    if "/" not in rest:
        return addr.rstrip("/") + "/proxy"
    if not rest.endswith("/proxy"):
        raise ConfigError(f"connect={addr}: the path must be /proxy", field="rerun")
    return addr


def check_save_path(path: str | os.PathLike[str]) -> Path:
    """Check that ``path`` can take an ``.rrd`` file; return it as a ``Path``.

    Raises:
        OutputError: it is a folder, does not end in ``.rrd``, or its folder is missing,
            not a folder or not writable.
    """
    p = Path(path).expanduser()
    if p.is_dir():
        raise OutputError(f"rerun save={path}: is a folder")
    if p.suffix != ".rrd":
        raise OutputError(f"rerun save={path}: the file must end in .rrd")
    parent = p.parent
    if not parent.exists():
        raise OutputError(f"rerun save={path}: folder {str(parent)!r} does not exist")
    if not parent.is_dir():
        raise OutputError(f"rerun save={path}: {str(parent)!r} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"rerun save={path}: folder {str(parent)!r} is not writable")
    return p
