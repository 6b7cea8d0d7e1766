"""Safe file input and output (``avic.core.io``, docs/robustness.md), function by function.

The end-to-end cases (a Ctrl-C during a compare, a full disk, a FIFO as a scenario file)
are in tests/test_robustness.py and tests/test_batch.py; here each rule of the module's
docstring is checked on its own, with the expected outcome stated by hand: what is on disk
after a failed write, which errors are the user's (exit status 2) and which the
environment's (1), which temporaries a sweep may remove.
"""

from __future__ import annotations

import errno
import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from avic.core import io
from avic.core.errors import OutputError, OutputFault, ScenarioError


def _leftovers(folder: Path) -> list[str]:
    """Names in ``folder`` that carry one of the module's temporary tags."""
    tags = (io.TMP_TAG, io.STAGE_TAG, io.OLD_TAG)
    return sorted(p.name for p in folder.iterdir() if any(t in p.name for t in tags))


def _dead_pid() -> int:
    """The pid of a process that has exited (reaped)."""
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def _raises(kind, fn, *args, **kwargs):
    """The exception of type ``kind`` that ``fn(*args, **kwargs)`` raises."""
    with pytest.raises(kind) as e:
        fn(*args, **kwargs)
    return e.value


def _interrupted_in(cm, body, exc: BaseException) -> None:
    """Enter the context manager ``cm``, run ``body`` on what it yields, then raise ``exc``
    inside it (a crash or a Ctrl-C in the middle of a write)."""
    with cm as value:
        body(value)
        raise exc


def _failing(err: OSError):
    """A stand-in for an os function that fails with ``err``."""

    def fail(*args, **kwargs):
        raise err

    return fail


def _host() -> str:
    return "".join(c for c in socket.gethostname() if c.isalnum())[:20] or "host"


# ----------------------------------------------------------------------------------------
# atomic files


def test_atomic_write_replaces_the_file_whole_and_leaves_no_temporary(tmp_path):
    f = tmp_path / "a.txt"
    io.write_text(f, "old")
    io.write_text(f, "new text")
    assert f.read_text() == "new text"
    assert _leftovers(tmp_path) == []


def test_a_failed_write_keeps_the_old_file_and_removes_its_temporary(tmp_path):
    f = tmp_path / "a.txt"
    io.write_text(f, "old")
    with pytest.raises(RuntimeError):
        _interrupted_in(io.atomic_open(f), lambda h: h.write("half of the new"), RuntimeError())
    assert f.read_text() == "old"
    assert _leftovers(tmp_path) == []
    # a KeyboardInterrupt (Ctrl-C) too, and a file that did not exist stays absent
    g = tmp_path / "b.txt"
    with pytest.raises(KeyboardInterrupt):
        _interrupted_in(io.atomic_open(g), lambda h: h.write("x"), KeyboardInterrupt())
    assert not g.exists()
    assert _leftovers(tmp_path) == []


def test_the_temporary_is_a_tagged_sibling_of_the_target(tmp_path):
    f = tmp_path / "sub" / "c.json"  # the parent is created
    with io.atomic_open(f) as h:
        names = os.listdir(f.parent)
        h.write("{}")
    assert len(names) == 1
    assert names[0].startswith(".c.json" + io.TMP_TAG + _host() + f"-{os.getpid()}-")
    assert os.listdir(f.parent) == ["c.json"]


@pytest.mark.parametrize(("umask", "mode"), [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_a_written_file_has_the_mode_open_would_give(tmp_path, umask, mode):
    old = os.umask(umask)
    try:
        io.write_text(tmp_path / "t.txt", "x")
        io.write_with(tmp_path / "w.bin", lambda p: Path(p).write_bytes(b"x"))
    finally:
        os.umask(old)
    assert (tmp_path / "t.txt").stat().st_mode & 0o777 == mode
    assert (tmp_path / "w.bin").stat().st_mode & 0o777 == mode


def test_sync_fsyncs_the_file_unless_asked_not_to(tmp_path, monkeypatch):
    calls = []
    real = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (calls.append(fd), real(fd))[1])
    io.write_text(tmp_path / "a", "x")
    assert len(calls) == 1
    io.write_text(tmp_path / "b", "x", sync=False)
    io.write_json(tmp_path / "c", {}, sync=False)
    assert len(calls) == 1


def test_write_json_writes_nan_as_null_at_any_depth(tmp_path):
    f = tmp_path / "m.json"
    io.write_json(f, {"a": math.nan, "b": [1.0, math.nan, (2, math.nan)], "c": {"d": math.nan},
                      "e": math.inf, "f": "nan"})  # fmt: skip
    text = f.read_text()
    assert text.endswith("}\n")
    assert '\n  "a": null' in text  # indented by 2
    assert json.loads(text) == {"a": None, "b": [1.0, None, [2, None]], "c": {"d": None},
                                "e": math.inf, "f": "nan"}  # fmt: skip


def test_write_with_hands_the_writer_a_name_with_the_targets_suffix(tmp_path):
    seen = []

    def writer(p: str) -> None:
        seen.append(Path(p))
        Path(p).write_bytes(b"png")

    f = tmp_path / "plots" / "fig.png"
    io.write_with(f, writer)
    assert f.read_bytes() == b"png"
    assert seen[0].parent == f.parent
    assert seen[0].suffix == ".png"  # matplotlib and pyarrow pick the format from it
    assert io.TMP_TAG in seen[0].name
    assert _leftovers(f.parent) == []


def test_write_bytes_replaces_the_file_by_a_rename(tmp_path):
    """The bytes exactly (a PNG's, not text: no newline or encoding touched), a new folder
    made, an older file replaced by a rename (its inode is not written into), no temporary
    left."""
    f = tmp_path / "plots" / "fig.png"
    data = bytes(range(256)) + b"\r\n\x00"
    io.write_bytes(f, data)
    assert f.read_bytes() == data
    old_inode = f.stat().st_ino
    io.write_bytes(f, b"second")
    assert f.read_bytes() == b"second"
    assert f.stat().st_ino != old_inode
    assert _leftovers(f.parent) == []


def test_a_failed_write_with_keeps_the_old_file(tmp_path):
    f = tmp_path / "fig.png"
    f.write_bytes(b"old")

    def writer(p: str) -> None:
        Path(p).write_bytes(b"half")
        raise OSError(errno.ENOSPC, "No space left on device")

    with pytest.raises(OSError, match="No space"):
        io.write_with(f, writer)
    assert f.read_bytes() == b"old"
    assert _leftovers(tmp_path) == []


# ----------------------------------------------------------------------------------------
# one line per file-system error, and whose fault it is


@pytest.mark.parametrize(
    ("code", "kind", "note"),
    [
        (errno.EACCES, OutputError, ""),
        (errno.EROFS, OutputError, " (choose a writable --out)"),
        (errno.ENAMETOOLONG, OutputError, " (a folder or file name is limited to 255 bytes)"),
        (errno.ENOTDIR, OutputError, ""),
        (errno.ENOSPC, OutputFault, " (free some space or choose another --out)"),
        (errno.EDQUOT, OutputFault, " (free some space or choose another --out)"),
        (errno.EIO, OutputFault, ""),
        (errno.EMFILE, OutputFault, ""),
    ],
)
def test_fs_error_says_where_what_and_why_and_whose_fault(code, kind, note):
    e = io.fs_error(OSError(code, os.strerror(code)), "/out/runs", "cannot write")
    assert type(e) is kind
    assert str(e) == f"/out/runs: cannot write: {os.strerror(code)}{note}"
    assert e.exit_code == (2 if kind is OutputError else 1)


def test_fs_error_shortens_a_long_path_and_falls_back_to_the_errors_own():
    long = "/x/" + "a" * 300
    e = io.fs_error(OSError(errno.EACCES, "Permission denied"), long)
    assert str(e) == f"{long[:60]}…{long[-40:]}: Permission denied"
    e = io.fs_error(OSError(errno.EIO, "Input/output error", "/dev/sdz"))
    assert str(e) == "/dev/sdz: Input/output error"  # the path the OSError carries
    e = io.fs_error(OSError(), None, "publishing")
    assert str(e) == "publishing: OSError"  # neither path nor strerror


# ----------------------------------------------------------------------------------------
# bounded input


def test_read_input_text_reads_a_file_up_to_its_limit(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text("ü" * 5)  # 10 bytes
    assert io.read_input_text(f, limit=10) == "ü" * 5
    e = _raises(ScenarioError, io.read_input_text, f, limit=9)
    assert str(e) == f"{f}: 10 bytes; a scenario file may have at most 9 bytes"


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda p: None, "{p}: no such file"),
        (lambda p: p.mkdir(), "{p}: is a folder, not a suite file"),
        (lambda p: os.mkfifo(p), "{p}: is a FIFO, not a regular file; a suite file must be a file"),
        (lambda p: p.write_bytes(b"ok\xff\xfe"), "{p}: not UTF-8 text (byte 2)"),
    ],
)
def test_read_input_text_refuses_what_is_not_a_small_text_file(tmp_path, make, message):
    p = tmp_path / "in.toml"
    make(p)
    t0 = time.monotonic()
    e = _raises(ScenarioError, io.read_input_text, p, what="suite file")
    assert str(e) == message.format(p=p)
    assert time.monotonic() - t0 < 5.0  # a FIFO without a writer does not block


def test_read_input_text_refuses_a_device():
    e = _raises(ScenarioError, io.read_input_text, "/dev/zero")
    assert str(e) == "/dev/zero: is a device, not a regular file; a scenario file must be a file"


# ----------------------------------------------------------------------------------------
# output folders


def test_ensure_writable_dir_creates_the_folders_and_leaves_no_probe(tmp_path):
    d = tmp_path / "a" / "b" / "c"
    assert io.ensure_writable_dir(d) == d
    assert d.is_dir()
    assert list(d.iterdir()) == []


def test_ensure_writable_dir_refuses_a_file_and_undoes_what_it_created(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    e = _raises(OutputError, io.ensure_writable_dir, f, what="--out")
    assert str(e) == f"--out {f}: exists and is not a folder"
    # below a file: mkdir fails (ENOTDIR, the user's); nothing is left created
    e = _raises(OutputError, io.ensure_writable_dir, f / "sub" / "deeper")
    assert str(e).startswith(f"{f / 'sub' / 'deeper'}: --out: cannot create the folder: ")
    assert sorted(os.listdir(tmp_path)) == ["file"]


def test_staged_dir_publishes_a_complete_folder_over_the_old_one(tmp_path):
    dest = tmp_path / "run"
    dest.mkdir()
    (dest / "old.txt").write_text("old")
    with io.staged_dir(dest) as stage:
        assert stage.parent == tmp_path
        assert io.STAGE_TAG in stage.name
        (stage / "new.txt").write_text("new")
        assert (dest / "old.txt").exists()  # the old folder stays until the end
    assert os.listdir(dest) == ["new.txt"]
    assert _leftovers(tmp_path) == []  # the stage renamed, the old folder removed


def test_a_failed_staged_dir_leaves_the_old_folder_as_it_was(tmp_path):
    dest = tmp_path / "run"
    dest.mkdir()
    (dest / "old.txt").write_text("old")
    with pytest.raises(KeyboardInterrupt):
        _interrupted_in(
            io.staged_dir(dest), lambda s: (s / "new.txt").write_text("half"), KeyboardInterrupt()
        )
    assert os.listdir(dest) == ["old.txt"]
    assert _leftovers(tmp_path) == []
    # into an empty folder (made to prove --out writable): replaced without an old copy
    empty = tmp_path / "empty"
    empty.mkdir()
    with io.staged_dir(empty) as stage:
        (stage / "x").write_text("x")
    assert os.listdir(empty) == ["x"]


def test_staged_dir_refuses_to_replace_a_file(tmp_path):
    dest = tmp_path / "run"
    dest.write_text("a file")

    def publish() -> None:
        with io.staged_dir(dest) as stage:
            (stage / "x").write_text("x")

    e = _raises(OutputError, publish)  # found when the stage is published
    assert str(e) == f"{dest}: exists and is not a folder"
    assert dest.read_text() == "a file"
    assert _leftovers(tmp_path) == []


def test_signals_deferred_delivers_a_ctrl_c_after_the_block():
    done = []

    def block() -> None:
        with io.signals_deferred():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
            done.append("the block went on")
        done.append("not reached")

    # Python's own Ctrl-C handler in place (an earlier test or library may leave another)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            block()
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored
    finally:
        signal.signal(signal.SIGINT, previous)
    assert done == ["the block went on"]


# ----------------------------------------------------------------------------------------
# sweeping what killed writers left


def test_sweep_stale_removes_only_what_a_gone_writer_left(tmp_path):
    host, dead = _host(), _dead_pid()
    dead_tmp = tmp_path / f".a.txt{io.TMP_TAG}{host}-{dead}-xyz"
    dead_stage = tmp_path / f".run{io.STAGE_TAG}{host}-{dead}-abc"
    dead_old = tmp_path / f".run{io.OLD_TAG}{host}-{dead}-0123"
    live_tmp = tmp_path / f".b.txt{io.TMP_TAG}{host}-{os.getpid()}-xyz"
    # alive: a child of ours (not our parent: a mutated signal number would reach it)
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    child_tmp = tmp_path / f".c.txt{io.TMP_TAG}{host}-{child.pid}-xyz"
    other_new = tmp_path / f".d.txt{io.TMP_TAG}otherhost-{dead}-xyz"
    other_old = tmp_path / f".e.txt{io.TMP_TAG}otherhost-{dead}-xyz"
    plain = tmp_path / "results.csv"
    for p in (dead_tmp, live_tmp, child_tmp, other_new, other_old, plain):
        p.write_text("x")
    for d in (dead_stage, dead_old):
        d.mkdir()
        (d / "trace.parquet").write_text("x")
    day = 24 * 3600.0
    os.utime(other_old, (time.time() - day - 60, time.time() - day - 60))
    os.utime(other_new, (time.time() - day + 600, time.time() - day + 600))
    try:
        removed = io.sweep_stale([tmp_path, tmp_path / "missing"])
    finally:
        child.kill()
        child.wait()
    assert sorted(p.name for p in removed) == sorted(
        p.name for p in (dead_tmp, dead_stage, dead_old, other_old)
    )
    assert sorted(os.listdir(tmp_path)) == sorted(
        p.name for p in (live_tmp, child_tmp, other_new, plain)
    )


def test_an_unparsable_tag_is_swept_only_when_old(tmp_path):
    new = tmp_path / f"x{io.TMP_TAG}nodash"
    old = tmp_path / f"y{io.TMP_TAG}nodash"
    for p in (new, old):
        p.write_text("x")
    os.utime(old, (time.time() - 2 * 24 * 3600.0,) * 2)
    assert [p.name for p in io.sweep_stale([tmp_path])] == [old.name]


# ----------------------------------------------------------------------------------------
# manifests


def _folder(tmp_path: Path) -> Path:
    d = tmp_path / "run"
    (d / "sub").mkdir(parents=True)
    (d / "trace.parquet").write_bytes(b"0123456789")
    (d / "sub" / "metrics.json").write_text("{}")
    io.write_manifest(d, ["trace.parquet", d / "sub" / "metrics.json"], kind="run", seed=3)
    return d


def test_a_manifest_lists_each_files_size_and_sha256(tmp_path):
    d = _folder(tmp_path)
    man = io.read_manifest(d)
    assert man is not None
    assert (man["schema"], man["kind"], man["seed"]) == ("avic-manifest/1", "run", 3)
    assert man["files"] == {
        "trace.parquet": {
            "size": 10,
            "sha256": "84d89877f0d4041efb6bf91a16f0248f2fd573e6af05c19f96bedb9f882f7882",
        },
        "sub/metrics.json": {
            "size": 2,
            "sha256": "44136fa355b3678a1146ad16f7e8649e94fb4fc21fe77e8310c060f61caaff8a",
        },
    }  # fmt: skip  (sha256sum of b"0123456789" and b"{}")
    assert io.verify_manifest(d) == ""


@pytest.mark.parametrize(
    ("damage", "why"),
    [
        (lambda d: (d / "trace.parquet").write_bytes(b"0123456780"),
         "trace.parquet differs from the manifest (SHA-256)"),
        (lambda d: (d / "trace.parquet").write_bytes(b"012345"),
         "trace.parquet has 6 bytes, the manifest says 10"),
        (lambda d: (d / "sub" / "metrics.json").unlink(), "sub/metrics.json is missing"),
        (lambda d: (d / "manifest.json").unlink(), "no valid manifest.json"),
        (lambda d: (d / "manifest.json").write_text("{not json"), "no valid manifest.json"),
        (lambda d: (d / "manifest.json").write_text('{"schema": "other/1", "files": {}}'),
         "no valid manifest.json"),
        (lambda d: (d / "manifest.json").write_text('{"schema": "avic-manifest/1", "files": []}'),
         "no valid manifest.json"),
        (lambda d: (d / "manifest.json").write_text(
            '{"schema": "avic-manifest/1", "files": {"../x": {"size": 1}}}'),
         "bad manifest entry '../x'"),
        (lambda d: (d / "manifest.json").write_text(
            '{"schema": "avic-manifest/1", "files": {"/etc/passwd": {"size": 1}}}'),
         "bad manifest entry '/etc/passwd'"),
    ],
)  # fmt: skip
def test_verify_manifest_says_what_is_wrong(tmp_path, damage, why):
    d = _folder(tmp_path)
    damage(d)
    assert io.verify_manifest(d) == why


def test_verify_manifest_without_hashes_checks_sizes_only(tmp_path):
    d = _folder(tmp_path)
    (d / "trace.parquet").write_bytes(b"0123456780")  # same size, other bytes
    assert io.verify_manifest(d, hashes=False) == ""
    (d / "trace.parquet").write_bytes(b"01234567801")
    assert io.verify_manifest(d, hashes=False) == "trace.parquet has 11 bytes, the manifest says 10"


# ----------------------------------------------------------------------------------------
# the failure paths, with the failure injected (this suite runs as root: no EACCES)


def test_a_failed_probe_undoes_the_folders_it_created_and_says_whose_fault(tmp_path, monkeypatch):
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "keep.txt").write_text("x")
    target = tmp_path / "a" / "b" / "c"

    def no_space(fd, data):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "write", no_space)
    e = _raises(OutputFault, io.ensure_writable_dir, target, what="--out")
    assert str(e) == (f"{target}: --out: cannot write into the folder: No space left on device "
                      "(free some space or choose another --out)")  # fmt: skip
    assert e.exit_code == 1
    monkeypatch.undo()
    assert sorted(os.listdir(tmp_path / "a")) == ["keep.txt"]  # b and c removed, a kept


def test_a_folder_that_cannot_take_a_file_is_the_users_mistake(tmp_path, monkeypatch):
    import tempfile

    def denied(*args, **kwargs):
        raise PermissionError(errno.EACCES, "Permission denied")

    monkeypatch.setattr(tempfile, "mkstemp", denied)
    target = tmp_path / "new"
    e = _raises(OutputError, io.ensure_writable_dir, target, what="--out")
    assert type(e) is OutputError
    assert str(e) == f"{target}: --out: cannot write into the folder: Permission denied"
    assert not target.exists()  # created, then undone


def test_an_existing_folder_is_proved_writable_again(tmp_path):
    d = tmp_path / "out"
    assert io.ensure_writable_dir(d) == d
    (d / "results.csv").write_text("x")
    assert io.ensure_writable_dir(d) == d
    assert os.listdir(d) == ["results.csv"]


def _publish_failing(dest: Path, monkeypatch) -> OutputError:
    """Publish a staged folder onto ``dest`` while renaming the stage fails (EXDEV: another
    device); the error it raises."""
    real = os.rename

    def rename(src, dst):
        if io.STAGE_TAG in os.fspath(src):
            raise OSError(errno.EXDEV, "Invalid cross-device link")
        real(src, dst)  # the old folder aside and back

    def publish() -> None:
        with io.staged_dir(dest) as stage:
            (stage / "new.txt").write_text("new")

    with monkeypatch.context() as m:
        m.setattr(os, "rename", rename)
        return _raises(OutputError, publish)


def test_a_failed_publish_puts_the_old_folder_back(tmp_path, monkeypatch):
    dest = tmp_path / "run"
    dest.mkdir()
    (dest / "old.txt").write_text("old")
    e = _publish_failing(dest, monkeypatch)
    assert str(e) == f"{dest}: cannot publish the folder: Invalid cross-device link"
    assert os.listdir(dest) == ["old.txt"]
    assert _leftovers(tmp_path) == []


def test_a_writer_that_removed_its_own_temporary_keeps_its_error(tmp_path):
    def writer(p: str) -> None:
        os.unlink(p)
        raise ValueError("the writer's own error")

    with pytest.raises(ValueError, match="the writer's own error"):
        io.write_with(tmp_path / "deep" / "er" / "x.parquet", writer)  # parents created


def test_json_keeps_the_order_of_its_keys_and_is_synced(tmp_path, monkeypatch):
    calls = []
    real = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (calls.append(fd), real(fd))[1])
    io.write_json(tmp_path / "m.json", {"b": 1, "a": 2, "c": {"z": 0, "y": 1}})
    text = (tmp_path / "m.json").read_text()
    assert text.index('"b"') < text.index('"a"') < text.index('"c"')
    assert text.index('"z"') < text.index('"y"')
    assert len(calls) == 1
    d = tmp_path / "run"
    d.mkdir()
    (d / "f").write_text("x")
    io.write_manifest(d, ["f"])
    assert len(calls) == 2  # a manifest is synced by default ...
    io.write_manifest(d, ["f"], sync=False)
    assert len(calls) == 2  # ... unless its folder is staged (docs/robustness.md)


def test_read_input_text_reads_in_pieces_and_stops_at_the_limit(tmp_path, monkeypatch):
    """A file can grow while it is read and /proc files say size 0: the limit holds on what
    was read, whatever each read returns."""
    f = tmp_path / "s.toml"
    f.write_text("key = 'välue'\n")  # 15 bytes
    real = os.read
    monkeypatch.setattr(os, "read", lambda fd, n: real(fd, min(n, 4)))  # 4 bytes a read
    assert io.read_input_text(f, limit=15) == "key = 'välue'\n"
    e = _raises(ScenarioError, io.read_input_text, "/proc/self/maps", limit=100)
    assert (
        str(e) == "/proc/self/maps: more than 100 bytes; a scenario file may have at most 100 bytes"
    )


def test_read_input_text_refuses_a_socket(tmp_path):
    path = tmp_path / "s.sock"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        sock.bind(str(path))
        e = _raises(ScenarioError, io.read_input_text, path)
    finally:
        sock.close()
    assert str(e) in (  # Linux refuses to open a socket (ENXIO) before it can be classified
        f"{path}: is a socket, not a regular file; a scenario file must be a file",
        f"{path}: cannot read it (No such device or address)",
    )


def test_file_digest_of_a_file_larger_than_its_read_size(tmp_path):
    import hashlib

    f = tmp_path / "big.bin"
    data = os.urandom(1 << 20) * 2 + b"tail"  # 2 MiB and 4 bytes: three reads of 1 MiB
    f.write_bytes(data)
    assert io.file_digest(f) == (len(data), hashlib.sha256(data).hexdigest())


def test_fs_error_shortens_from_121_characters():
    at = "/" + "a" * 119  # 120 characters: as it is
    assert str(io.fs_error(OSError(errno.EIO, "I/O error"), at)) == f"{at}: I/O error"
    over = at + "b"
    assert str(io.fs_error(OSError(errno.EIO, "I/O error"), over)) == (
        f"{over[:60]}…{over[-40:]}: I/O error"
    )


@pytest.mark.parametrize(
    ("hostname", "tag_host"),
    [("ci-runner-0123.example.internal", "cirunner0123example"), ("---", "host"), ("", "host")],
)
def test_temporaries_carry_the_host_and_a_sweep_recognises_it(tmp_path, monkeypatch, hostname,
                                                             tag_host):  # fmt: skip
    tag_host = ("".join(c for c in hostname if c.isalnum()) or "host")[:20]
    monkeypatch.setattr(socket, "gethostname", lambda: hostname)
    with io.atomic_open(tmp_path / "a.txt") as h:
        (name,) = os.listdir(tmp_path)
        h.write("x")
    assert name.startswith(f".a.txt{io.TMP_TAG}{tag_host}-{os.getpid()}-")
    dead = _dead_pid()
    mine = tmp_path / f".b{io.TMP_TAG}{tag_host}-{dead}-x"  # this host's, its writer gone
    bare = tmp_path / f".c{io.TMP_TAG}{tag_host}-{dead}"  # no random part after the pid
    for p in (mine, bare):
        p.write_text("x")
    assert sorted(p.name for p in io.sweep_stale([tmp_path])) == sorted([mine.name, bare.name])


def test_a_sweep_takes_tagged_links_for_what_they_are(tmp_path):
    host, dead = _host(), _dead_pid()
    target = tmp_path / "precious"
    target.mkdir()
    (target / "data").write_text("x")
    link = tmp_path / f".run{io.STAGE_TAG}{host}-{dead}-abc"
    link.symlink_to(target, target_is_directory=True)
    dangling = tmp_path / f".f{io.TMP_TAG}{host}-{dead}-abc"
    dangling.symlink_to(tmp_path / "nowhere")
    removed = io.sweep_stale([tmp_path / "missing", tmp_path])  # a missing folder first
    assert sorted(p.name for p in removed) == sorted([link.name, dangling.name])
    assert os.listdir(tmp_path) == ["precious"]
    assert os.listdir(target) == ["data"]  # the link went, not what it pointed to


def test_a_live_writers_temporary_is_kept_and_its_writer_left_alone(tmp_path, monkeypatch):
    host = _host()
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        f = tmp_path / f".a{io.TMP_TAG}{host}-{child.pid}-x"
        f.write_text("x")
        assert io.sweep_stale([tmp_path]) == []
        time.sleep(0.1)
        assert child.poll() is None  # probed with signal 0, not signalled
        real = os.kill

        def not_permitted(pid, sig):  # another user's process: EPERM, so it exists
            if pid == child.pid:
                raise PermissionError(errno.EPERM, "Operation not permitted")
            real(pid, sig)

        monkeypatch.setattr(os, "kill", not_permitted)
        assert io.sweep_stale([tmp_path]) == []
        assert f.exists()
        monkeypatch.undo()
    finally:
        child.kill()
        child.wait()


def test_a_failed_first_publish_is_one_error_and_leaves_nothing(tmp_path, monkeypatch):
    dest = tmp_path / "new-run"  # nothing there yet: no old folder to put back
    e = _publish_failing(dest, monkeypatch)
    assert str(e) == f"{dest}: cannot publish the folder: Invalid cross-device link"
    assert os.listdir(tmp_path) == []


def test_a_failed_probe_keeps_the_empty_folders_that_were_there(tmp_path, monkeypatch):
    empty = tmp_path / "empty"  # exists and is empty: not this call's to remove
    empty.mkdir()
    monkeypatch.setattr(os, "write", _failing(OSError(errno.EIO, "I/O error")))
    e = _raises(OutputFault, io.ensure_writable_dir, empty / "b" / "c")
    assert str(e) == f"{empty / 'b' / 'c'}: --out: cannot write into the folder: I/O error"
    monkeypatch.undo()
    assert empty.is_dir()
    assert os.listdir(empty) == []


def test_the_probe_is_a_tagged_file_in_the_folder_itself(tmp_path, monkeypatch):
    import tempfile

    seen = []
    real = tempfile.mkstemp

    def spy(*args, **kwargs):
        seen.append(kwargs)
        return real(*args, **kwargs)

    monkeypatch.setattr(tempfile, "mkstemp", spy)
    d = tmp_path / "out"
    io.ensure_writable_dir(d)
    assert len(seen) == 1
    assert Path(seen[0]["dir"]) == d  # this folder is proved writable, not /tmp
    assert io.TMP_TAG in seen[0]["prefix"]  # a killed process's probe is swept


def test_a_read_error_is_one_line(tmp_path, monkeypatch):
    f = tmp_path / "s.toml"
    f.write_text("x = 1\n")
    monkeypatch.setattr(os, "read", _failing(OSError(errno.EIO, "Input/output error")))
    e = _raises(ScenarioError, io.read_input_text, f)
    assert str(e) == f"{f}: cannot read it (Input/output error)"
