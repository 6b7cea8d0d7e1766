"""Where a recording goes: the viewer spawned here, a running viewer, a web viewer served
from this process, or a file; and the checks that tell a user before the run that a mode
cannot work here (no display, no viewer listening).
"""

from __future__ import annotations

import logging
import os
import socket
import sys
import warnings
from collections.abc import Mapping, MutableMapping
from dataclasses import dataclass
from pathlib import Path
from typing import Literal
from urllib.parse import quote, urlsplit

from avic.core.errors import ConfigError, OutputError

APPLICATION_ID = "avic-sim"
TIMELINE = "sim_time"
DEFAULT_URL = "rerun+http://127.0.0.1:9876/proxy"
URL_SCHEMES = ("rerun://", "rerun+http://", "rerun+https://")
#: How long ``finish`` waits for a live viewer to take the data [s].
FLUSH_TIMEOUT = 2.0
#: How long ``connect`` waits for a viewer to accept a TCP connection before the run [s].
CONNECT_TIMEOUT = 1.5
#: Default ports of ``serve``: Rerun's own (web viewer 9090, gRPC 9876); a free port is
#: taken instead when one is in use.
SERVE_WEB_PORT = 9090
SERVE_GRPC_PORT = 9876
#: Variables that name a display on Linux (X11, Wayland).
DISPLAY_VARS = ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET")
_HINT = "use --rerun save=FILE.rrd (open it later with `rerun FILE.rrd`) or --rerun serve"

# ----------------------------------------------------------------------------------------
# modes


@dataclass(frozen=True)
class RecorderMode:
    """Where a recording goes.

    Attributes:
        kind: ``"spawn"``, ``"connect"``, ``"serve"`` or ``"save"``.
        url: the gRPC URL (``connect``), else ``None``.
        path: the ``.rrd`` file (``save``), else ``None``.
        port: the web viewer's port (``serve``; 0: :data:`SERVE_WEB_PORT` or a free one).
    """

    kind: Literal["spawn", "connect", "serve", "save"]
    url: str | None = None
    path: Path | None = None
    port: int = 0

    @property
    def live(self) -> bool:
        """Whether a viewer watches while the run goes on."""
        return self.kind != "save"


def parse_mode(mode: str | RecorderMode) -> RecorderMode:
    """Parse the CLI form ``spawn``, ``connect``, ``connect=ADDR``, ``serve``,
    ``serve=PORT`` or ``save=FILE``.

    Raises:
        ConfigError: an unknown mode, a malformed address or port.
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
    if kind == "serve":
        if not sep:
            return RecorderMode("serve")
        if not arg.isdigit() or not 0 < int(arg) < 65536:
            raise ConfigError(f"serve={arg}: expected a port 1-65535", field="rerun")
        return RecorderMode("serve", port=int(arg))
    if kind == "save":
        if not arg:
            raise OutputError("rerun save=FILE: no file given")
        return RecorderMode("save", path=check_save_path(arg))
    raise ConfigError(
        f"unknown mode {mode!r}; use spawn, connect, connect=ADDR, serve, serve=PORT or "
        "save=FILE.rrd",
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


def url_host_port(url: str) -> tuple[str, int]:
    """``(host, port)`` of a Rerun gRPC URL; without a port, 80 for ``rerun+http`` and 443
    otherwise."""
    parts = urlsplit("http://" + url.split("://", 1)[1])
    default = 80 if url.startswith("rerun+http://") else 443
    return parts.hostname or "", parts.port or default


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


# ----------------------------------------------------------------------------------------
# can the mode work here? (checked before the run, each in well under 2 s)


def has_display(environ: Mapping[str, str] | None = None, platform: str | None = None) -> bool:
    """Whether a native viewer window can open: always on macOS and Windows; on Linux and
    the BSDs only if one of :data:`DISPLAY_VARS` is set (X11 or Wayland)."""
    env = os.environ if environ is None else environ
    plat = sys.platform if platform is None else platform
    if plat.startswith(("darwin", "win32", "cygwin")):
        return True
    return any(env.get(v) for v in DISPLAY_VARS)


def viewer_executable() -> str | None:
    """The ``rerun`` viewer binary shipped with rerun-sdk (``rerun_cli``), else the one on
    ``PATH``, else ``None``."""
    import shutil

    try:
        import rerun_cli  # type: ignore[import-untyped]

        exe = Path(rerun_cli.__file__).parent / ("rerun.exe" if os.name == "nt" else "rerun")
        if exe.is_file() and os.access(exe, os.X_OK):
            return str(exe)
    except ImportError:
        pass
    return shutil.which("rerun")


def check_mode_here(mode: RecorderMode) -> None:
    """Fail in one line, before the run, if ``mode`` cannot work on this machine: ``spawn``
    without a display or without a viewer binary, ``connect`` with no viewer listening
    (a TCP connection attempt of at most :data:`CONNECT_TIMEOUT`).

    Raises:
        OutputError: with what to do instead.
    """
    if mode.kind == "spawn":
        if not has_display():
            raise OutputError(
                "rerun spawn: no display here (DISPLAY and WAYLAND_DISPLAY are unset); " + _HINT
            )
        if viewer_executable() is None:
            raise OutputError("rerun spawn: no `rerun` viewer executable found; " + _HINT)
    elif mode.kind == "connect":
        assert mode.url is not None
        host, port = url_host_port(mode.url)
        try:
            with socket.create_connection((host, port), timeout=CONNECT_TIMEOUT):
                pass
        except OSError as e:
            reason = "timed out" if isinstance(e, TimeoutError) else (e.strerror or str(e))
            raise OutputError(
                f"rerun connect: no viewer at {host}:{port} ({reason}); start one with "
                f"`rerun --port {port}`, or {_HINT}"
            ) from None


def free_port(preferred: int, host: str = "") -> int:
    """``preferred`` if it can be bound on ``host`` (all interfaces by default), else a
    port the OS picks."""
    for port in (preferred, 0):
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            try:
                s.bind((host, port))
            except OSError:
                continue
            return int(s.getsockname()[1])
    raise OutputError("rerun serve: no free port")


def web_viewer_url(host: str, web_port: int, grpc_url: str) -> str:
    """The address to open in a browser: Rerun's web viewer at ``host:web_port`` reading
    the gRPC stream ``grpc_url``."""
    return f"http://{host}:{web_port}/?url={quote(grpc_url, safe='')}"


# ----------------------------------------------------------------------------------------
# log noise


def quiet_logs(verbose: bool = False, environ: MutableMapping[str, str] | None = None) -> None:
    """Rerun's Rust logs off, its Python logger at ERROR and its Python warnings ignored
    unless ``verbose`` (then Rust's ``warn`` and Python's WARNING). A ``RUST_LOG`` the user set is kept. Rust reads
    ``RUST_LOG`` when rerun is first imported (and the spawned viewer inherits it), so call
    this before ``import rerun``."""
    env = os.environ if environ is None else environ
    if "RUST_LOG" not in env:
        env["RUST_LOG"] = "warn" if verbose else "off"
    logging.getLogger("rerun").setLevel(logging.WARNING if verbose else logging.ERROR)
    if not verbose:  # the SDK's own warnings (with a path into site-packages)
        warnings.filterwarnings("ignore", module=r"rerun(\.|$)")
