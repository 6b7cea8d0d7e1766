"""Ray without shared storage, on a real two-node cluster started on this machine.

A head node with no CPUs (so no task runs there) and a second node with 2 CPUs, each with
its own temporary folder, started with ``ray start --block`` as children of this process.
Where the system allows it (Linux, CAP_SYS_ADMIN: ``unshare -m``) the second node runs in
its own mount namespace with an empty tmpfs over the folder the driver writes into, so its
workers cannot see the output folder at all; elsewhere the output folder is created only
after the workers started and the visibility probe is skipped. The compare's files must
equal those of the same jobs run in this process: everything reached the driver through
Ray's object store. The cluster is stopped in teardown (its process groups, then any
process left that names its temporary folder or its port), even when a test fails.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from avic import batch

ray = pytest.importorskip("ray")

RAY = str(Path(sys.executable).with_name("ray"))
START_TIMEOUT = 120.0  # [s] both nodes up (seconds on an idle machine; the CI box is shared)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _can_unshare(mount_point: Path) -> bool:
    """Whether a child can get a private mount namespace with a tmpfs over ``mount_point``."""
    if shutil.which("unshare") is None or not sys.platform.startswith("linux"):
        return False
    cmd = ["unshare", "-m", "--propagation", "private", "sh", "-c",
           f"mount -t tmpfs avic-test '{mount_point}' && test ! -e '{mount_point}/probe'"]  # fmt: skip
    (mount_point / "probe").write_text("visible")
    try:
        return subprocess.run(cmd, capture_output=True, timeout=20).returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        return False
    finally:
        (mount_point / "probe").unlink()


def _descendants_and_named(needles: list[str], roots: list[int]) -> list[Any]:
    """Processes whose command line names one of ``needles`` or that descend from one of
    them or from ``roots`` (what our two ``ray start`` left behind)."""
    import psutil

    found: dict[int, Any] = {}
    for p in psutil.process_iter(["pid", "cmdline"]):
        with contextlib.suppress(psutil.Error):
            cmd = " ".join(p.info["cmdline"] or ())
            if p.pid in roots or any(n in cmd for n in needles):
                found[p.pid] = p
    for p in list(found.values()):
        with contextlib.suppress(psutil.Error):
            for c in p.children(recursive=True):
                found[c.pid] = c
    found.pop(os.getpid(), None)
    return list(found.values())


def _stop_cluster(procs: list[subprocess.Popen[bytes]], needles: list[str]) -> None:
    """Stop both nodes: SIGTERM to each ``ray start --block`` process group, then SIGKILL
    to whatever of ours is left (by pid, never by name)."""
    import psutil

    roots = [p.pid for p in procs]
    left = _descendants_and_named(needles, roots)
    for p in procs:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(p.pid, signal.SIGTERM)
    for p in procs:
        with contextlib.suppress(subprocess.TimeoutExpired):
            p.wait(timeout=20)
    left += _descendants_and_named(needles, roots)
    for q in left:
        with contextlib.suppress(psutil.Error):
            q.kill()
    psutil.wait_procs(left, timeout=10)
    for p in procs:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(p.pid, signal.SIGKILL)
        with contextlib.suppress(subprocess.TimeoutExpired):
            p.wait(timeout=5)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    pytest.importorskip("psutil")
    # short paths: Ray's unix sockets live under the temporary folders (108-byte limit)
    base = Path(tempfile.mkdtemp(prefix="avray-", dir="/tmp"))
    driver_dir = tmp_path_factory.mktemp("driver-only")  # the compares write in here
    hidden = _can_unshare(driver_dir)
    port, client_port = _free_port(), _free_port()
    address = f"127.0.0.1:{port}"
    common = ["--block", "--disable-usage-stats", "--node-ip-address", "127.0.0.1"]
    head_cmd = [RAY, "start", "--head", "--port", str(port), "--num-cpus", "0",
                "--temp-dir", str(base / "head"), "--include-dashboard", "false",
                "--ray-client-server-port", str(client_port), *common]  # fmt: skip
    node_cmd = [RAY, "start", "--address", address, "--num-cpus", "2",
                "--temp-dir", str(base / "node"), *common]  # fmt: skip
    if hidden:  # the worker node's view of driver_dir: an empty tmpfs of its own
        node_cmd = ["unshare", "-m", "--propagation", "private", "sh", "-c",
                    f"mount -t tmpfs avic-hidden '{driver_dir}' && exec \"$@\"", "sh",
                    *node_cmd]  # fmt: skip
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}
    procs: list[subprocess.Popen[bytes]] = []
    needles = [str(base), address]
    logs = [open(base / f"{n}.log", "wb") for n in ("head", "node")]  # noqa: SIM115
    try:
        procs.append(subprocess.Popen(head_cmd, stdout=logs[0], stderr=subprocess.STDOUT,
                                      env=env, start_new_session=True))  # fmt: skip
        deadline = time.monotonic() + START_TIMEOUT
        while True:  # the head answers
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", port)) == 0:
                    break
            if procs[0].poll() is not None or time.monotonic() > deadline:
                pytest.fail(f"ray head did not start: {(base / 'head.log').read_text()[-2000:]}")
            time.sleep(0.5)
        procs.append(subprocess.Popen(node_cmd, stdout=logs[1], stderr=subprocess.STDOUT,
                                      env=env, start_new_session=True))  # fmt: skip
        ray.init(address=address, logging_level="ERROR", log_to_driver=False)
        while ray.cluster_resources().get("CPU", 0) < 2:
            if procs[1].poll() is not None or time.monotonic() > deadline:
                pytest.fail(f"ray node did not join: {(base / 'node.log').read_text()[-2000:]}")
            time.sleep(0.5)
        yield {"address": address, "driver_dir": driver_dir, "hidden": hidden, "base": base}
    finally:
        with contextlib.suppress(Exception):
            ray.shutdown()
        _stop_cluster(procs, needles)
        for f in logs:
            f.close()
        shutil.rmtree(base, ignore_errors=True)


def _probe(path: str) -> dict[str, Any]:
    """On a worker: its node, and whether it sees ``path`` and what is in it."""
    p = Path(path)
    return {"node": ray.get_runtime_context().get_node_id(), "exists": p.exists(),
            "entries": sorted(os.listdir(p)) if p.is_dir() else []}  # fmt: skip


def _files(out: Path) -> dict[str, bytes]:
    """Every file of a compare folder but what holds wall times (results.csv, summary.md,
    report.html, metrics.json, the manifests vouching for it): those are compared apart."""
    skip = {"results.csv", "summary.md", "report.html", "metrics.json", "manifest.json",
            "avic-compare.json", ".avic-compare.lock"}  # fmt: skip
    return {p.relative_to(out).as_posix(): p.read_bytes()
            for p in sorted(out.rglob("*")) if p.is_file() and p.name not in skip}  # fmt: skip


def _jobs(tmp: Path) -> list[batch.Job]:
    suite = tmp / "suite.toml"
    suite.write_text('name = "ray2"\nscenarios = ["plane-constant", "force-change-sine"]\n'
                     'controllers = ["aic", "pid_p_anfis_avic"]\nlevels = ["1d"]\n'
                     "paper_ntd = true\n")  # fmt: skip
    return batch.load_suite(suite).jobs()


def test_ray_cluster_without_shared_storage(cluster: dict[str, Any], tmp_path: Path) -> None:
    jobs = _jobs(tmp_path)
    ref = batch.run_suite(jobs, tmp_path / "ref", workers=1)  # this process, plain loop
    out = cluster["driver_dir"] / "cmp"
    out.mkdir()  # after the workers started: they cannot have it from before
    (out / "seen-by-driver").write_text("x")
    remote = ray.remote(num_cpus=1)(_probe)
    probes = ray.get([remote.remote(str(out)) for _ in range(2)])
    assert {p["node"] for p in probes} - {ray.get_runtime_context().get_node_id()}
    if cluster["hidden"]:
        assert all(not p["exists"] for p in probes), probes  # the worker cannot see it
    (out / "seen-by-driver").unlink()

    res = batch.run_suite(jobs, out, executor="ray")
    assert res.count("ok") == len(jobs) == 4
    assert not res.interrupted
    assert ray.is_initialized()  # an instance it did not start is left running
    assert len(res.plots) == 2
    assert _files(out) == _files(tmp_path / "ref")  # traces, scenarios, PNGs: byte for byte
    ref_rows, rows = (batch.read_results_csv(d / "results.csv") for d in (tmp_path / "ref", out))
    drop = ("wall_s",)
    assert [{k: v for k, v in r.items() if k not in drop} for r in rows] == [
        {k: v for k, v in r.items() if k not in drop} for r in ref_rows
    ]
    for job in jobs:  # each run folder verifies as written by the driver
        row, why = batch.jobs.verify_run(job, out)
        assert row is not None, why
    assert len(ref.rows) == 4
    if cluster["hidden"]:  # and the worker still sees nothing of what the driver wrote
        assert not any(p["exists"] for p in ray.get([remote.remote(str(out))]))
