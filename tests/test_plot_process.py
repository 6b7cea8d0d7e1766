"""The plot process (batch/executors.PlotProcess): the overlay plots beside a job pool forked
from the driver. Each case runs in a fresh interpreter, as ``avic compare`` does (a fork
from the test process, which has threads by then, would not be the real case)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="forks, reads /proc")

_HEAD = """
import json, os, signal, sys, time
from pathlib import Path
from avic.batch import executors as E
from avic.batch.summary import OverlayPlot

def bad_plot(name):  # its trace does not exist: drawing it raises
    return OverlayPlot("s", "1d", name, (("pid", "runs/none"),))

def collect(p, timeout=60.0):
    done, t0 = [], time.monotonic()
    while p.plots_in_flight() and time.monotonic() - t0 < timeout:
        p.poll(0.2)
        done += p.plots_done()
    return done + p.plots_done()
"""


def _run(body: str, tmp_path: Path) -> dict:
    proc = subprocess.run([sys.executable, "-c", _HEAD + body, str(tmp_path)],
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.splitlines()[-1])


def _gone(pid: int) -> bool:
    """No such process, or a zombie (ended, not yet reaped by whoever adopted it)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return True
    return stat.rsplit(")", 1)[1].split()[0] in ("Z", "X")


def test_a_plot_that_raises_comes_back_as_its_error_and_the_next_is_drawn(
    tmp_path: Path,
) -> None:
    """A plot whose trace is missing returns its exception (the driver then draws it
    itself and says why); the process goes on with the next; close() ends it."""
    res = _run("""
p = E.take_plot_process(Path(sys.argv[1]))
for k in range(3):
    p.submit_plot(k, bad_plot(f"p{k}"))
done = collect(p)
p.close()
print(json.dumps({"done": [[k, type(e).__name__, str(e)] for k, e in done],
                  "alive": p._proc.is_alive(), "code": p._proc.exitcode}))
""", tmp_path)  # fmt: skip
    assert [k for k, _, _ in res["done"]] == [0, 1, 2]
    for _, kind, msg in res["done"]:
        assert "runs/none" in msg, (kind, msg)
    assert not res["alive"]
    assert res["code"] == 0


def test_cancel_pending_drops_what_was_not_sent(tmp_path: Path) -> None:
    """Of 6 plots submitted at once, the process is sent PLOTS_IN_FLIGHT; cancel_pending
    drops the other 4 (they never come back); the two sent are drawn."""
    res = _run("""
p = E.take_plot_process(Path(sys.argv[1]))
for k in range(6):
    p.submit_plot(k, bad_plot(f"p{k}"))
before = sorted(p.plots_in_flight())
p.cancel_pending()
after = sorted(p.plots_in_flight())
done = collect(p)
p.close()
print(json.dumps({"before": before, "after": after, "done": sorted(k for k, _ in done),
                  "n": E.PLOTS_IN_FLIGHT}))
""", tmp_path)  # fmt: skip
    assert res["n"] == 2
    assert res["before"] == [0, 1, 2, 3, 4, 5]
    assert res["after"] == [0, 1]
    assert res["done"] == [0, 1]


def test_a_killed_plot_process_fails_its_plots_instead_of_hanging(tmp_path: Path) -> None:
    """SIGKILL the process: the plots sent and those waiting come back as "the plot worker
    died" (the driver draws them), and so does one submitted afterwards."""
    res = _run("""
p = E.take_plot_process(Path(sys.argv[1]))
os.kill(p.pid, signal.SIGKILL)
p._proc.join(10)
for k in range(3):
    p.submit_plot(k, bad_plot(f"p{k}"))
done = collect(p, 20.0)
p.submit_plot(3, bad_plot("late"))
done += p.plots_done()
p.close()
print(json.dumps({"done": sorted([k, str(e)] for k, e in done)}))
""", tmp_path)  # fmt: skip
    assert res["done"] == [[k, "the plot worker died"] for k in range(4)]


def test_the_plot_process_ends_with_the_driver_though_a_later_child_lives(
    tmp_path: Path,
) -> None:
    """The driver dies without closing it while a process it forked afterwards (as it forks
    its job workers) still runs: the plot process sees the end of its pipe and ends (the
    later child does not hold the driver's end open), and leaves no orphan."""
    res = _run("""
p = E.prestart_plot_process()
assert p is not None
child = os.fork()
if child == 0:
    null = os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, 1), os.dup2(null, 2)  # (the test reads our output to its end)
    time.sleep(60)
    os._exit(0)
print(json.dumps({"plotter": p.pid, "child": child}), flush=True)
os._exit(0)  # no close(): the driver is gone
""", tmp_path)  # fmt: skip
    try:
        t0 = time.monotonic()
        while not _gone(res["plotter"]) and time.monotonic() - t0 < 30.0:
            time.sleep(0.05)
        assert _gone(res["plotter"]), "the plot process outlived its driver"
        assert not _gone(res["child"])  # (the case is real: the later child still lives)
    finally:
        os.kill(res["child"], signal.SIGKILL)
