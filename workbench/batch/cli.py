"""``avic compare``: the command line of the batch runner."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from avic.batch.driver import run_suite
from avic.batch.executors import available_cpus
from avic.batch.suite import PAPER_SUITE, make_jobs, resolve_suite
from avic.batch.summary import REPORT_HTML
from avic.batch.table import RESULTS_CSV, SUMMARY_MD
from avic.core.errors import AvicError, ConfigError, OutputError, ScenarioError

if TYPE_CHECKING:  # the heavy modules are imported where they are used: `avic --help` stays fast
    pass


# ----------------------------------------------------------------------------------------
# command line


def add_compare_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``compare`` subcommand to an ``add_subparsers()`` object."""
    from avic.helptext import examples_epilog as _examples

    p = subparsers.add_parser(
        "compare",
        help="run a suite of scenarios × controllers (× levels × seeds) in parallel; tables and plots",
        description=cmd_compare.__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=_examples(
            "avic compare                         # the paper suite (48 1-D runs) -> results/compare/",
            "avic compare --suite examples/suite-small.toml -j 2",
            "avic compare --controllers aic,pid_p_anfis_avic --seeds 0,1",
            "avic compare --level arm             # the paper suite on the arm (the arm rule)",
            "avic compare --suite paper-raw       # ... with Table 1's raw gains",
            "avic compare --resume                # after Ctrl-C: runs only what is missing",
            "avic compare --executor ray          # a local Ray instance",
            "avic compare --address ray://head:10001 --out /shared/cmp   # a Ray cluster",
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
    p.add_argument("--executor", default=None, choices=("local", "ray"),
                   help="local process pool (default) or Ray")  # fmt: skip
    p.add_argument("--address", default=None, metavar="ADDR",
                   help="Ray cluster address (implies --executor ray)")  # fmt: skip
    p.add_argument("--resume", action="store_true",
                   help="skip runs already complete in --out (same scenario and version)")  # fmt: skip
    p.add_argument("--out", default="results/compare", help="output folder")
    p.add_argument("--plots", action=argparse.BooleanOptionalAction, default=True,
                   help="overlay plots per scenario in OUT/plots (default: on)")  # fmt: skip
    p.add_argument("--run-plots", action="store_true",
                   help="also each run's force.png and controller.png (slower)")  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="no progress bar or failure lines")
    p.set_defaults(func=cmd_compare)
    return p


def _split(text: str) -> list[str]:
    return [x.strip() for x in text.split(",") if x.strip()]


def cmd_compare(args: argparse.Namespace) -> int:
    """Run a suite of scenarios × controllers (× levels × seeds) on a local process pool or
    Ray, and write OUT/results.csv (one row per run), OUT/summary.md (the paper's Tables 2-7
    where the suite has them), OUT/plots/<scenario>.png and OUT/report.html (tables and
    figures in one file). Ctrl-C stops cleanly; --resume
    continues. Exit status 0, 1 if a run failed, 130 after Ctrl-C."""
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
    jobs = make_jobs(suite)
    executor = args.executor or ("ray" if args.address else "local")
    if args.address and executor != "ray":
        raise AvicError("--address needs --executor ray")
    if args.jobs is not None and args.jobs < 1:
        raise AvicError(f"-j {args.jobs}: expected a positive number")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise OutputError(f"--out {args.out}: exists and is not a folder")
    res = run_suite(jobs, out, workers=args.jobs, executor=executor, address=args.address,
                    resume=args.resume, plots=args.plots, run_plots=args.run_plots,
                    quiet=args.quiet, suite_name=suite.name)  # fmt: skip
    if res.interrupted:
        print(f"compare: interrupted: {len(res.rows)} of {res.total} runs finished "
              f"(in {out / RESULTS_CSV}); run again with --resume to continue", file=sys.stderr)  # fmt: skip
        return 130
    n_plots = len(res.plots)
    plots = f", {n_plots} plot{'s' if n_plots != 1 else ''} in {out / 'plots'}" if n_plots else ""
    print(f"compare: {res.line()} -> {out / RESULTS_CSV}, {out / SUMMARY_MD} "
          f"(and {out / REPORT_HTML}, one file with the figures){plots}")  # fmt: skip
    return 1 if res.count("failed") else 0
