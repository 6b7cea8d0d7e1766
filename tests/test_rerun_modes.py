"""The Rerun modes on a machine as it is: no display (spawn says what to do), no viewer
(connect fails in one line), a real receiver (connect delivers the samples and the arm's
transforms), ``serve`` answering on its port until Ctrl-C, ``save`` saying what it wrote."""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import time
import urllib.request
import warnings
from pathlib import Path

import mujoco
import numpy as np
import pytest
from avic import robot_assets
from avic.cli import main
from avic.core.errors import OutputError
from avic.envs.observer import RunInfo
from avic.recorder import RerunRecorder
from avic.recorder.modes import CONNECT_TIMEOUT, has_display, parse_mode, viewer_executable
from rrd import stream_in_chunks, wait_for_rows
from test_recorder import DT, column, make_trace


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def no_display(monkeypatch: pytest.MonkeyPatch) -> None:
    for var in ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setattr(sys, "platform", "linux")


def test_display_detection() -> None:
    assert not has_display({}, "linux")
    assert has_display({"DISPLAY": ":0"}, "linux")
    assert has_display({"WAYLAND_DISPLAY": "wayland-0"}, "linux")
    assert has_display({}, "darwin")
    assert has_display({}, "win32")


def test_spawn_without_display_says_what_to_do(no_display: None) -> None:
    with pytest.raises(OutputError) as e:
        RerunRecorder("spawn")
    msg = str(e.value)
    assert "\n" not in msg
    assert "no display" in msg
    assert "save=FILE.rrd" in msg
    assert "serve" in msg


def test_cli_spawn_without_display_is_one_line(no_display: None, tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    rc = main(["run", "plane-constant", "--rerun", "spawn", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1
    assert "save=FILE.rrd" in err
    assert not (tmp_path / "o" / "metrics.json").exists()  # failed before the run


def test_connect_without_viewer_fails_in_one_line() -> None:
    port = _free_port()  # nothing listens there
    assert CONNECT_TIMEOUT < 2.0
    with pytest.raises(OutputError) as e:
        RerunRecorder(f"connect=127.0.0.1:{port}")
    msg = str(e.value)
    assert "\n" not in msg
    assert f"127.0.0.1:{port}" in msg
    assert "save=" in msg


def test_log_noise_off_unless_verbose() -> None:
    from avic.recorder.modes import quiet_logs

    with warnings.catch_warnings():  # quiet_logs adds a filter: keep it in here
        env: dict[str, str] = {}
        quiet_logs(verbose=False, environ=env)
        assert env["RUST_LOG"] == "off"
        env = {}
        quiet_logs(verbose=True, environ=env)
        assert env["RUST_LOG"] == "warn"
        env = {"RUST_LOG": "debug"}  # the user's choice stays
        quiet_logs(verbose=False, environ=env)
        assert env["RUST_LOG"] == "debug"


def test_serve_mode_parses() -> None:
    assert parse_mode("serve").kind == "serve"
    assert parse_mode("serve").port == 0
    assert parse_mode("serve=9100").port == 9100
    assert parse_mode("serve").live


@pytest.fixture(scope="module")
def arm_model() -> mujoco.MjModel:
    model, _ = robot_assets.compile_scene()
    return model


@pytest.mark.filterwarnings("ignore:RRD file has no footer")  # the receiver is still writing
def test_connect_streams_to_a_real_receiver(tmp_path: Path, arm_model: mujoco.MjModel) -> None:
    """A real receiver: Rerun's own viewer binary (shipped with rerun-sdk) as a headless gRPC
    server writing what it receives to a file; the recorder streams a run with ``connect``;
    the force samples and the arm's transforms must arrive."""
    exe = viewer_executable()
    assert exe is not None
    port = _free_port()
    got = tmp_path / "received.rrd"
    env = {**os.environ, "RUST_LOG": "off"}
    proc = subprocess.Popen([exe, "--port", str(port), "--save", str(got)], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        while True:  # wait until it listens
            try:
                socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
                break
            except OSError:
                assert time.monotonic() < deadline, "the receiver did not start"
                time.sleep(0.1)
        trace = make_trace(400, arm=True)
        info = RunInfo(name="live", level="arm", model=arm_model, scenario={}, dt_record=DT)
        want = stream_in_chunks(RerunRecorder(f"connect=127.0.0.1:{port}"), info, trace, 400)
        rows = wait_for_rows(got, want)
        n_frames = want["/world/tool"]
        assert rows.get("/force/measured") == 400, rows
        assert rows.get("/world/tool") == n_frames
        assert all(rows.get(f"/world/panda_link{i}") == n_frames for i in range(1, 8))
        np.testing.assert_allclose(column(got, "/force/measured", "Scalars:scalars"), trace.f_meas)
    finally:
        proc.terminate()
        proc.wait(timeout=30)


def test_save_says_path_and_size(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rrd = tmp_path / "run.rrd"
    assert main(["run", "plane-constant", "--set", "duration=0.2", "--rerun", f"save={rrd}",
                 "--out", str(tmp_path / "o"), "--no-plots"]) == 0  # fmt: skip
    out = capsys.readouterr()
    m = re.search(r"rerun: wrote (\S+) \(([0-9.]+) (kB|MB)\)", out.out)
    assert m is not None, out.out
    assert Path(m.group(1)) == rrd
    size = float(m.group(2)) * (1e3 if m.group(3) == "kB" else 1e6)
    assert size == pytest.approx(rrd.stat().st_size, rel=0.06, abs=600)  # rounded to kB / 0.1 MB
    assert "WARN" not in out.err
    assert "INFO" not in out.err


def test_serve_answers_on_its_port_until_ctrl_c(tmp_path: Path) -> None:
    port = _free_port()
    code = "import sys; from avic.cli import main; sys.exit(main(sys.argv[1:]))"
    proc = subprocess.Popen(
        [sys.executable, "-c", code, "run", "plane-constant", "--set", "duration=0.2",
         "--rerun", f"serve={port}", "--out", str(tmp_path / "o"), "--no-plots"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert proc.stdout is not None
        url = ""
        deadline = time.monotonic() + 120
        for line in proc.stdout:
            if line.startswith("rerun: serving"):
                url = line.split()[2]
                break
            assert time.monotonic() < deadline
        assert url.startswith(f"http://127.0.0.1:{port}/?url=rerun%2Bhttp")
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10) as r:
            assert r.status == 200
            assert b"rerun" in r.read().lower()
        grpc_port = int(re.search(r"%3A(\d+)%2Fproxy", url).group(1))  # type: ignore[union-attr]
        socket.create_connection(("127.0.0.1", grpc_port), timeout=5).close()
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=60) == 0
        assert "Traceback" not in (proc.stderr.read() if proc.stderr else "")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
