"""Safe file input and output (docs/robustness.md).

* Atomic files: write to a temporary file in the same folder, then rename. A crash or
  Ctrl-C during a write leaves either the old file or no file, never half a file.
* Atomic folders: a run folder is written into a staging sibling and published with one
  rename (:func:`staged_dir`), so it is visible complete or not at all; its manifest
  (:func:`write_manifest`, every file's size and SHA-256) is written last and checked by
  every reader (:func:`verify_manifest`).
* Bounded input: :func:`read_input_text` reads only regular files below a size limit
  (never ``/dev/zero`` until memory runs out, never blocking on a FIFO).
* One line per file-system error: :func:`fs_error` turns an ``OSError`` into an
  :class:`~avic.core.errors.AvicError` whose exit status says whose fault it is.

Every temporary name carries ``.avic-tmp-``/``.avic-stage-``/``.avic-old-`` and the pid of
its writer, so :func:`sweep_stale` can remove what a killed process left behind without
touching what a live one is writing.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import shutil
import signal
import socket
import stat
import tempfile
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import IO, Any

from avic.core.errors import AvicError, OutputError, OutputFault, ScenarioError

TMP_TAG = ".avic-tmp-"
STAGE_TAG = ".avic-stage-"
OLD_TAG = ".avic-old-"
MANIFEST = "manifest.json"
MANIFEST_SCHEMA = "avic-manifest/1"
MAX_INPUT_BYTES = 1 << 20  # [bytes] a scenario or suite file; the largest example is 3 kB
STALE_AGE = 24 * 3600.0  # [s] a temporary of another host is swept after this long


def _tag(kind: str) -> str:
    """``.avic-tmp-HOST-PID-`` (a temporary's marker: who wrote it)."""
    host = "".join(c for c in socket.gethostname() if c.isalnum())[:20] or "host"
    return f"{kind}{host}-{os.getpid()}-"


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike[str], mode: str = "w", *,
                sync: bool = True) -> Iterator[IO[Any]]:  # fmt: skip
    """Open a temporary sibling of ``path`` for writing; rename it over ``path`` on success
    (``sync``: fsync'ed first; a file in a staging folder that a manifest vouches for needs
    no fsync: a torn file after a power loss fails the manifest's check)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name[:80]}{_tag(TMP_TAG)}", dir=path.parent)
    os.fchmod(fd, _umask_mode())  # mkstemp makes 0600; give the file the usual mode
    binary = "b" in mode
    try:
        f: IO[Any]
        with os.fdopen(fd, "wb") if binary else os.fdopen(fd, "w", encoding="utf-8") as f:
            yield f
            f.flush()
            if sync:
                os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_text(path: str | os.PathLike[str], text: str, *, sync: bool = True) -> None:
    """Write ``text`` to ``path`` atomically (``sync``: see :func:`atomic_open`)."""
    with atomic_open(path, sync=sync) as f:
        f.write(text)


def write_json(path: str | os.PathLike[str], data: Any, *, sync: bool = True) -> None:
    """Write ``data`` as indented JSON atomically (NaN is written as null)."""
    write_text(path, json.dumps(_nan_to_none(data), indent=2, sort_keys=False) + "\n", sync=sync)


def write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (:func:`write_with`: a temporary, then a
    rename; a PNG, a run's file that a worker returned as bytes)."""

    def writer(tmp: str) -> None:
        Path(tmp).write_bytes(data)

    write_with(path, writer)


def write_with(path: str | os.PathLike[str], writer: Callable[[str], None]) -> None:
    """Let ``writer(tmp_path)`` write a file by name, then rename it to ``path``.

    For libraries that insist on a file name (matplotlib's ``savefig``, pyarrow).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(
        prefix=f".{path.stem[:80]}{_tag(TMP_TAG)}", suffix=path.suffix, dir=path.parent
    )
    os.fchmod(fd, _umask_mode())
    os.close(fd)
    try:
        writer(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def _umask_mode() -> int:
    """0o666 less the process umask: the mode ``open()`` would give a new file."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def _nan_to_none(x: Any) -> Any:
    if isinstance(x, float) and x != x:
        return None
    if isinstance(x, dict):
        return {k: _nan_to_none(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_nan_to_none(v) for v in x]
    return x


# ----------------------------------------------------------------------------------------
# errors


USER_ERRNOS = frozenset({errno.EACCES, errno.EPERM, errno.EROFS, errno.ENAMETOOLONG,
                         errno.ENOTDIR, errno.EISDIR, errno.EEXIST, errno.ENOENT,
                         errno.ELOOP, errno.EINVAL, errno.ENOTEMPTY, errno.EXDEV})  # fmt: skip
"""File-system errors that follow from the path the user chose (exit status 2); every
other one (ENOSPC, EDQUOT, EIO, EMFILE, ...) is the environment's (exit status 1)."""


def fs_error(
    err: OSError, path: str | os.PathLike[str] | None = None, doing: str = ""
) -> AvicError:
    """One-line error for a failed file-system call: the path, what was being done, why."""
    where = str(path if path is not None else (err.filename or ""))
    if len(where) > 120:  # a 300-character name: enough of it to recognise
        where = f"{where[:60]}…{where[-40:]}"
    reason = err.strerror or type(err).__name__
    if err.errno == errno.ENAMETOOLONG:
        reason += " (a folder or file name is limited to 255 bytes)"
    elif err.errno in (errno.EROFS,):
        reason += " (choose a writable --out)"
    elif err.errno in (errno.ENOSPC, errno.EDQUOT):
        reason += " (free some space or choose another --out)"
    text = ": ".join(x for x in (where, doing, reason) if x)
    if err.errno in USER_ERRNOS:
        return OutputError(text)
    return OutputFault(text)


# ----------------------------------------------------------------------------------------
# bounded input


def read_input_text(path: str | os.PathLike[str], *, what: str = "scenario file",
                    limit: int = MAX_INPUT_BYTES) -> str:  # fmt: skip
    """The UTF-8 text of a regular file of at most ``limit`` bytes.

    Raises :class:`ScenarioError` (one line) for a missing file, a folder, a device, a FIFO
    or a socket, a file above the limit, unreadable or non-UTF-8 content. Opens with
    ``O_NONBLOCK`` so that a FIFO is refused instead of waiting for a writer.
    """
    p = Path(path)
    try:
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise ScenarioError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise ScenarioError(f"{p}: is a folder, not a {what}") from None
    except OSError as e:
        raise ScenarioError(f"{p}: cannot read it ({e.strerror})") from None
    try:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise ScenarioError(f"{p}: is a folder, not a {what}")
        if not stat.S_ISREG(st.st_mode):
            kind = ("a FIFO" if stat.S_ISFIFO(st.st_mode) else
                    "a socket" if stat.S_ISSOCK(st.st_mode) else "a device")  # fmt: skip
            raise ScenarioError(f"{p}: is {kind}, not a regular file; a {what} must be a file")
        if st.st_size > limit:
            raise ScenarioError(f"{p}: {st.st_size} bytes; a {what} may have at most {limit} bytes")
        chunks = []
        size = 0
        while True:  # the size may grow while reading: never read past the limit
            b = os.read(fd, limit + 1 - size)
            if not b:
                break
            chunks.append(b)
            size += len(b)
            if size > limit:
                raise ScenarioError(
                    f"{p}: more than {limit} bytes; a {what} may have at most {limit} bytes"
                )
    except OSError as e:
        raise ScenarioError(f"{p}: cannot read it ({e.strerror})") from None
    finally:
        os.close(fd)
    try:
        return b"".join(chunks).decode("utf-8")
    except UnicodeDecodeError as e:
        raise ScenarioError(f"{p}: not UTF-8 text (byte {e.start})") from None


# ----------------------------------------------------------------------------------------
# output folders


def ensure_writable_dir(path: str | os.PathLike[str], *, what: str = "--out") -> Path:
    """Create folder ``path`` (and its parents) and prove it writable by writing, syncing
    and removing a small file in it; any failure is one line (:func:`fs_error`)."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise OutputError(f"{what} {p}: exists and is not a folder")
    created: list[Path] = []  # the folders made here, deepest first: removed on failure
    q = p
    while not q.exists() and not q.is_symlink() and q != q.parent:
        created.append(q)
        q = q.parent

    def undo() -> None:
        for d in created:
            with contextlib.suppress(OSError):
                d.rmdir()

    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        undo()
        raise fs_error(e, p, f"{what}: cannot create the folder") from None
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".probe{_tag(TMP_TAG)}", dir=p)
    except OSError as e:
        undo()
        raise fs_error(e, p, f"{what}: cannot write into the folder") from None
    try:
        try:
            os.write(fd, b"\0" * 4096)
            os.fsync(fd)
        finally:
            os.close(fd)
    except OSError as e:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        undo()
        raise fs_error(e, p, f"{what}: cannot write into the folder") from None
    with contextlib.suppress(OSError):
        os.unlink(tmp)
    return p


@contextlib.contextmanager
def staged_dir(dest: str | os.PathLike[str]) -> Iterator[Path]:
    """A staging folder beside ``dest``; on success it replaces ``dest`` with one rename.

    If ``dest`` exists (an earlier run's folder) it is first renamed aside and removed
    after the new folder is in place: a reader sees the old folder, then (for the moment
    between two renames) none, then the new one, never a mixture. On any error or
    interrupt the staging folder is removed and ``dest`` is left as it was.
    """
    dest = Path(dest)
    parent = dest.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        stage = Path(tempfile.mkdtemp(prefix=f".{dest.name[:80]}{_tag(STAGE_TAG)}", dir=parent))
    except OSError as e:
        raise fs_error(e, parent, "cannot create a staging folder") from None
    try:
        os.chmod(stage, 0o777 & ~_umask())
        yield stage
        publish_dir(stage, dest)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise


@contextlib.contextmanager
def signals_deferred() -> Iterator[None]:
    """Hold SIGINT and SIGTERM for the block: one that arrives is delivered, to the handler
    that was in place, when the block ends (only the main thread can install handlers;
    elsewhere the block runs as it is)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[int] = []

    def hold(signum: int, frame: object) -> None:
        pending.append(signum)

    old = {s: signal.signal(s, hold) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        if pending:
            signal.raise_signal(pending[0])


def publish_dir(stage: Path, dest: Path) -> None:
    """Move the complete folder ``stage`` to ``dest`` (replacing a previous ``dest``); an
    interrupt between the two renames waits for the second (the earlier folder never
    vanishes)."""
    with signals_deferred():
        _publish_dir(stage, dest)


def _publish_dir(stage: Path, dest: Path) -> None:
    old: Path | None = None
    try:
        if dest.is_symlink() or dest.exists():
            if not dest.is_dir() or dest.is_symlink():
                raise OutputError(f"{dest}: exists and is not a folder")
            try:
                dest.rmdir()  # an empty folder (created to prove --out writable)
            except OSError:
                old = dest.with_name(f".{dest.name[:80]}{_tag(OLD_TAG)}{os.urandom(4).hex()}")
                os.rename(dest, old)
        os.rename(stage, dest)
    except OSError as e:
        if old is not None and not dest.exists():
            with contextlib.suppress(OSError):
                os.rename(old, dest)
        raise fs_error(e, dest, "cannot publish the folder") from None
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _writer_gone(name: str, tag: str, mtime: float) -> bool:
    """Whether the process that wrote temporary ``name`` (``...TAG HOST-PID-...``) is gone."""
    rest = name.split(tag, 1)[1]
    parts = rest.split("-", 2)
    if len(parts) < 2:
        return time.time() - mtime > STALE_AGE
    host, pid = parts[0], parts[1]
    me = "".join(c for c in socket.gethostname() if c.isalnum())[:20] or "host"
    if host != me or not pid.isdigit():
        return time.time() - mtime > STALE_AGE
    if int(pid) == os.getpid():
        return False
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return True
    except OSError:
        return False
    return False


def sweep_stale(folders: Sequence[str | os.PathLike[str]]) -> list[Path]:
    """Remove temporary files and staging folders left in ``folders`` by killed writers
    (never those of a live process); return what was removed."""
    removed = []
    for folder in folders:
        try:
            entries = list(os.scandir(folder))
        except OSError:
            continue
        for ent in entries:
            for tag in (TMP_TAG, STAGE_TAG, OLD_TAG):
                if tag in ent.name:
                    try:
                        mtime = ent.stat(follow_symlinks=False).st_mtime
                    except OSError:
                        break
                    if _writer_gone(ent.name, tag, mtime):
                        p = Path(ent.path)
                        if ent.is_dir(follow_symlinks=False):
                            shutil.rmtree(p, ignore_errors=True)
                        else:
                            with contextlib.suppress(OSError):
                                p.unlink()
                        removed.append(p)
                    break
    return removed


# ----------------------------------------------------------------------------------------
# manifests


def file_digest(path: str | os.PathLike[str]) -> tuple[int, str]:
    """(size [bytes], SHA-256 hex) of a file."""
    h = hashlib.sha256()
    size = 0
    with open(path, "rb") as f:
        while chunk := f.read(1 << 20):
            h.update(chunk)
            size += len(chunk)
    return size, h.hexdigest()


def write_manifest(folder: str | os.PathLike[str], files: Sequence[str | os.PathLike[str]],
                   *, sync: bool = True, **meta: Any) -> Path:  # fmt: skip
    """Write ``folder/manifest.json``: ``meta`` and the size and SHA-256 of each of
    ``files`` (paths inside ``folder``). Write it last: it vouches for the others
    (``sync``: see :func:`atomic_open`)."""
    folder = Path(folder)
    entries = {}
    for f in files:
        p = Path(f)
        rel = (p if not p.is_absolute() else p.relative_to(folder)).as_posix()
        size, sha = file_digest(folder / rel)
        entries[rel] = {"size": size, "sha256": sha}
    path = folder / MANIFEST
    write_json(path, {"schema": MANIFEST_SCHEMA, **meta, "files": entries}, sync=sync)
    return path


def read_manifest(folder: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The manifest of ``folder``, or None if it has none or it is not ours."""
    try:
        text = read_input_text(Path(folder) / MANIFEST, what="manifest", limit=MAX_INPUT_BYTES)
        data = json.loads(text)
    except (AvicError, ValueError, RecursionError):
        return None
    if not isinstance(data, dict) or data.get("schema") != MANIFEST_SCHEMA:
        return None
    if not isinstance(data.get("files"), dict):
        return None
    return data


def verify_manifest(folder: str | os.PathLike[str], *, hashes: bool = True) -> str:
    """Why ``folder`` is not a complete, untouched folder ("" if it is): no manifest, a
    listed file missing or of another size or (``hashes``) another SHA-256."""
    folder = Path(folder)
    man = read_manifest(folder)
    if man is None:
        return "no valid manifest.json"
    for rel, ent in man["files"].items():
        if not isinstance(ent, dict) or rel.startswith("/") or ".." in rel.split("/"):
            return f"bad manifest entry {rel!r}"
        p = folder / rel
        try:
            size = p.stat().st_size
        except OSError:
            return f"{rel} is missing"
        if size != ent.get("size"):
            return f"{rel} has {size} bytes, the manifest says {ent.get('size')}"
        if hashes:
            try:
                _, sha = file_digest(p)
            except OSError as e:
                return f"{rel} cannot be read ({e.strerror})"
            if sha != ent.get("sha256"):
                return f"{rel} differs from the manifest (SHA-256)"
    return ""
