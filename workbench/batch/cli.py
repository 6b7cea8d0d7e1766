"""``avic compare``: the command line of the batch runner."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from avic.batch.driver import run_suite
from avic.batch.executors import available_cpus
from avic.batch.suite import PAPER_RAW_SUITE, PAPER_SUITE, make_jobs, resolve_suite
from avic.batch.summary import REPORT_HTML
from avic.batch.table import RESULTS_CSV, SUMMARY_MD
from avic.core.errors import AvicError, ConfigError, EnvironmentFault, OutputError, ScenarioError
from avic.helptext import plural

if TYPE_CHECKING:  # the heavy modules are imported where they are used: `avic --help` stays fast
    pass


# ----------------------------------------------------------------------------------------
# command line


def add_compare_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``compare`` subcommand to an ``add_subparsers()`` object."""

    from avic.helptext import parser_kwargs

    p = subparsers.add_parser(
        "compare",
        help="run a suite of scenarios × controllers (× levels × seeds) in parallel; tables and plots",
        **parser_kwargs(
            cmd_compare.__doc__,
            "avic compare                  # the paper suite, 48 runs: results/compare/paper-1d",
            "avic compare --level arm -j 2 # the same on the arm: results/compare/paper-arm",
            "avic compare --suite examples/suite-small.toml -j 2",
            "avic compare --controllers aic,pid_p_anfis_avic --seeds 0,1",
            "avic compare --level arm      # the paper suite on the arm (the arm rule)",
            "avic compare --suite paper-raw   # ... with Table 1's raw gains",
            "avic compare --resume         # after Ctrl-C: runs only what is missing or bad",
            "avic compare --out /tmp/c --force   # write over what /tmp/c holds",
            "avic compare --executor ray   # a local Ray instance",
            "avic compare --address ray://head:10001   # a Ray cluster (no shared storage needed)",
        ),
    )
    p.add_argument("--suite", default=PAPER_SUITE, metavar="paper|paper-raw|FILE",
                   help="built-in suite 'paper' (default; on --level arm each controller is "
                        "mapped by the arm's rule, docs/arm.md), 'paper-raw' (the paper suite "
                        "on the arm with Table 1's gains as published) or a suite TOML file")  # fmt: skip
    p.add_argument("--controllers", default=None, metavar="A,B,...",
                   help="controller kinds for every scenario (aic, avic, impedance, pid_p_avic, "
                        "pid_p_anfis_avic; `avic list`)")  # fmt: skip
    p.add_argument("--level", default=None, metavar="1d|arm", help="run every job on this level")
    p.add_argument("--seeds", default=None, metavar="0,1,...", help="seeds for every scenario")
    p.add_argument("-j", "--jobs", type=int, default=None, metavar="N",
                   help=f"worker processes (default: every CPU, {available_cpus()} here); "
                        "1 runs in this process")  # fmt: skip
    p.add_argument("--executor", default=None, choices=("local", "ray", "lockstep"),
                   help="local process pool (default), Ray, or lockstep (the arm runs of a "
                   "scene stepped together in this process; docs/lockstep.md)")  # fmt: skip
    p.add_argument("--address", default=None, metavar="ADDR",
                   help="Ray cluster address (implies --executor ray)")  # fmt: skip
    p.add_argument("--resume", action="store_true",
                   help="reuse the runs in --out whose files verify (manifest, hashes, "
                        "scenario, controller, seed, status); recompute the rest")  # fmt: skip
    p.add_argument("--out", default="",
                   help="output folder (default: results/compare/SUITE-LEVEL, plus -DIGEST "
                        "with --controllers or --seeds)")  # fmt: skip
    p.add_argument("--force", action="store_true",
                   help="write into an --out that holds another compare or is not an avic "
                        "results folder")  # fmt: skip
    p.add_argument("--plots", action=argparse.BooleanOptionalAction, default=True,
                   help="overlay plots per scenario in OUT/plots (default: on)")  # fmt: skip
    p.add_argument("--run-plots", action="store_true",
                   help="also each run's force.png and controller.png (slower)")  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="no progress bar or failure lines")
    p.set_defaults(func=cmd_compare)
    return p


def default_compare_dir(suite: Any, args: argparse.Namespace) -> Path:
    """``results/compare/<suite>-<level>``, plus ``-<digest>`` of ``--controllers`` and
    ``--seeds`` when given: another suite, level or subset gets its own folder."""
    import hashlib
    import re

    levels = sorted({lvl for lvl in suite.levels} or {s.level for s in suite.scenarios})
    name = re.sub(r"[^A-Za-z0-9._-]+", "_", suite.name).strip(".") or "suite"
    name += "-" + ("-".join(levels) if len(levels) <= 2 else "mixed")
    picks = [f"controllers={args.controllers}" if args.controllers is not None else "",
             f"seeds={args.seeds}" if args.seeds is not None else ""]  # fmt: skip
    blob = "\n".join(" ".join(x.split()) for x in picks if x)
    if blob:
        name += "-" + hashlib.sha256(blob.encode()).hexdigest()[:8]
    return Path("results") / "compare" / name


def _check_compare_out(out: Path, identity: str, *, resume: bool, force: bool) -> None:
    """Refuse an ``--out`` that holds another compare (unless --resume or --force) or that
    is not an avic compare folder (unless --force)."""
    import json
    import os

    from avic.core.io import read_input_text
    from avic.runner import COMPARE_MARKER, folder_kind

    kind = folder_kind(out)
    if kind == "file":
        raise OutputError(f"--out {out}: exists and is not a folder")
    if kind in ("missing", "empty") or force:
        return
    if kind == "compare":
        try:
            marker = json.loads(read_input_text(out / COMPARE_MARKER, what="marker"))
        except (AvicError, ValueError):
            marker = {}
        if resume or (isinstance(marker, dict) and marker.get("identity") == identity):
            return
        what = (
            f"suite {marker.get('suite', '?')!r}, {marker.get('jobs', '?')} jobs"
            if isinstance(marker, dict)
            else "?"
        )
        raise OutputError(
            f"--out {out}: holds the results of another compare ({what}); pass --resume to "
            "reuse what matches, --force to write over it, or choose another --out"
        )
    try:
        entries = sorted(os.listdir(out))
    except OSError:
        entries = []
    shown = ", ".join(entries[:3]) + (", ..." if len(entries) > 3 else "")
    what = "not an avic results folder" if kind == "foreign" else f"an avic {kind} folder"
    raise OutputError(
        f"--out {out}: {what} (it holds {shown}); pass --force to write into it or choose "
        "another --out"
    )


BLAS_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")
"""Set to 1 by ``avic compare`` unless the user set them (its runs use one BLAS thread)."""

RAY_CONNECT_TIMEOUT = 4.0  # [s] to open a TCP connection to the head
RAY_PROBE_TIMEOUT = 20.0  # [s] for a probe process to connect with ray.init (both: < 30 s)
_PROBE = """
import logging, sys
import ray
kw = {"logging_level": logging.ERROR, "log_to_driver": False}
if not sys.argv[1].startswith("ray://"):
    kw["include_dashboard"] = False
ray.init(address=sys.argv[1], **kw)
print(int(ray.cluster_resources().get("CPU", 0)))
"""


def _since_start() -> float:
    """Seconds since this process started (Linux: /proc/self/stat; elsewhere 0)."""
    import os

    try:
        with open("/proc/self/stat") as f:
            start = int(f.read().rsplit(")", 1)[1].split()[19])  # field 22: start time
        with open("/proc/uptime") as f:
            up = float(f.read().split()[0])
        return max(0.0, up - start / os.sysconf("SC_CLK_TCK"))
    except (OSError, ValueError, IndexError):
        return 0.0


def check_ray_address(address: str, timeout: float = RAY_CONNECT_TIMEOUT,
                      probe_timeout: float | None = RAY_PROBE_TIMEOUT) -> None:  # fmt: skip
    """Refuse a Ray address that does not answer, in one line and in less than 30 s
    (``ray.init`` alone retries for minutes): a TCP connection within ``timeout`` seconds,
    then a probe process that must connect with ``ray.init`` within ``probe_timeout``
    (``None``: no probe). ``auto`` and ``local`` are left to Ray."""
    import re
    import socket

    if address in ("auto", "local"):
        return
    m = re.fullmatch(r"(?:ray://)?\[?([^\]\s/]+?)\]?:(\d{1,5})/?", address.strip())
    if not m:
        raise AvicError(f"--address {address!r}: expected HOST:PORT or ray://HOST:PORT")
    host, port = m.group(1), int(m.group(2))
    if not 0 < port < 65536:
        raise AvicError(f"--address {address}: port {port} is out of range; allowed [1, 65535]")
    try:
        with socket.create_connection((host, port), timeout=timeout):
            pass
    except TimeoutError:
        raise EnvironmentFault(
            f"--address {address}: the Ray head does not answer (no reply within "
            f"{timeout:g} s); check the address and that the cluster is up"
        ) from None
    except OSError as e:
        raise EnvironmentFault(
            f"--address {address}: cannot reach the Ray head ({e.strerror or e}); check the "
            "address and that the cluster is up"
        ) from None
    if probe_timeout is None:
        return
    import subprocess

    # the whole command within 30 s: what the start-up and the suite took comes off the probe
    probe_timeout = max(5.0, min(probe_timeout, 27.0 - _since_start()))
    try:
        p = subprocess.run([sys.executable, "-c", _PROBE, address], capture_output=True,
                           text=True, timeout=probe_timeout)  # fmt: skip
    except subprocess.TimeoutExpired:
        raise EnvironmentFault(
            f"--address {address}: the Ray head does not answer (ray.init did not connect "
            f"within {probe_timeout:g} s); check the address and that the cluster is up"
        ) from None
    if p.returncode != 0:
        last = (p.stderr.strip().splitlines() or ["no message"])[-1]
        raise EnvironmentFault(f"--address {address}: cannot connect to Ray ({last[:200]})")


def _split(text: str) -> list[str]:
    return [x.strip() for x in text.split(",") if x.strip()]


def cmd_compare(args: argparse.Namespace) -> int:
    """Run a suite of scenarios × controllers (× levels × seeds) on a local process pool or
    Ray, and write OUT/results.csv (one row per run), OUT/summary.md (the paper's Tables 2-7
    where the suite has them), OUT/plots/<scenario>.png and OUT/report.html (tables and
    figures in one file). Ctrl-C stops cleanly; --resume
    continues. Exit status 0, 1 if a run failed, 130 after Ctrl-C."""
    import os

    from avic.batch.executors import fork_is_safe

    # a compare renders nothing with MuJoCo: no OpenGL binding imported with it (glfw,
    # cffi: 0.05 s of every process's start-up); a user's own choice stays
    os.environ.setdefault("MUJOCO_GL", "disable")
    # one BLAS/OpenMP thread from the start, as the runs have (executors._one_blas_thread):
    # numpy is not imported yet, so OpenBLAS starts no pool; with one, the suite's imports
    # and checks spun a second thread (0.35 s of CPU, 0.08 s of wall) on the core the
    # workers or other processes need. A user's own choice stays.
    for var in BLAS_THREAD_VARS:
        os.environ.setdefault(var, "1")
    kind = args.executor or ("ray" if args.address else "local")
    many = (args.jobs or available_cpus()) > 1
    if many and kind in ("local", "lockstep"):
        # the pool's fork server imports what the workers need while this process imports
        # and checks the suite (the levels: --level, a built-in suite's, else both). The
        # plots beside a local pool forked from this process (plots_apart) go to one plot
        # process forked now, before this process imports anything heavy: it imports only
        # the plot modules, on the core this process leaves idle while it imports and
        # checks, and holds nothing else (no fork server of its own stays behind). The
        # lockstep executor's plot pool comes from a fork server of the plot modules.
        from avic.batch.driver import plots_apart
        from avic.batch.executors import (
            PLOT_WORKER_PRELOAD,
            prestart_plot_process,
            start_forkserver,
            worker_preload,
        )

        builtin = {PAPER_SUITE: {"1d"}, PAPER_RAW_SUITE: {"arm"}}
        levels = {args.level} if args.level else builtin.get(args.suite, {"1d", "arm"})
        if kind == "local" and not fork_is_safe():
            start_forkserver(worker_preload(levels, args.plots or args.run_plots))
        elif args.plots and kind == "lockstep":
            start_forkserver(PLOT_WORKER_PRELOAD)
        elif args.plots and plots_apart(kind, args.run_plots) and not args.resume:
            # (--resume reads traces, which imports pyarrow: the pool's workers may then
            # come from a fork server, which must import what they need; the driver
            # decides once it has verified the runs)
            prestart_plot_process()
    try:
        return _compare(args)
    finally:
        from avic.batch.executors import discard_plot_process

        discard_plot_process()  # started above, and not taken by the compare


def _compare(args: argparse.Namespace) -> int:
    import os

    try:
        suite = resolve_suite(args.suite)
        seeds = None
        if args.seeds is not None:
            try:
                seeds = [int(s) for s in _split(args.seeds)]
            except ValueError:
                raise ConfigError(f"expected integers, got {args.seeds!r}", field="seeds") from None
        suite = suite.override(
            controllers=_split(args.controllers) if args.controllers is not None else None,
            level=args.level,
            seeds=seeds,
        )
    except ConfigError as e:
        raise ScenarioError(f"--{e}") from None
    executor = args.executor or ("ray" if args.address else "local")
    if args.address and executor != "ray":
        raise AvicError("--address needs --executor ray")
    if args.jobs is not None and args.jobs < 1:
        raise AvicError(f"-j {args.jobs}: expected a positive number")
    jobs = make_jobs(suite)
    from avic.batch.driver import job_identity

    identity = job_identity(jobs)
    out = Path(args.out) if args.out else default_compare_dir(suite, args)
    _check_compare_out(out, identity, resume=args.resume, force=args.force)
    if executor == "ray" and args.address:
        check_ray_address(args.address)
    import time

    from avic.batch.executors import timeline_event

    if os.environ.get("AVIC_BATCH_TIMELINE"):  # start-up: imports, the suite and its checks
        now = time.time()
        timeline_event("driver", "prepare", now - _since_start(), now, time.process_time())
    import gc

    # what is held now (the modules, the suite) lives to the end: full collections during
    # the runs and plots in this process skip it (one cost 0.24 s; docs/batch.md)
    gc.freeze()
    try:
        res = run_suite(jobs, out, workers=args.jobs, executor=executor, address=args.address,
                        resume=args.resume, plots=args.plots, run_plots=args.run_plots,
                        quiet=args.quiet, suite_name=suite.name, identity=identity)  # fmt: skip
    finally:
        gc.unfreeze()
    if res.interrupted:
        print(f"compare: interrupted: {len(res.rows)} of {plural(res.total, 'run')} finished "
              f"(in {out / RESULTS_CSV}); run again with --resume to continue", file=sys.stderr)  # fmt: skip
        return 130
    n_plots = len(res.plots)
    plots = f", {plural(n_plots, 'plot')} in {out / 'plots'}" if n_plots else ""
    print(f"compare: {res.line()} -> {out / RESULTS_CSV}, {out / SUMMARY_MD} "
          f"(and {out / REPORT_HTML}, one file with the figures){plots}")  # fmt: skip
    # every file is closed and in place, the pools are shut down: the console script may
    # end without the interpreter's teardown (avic.cli.exit_now); Ray's exit hooks must run
    args.exit_now = "ray" not in sys.modules
    return 1 if res.count("failed") else 0
