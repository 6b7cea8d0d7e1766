"""The live Rerun ``spawn`` mode against a real receiver: the viewer it starts is a stand-in
script that runs Rerun's own viewer binary (shipped with rerun-sdk) headless, writing what it
receives to a file; the recorder streams a run with ``spawn``; the force samples and the
arm's transforms must arrive (the companion of ``test_connect_streams_to_a_real_receiver``
in tests/test_rerun_modes.py). A display is pretended (``DISPLAY``): nothing opens a window."""

from __future__ import annotations

import contextlib
import os
import signal
import socket
from pathlib import Path

import mujoco
import numpy as np
import pytest
from avic import robot_assets
from avic.envs.observer import RunInfo
from avic.recorder import RerunRecorder
from avic.recorder import modes as rec_modes
from avic.recorder import recorder as rec_module
from rrd import stream_in_chunks, wait_for_rows
from test_recorder import DT, column, make_trace

SPAWN_PORT = 9876  # rerun's spawn default: the recorder does not choose one


@pytest.fixture(scope="module")
def arm_model() -> mujoco.MjModel:
    model, _ = robot_assets.compile_scene()
    return model


def _listening(port: int) -> bool:
    try:
        socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
    except OSError:
        return False
    return True


def test_spawn_streams_to_the_viewer_it_starts(
    tmp_path: Path, arm_model: mujoco.MjModel, monkeypatch: pytest.MonkeyPatch
) -> None:
    real = rec_modes.viewer_executable()
    assert real is not None
    if _listening(SPAWN_PORT):  # spawn would then stream to that viewer, not start ours
        pytest.skip(f"another Rerun viewer listens on {SPAWN_PORT} on this machine")
    got, pid_file, args_file = tmp_path / "received.rrd", tmp_path / "pid", tmp_path / "args"
    stand_in = tmp_path / "viewer"
    stand_in.write_text(
        "#!/bin/sh\n"
        f'echo $$ > "{pid_file}"\n'
        f'echo "$@" > "{args_file}"\n'
        f'RUST_LOG=off exec "{real}" "$@" --save "{got}"\n'
    )
    stand_in.chmod(0o755)
    monkeypatch.setenv("DISPLAY", ":99")
    monkeypatch.setattr(rec_modes, "viewer_executable", lambda: str(stand_in))
    monkeypatch.setattr(rec_module, "viewer_executable", lambda: str(stand_in))
    trace = make_trace(400, arm=True)
    try:
        info = RunInfo(name="live", level="arm", model=arm_model, scenario={}, dt_record=DT)
        want = stream_in_chunks(RerunRecorder("spawn"), info, trace, 400)
        rows = wait_for_rows(got, want)
        n_frames = want["/world/tool"]
        assert pid_file.exists(), "spawn did not start the viewer"
        assert f"--port={SPAWN_PORT}" in args_file.read_text().split()
        assert rows.get("/force/measured") == 400, rows
        assert rows.get("/world/tool") == n_frames
        assert all(rows.get(f"/world/panda_link{i}") == n_frames for i in range(1, 8))
        np.testing.assert_allclose(column(got, "/force/measured", "Scalars:scalars"), trace.f_meas)
    finally:
        if pid_file.exists():  # the viewer is detached from us: stop it
            with contextlib.suppress(ProcessLookupError, ValueError):
                os.kill(int(pid_file.read_text()), signal.SIGTERM)
