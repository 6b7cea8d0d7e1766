"""The ``avic`` command line.

Every user mistake is an :class:`avic.core.errors.AvicError`; it is printed as one line and the
command exits with status 2 (1 when the environment is at fault: a full disk, an
unreachable cluster). A file-system error is one line too; anything else is a bug and keeps
its traceback. Argument errors are one line with "did you mean" (:mod:`avic.helptext`).
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import os
import signal
import sys
import textwrap
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from types import FrameType

from avic import __version__
from avic.core.errors import AvicError, ConfigError, EnvironmentFault, OutputError, ScenarioError
from avic.helptext import OneLineParser, clean, examples_epilog, parser_kwargs


def _out_dir(path: str) -> Path:
    from avic.core.io import ensure_writable_dir

    return ensure_writable_dir(Path(path))


# ----------------------------------------------------------------------------------------
# commands


def _blame(field: str, message: str, args: argparse.Namespace) -> str:
    """Where a refused field came from: the ``--set`` that set it, else the scenario."""
    for item in reversed(getattr(args, "set", None) or []):
        key = item.split("=", 1)[0].strip()
        if (field == key or field.startswith((key + ".", key + "[")) or key.startswith(field + ".")
                or (key and key in message)):  # fmt: skip
            return f"--set {item.strip()}"
    src = args.scenario
    if getattr(args, "controller", "") and field.startswith("controller"):
        src += f" with --controller {args.controller}"
    if getattr(args, "level", ""):
        src += f" at --level {args.level}"
    return src


def _scenario_from_args(args: argparse.Namespace):
    """The scenario named on the command line with --controller, --level and --set
    applied, then checked as a run of it would check it (errors name the file or --set)."""
    from avic.scenario import apply_sets, preflight, resolve

    scn = resolve(args.scenario, check=False)
    try:
        if args.controller:
            scn = scn.with_controller(args.controller)
        if args.level == "arm":  # a 1-D scenario gets its controller mapped by the arm's rule
            from avic.envs.arm.defaults import arm_scenario

            scn = arm_scenario(scn)
        elif args.level:
            scn = scn.with_level(args.level)
    except ConfigError as e:
        flag = "--controller" if e.field == "controller" else "--level"
        raise ScenarioError(f"{flag}: {str(e).split(': ', 1)[-1]}") from None
    if args.set:
        scn = apply_sets(scn, args.set, check=False)
    try:
        preflight(scn)
    except ConfigError as e:
        raise ScenarioError(f"{_blame(e.field, str(e), args)}: {e}") from None
    return scn


def default_run_dir(scn, sets: Sequence[str]) -> Path:
    """``results/runs/<scenario>__<controller>__<level>[__set-<digest>]``: what was run, so
    that another controller, level or set of ``--set`` overrides gets its own folder."""
    name = f"{scn.name}__{scn.controller.KIND}__{scn.level}"
    if sets:
        blob = "\n".join(sorted(" ".join(s.split()) for s in sets))
        name += f"__set-{hashlib.sha256(blob.encode()).hexdigest()[:8]}"
    return Path("results") / "runs" / name


def _check_run_out(out: Path, scn, *, explicit: bool, force: bool) -> bool:
    """Refuse an ``--out`` that holds something else; return whether to write in place
    (an existing folder that is not ours, with --force)."""
    from avic.runner import folder_kind, run_identity

    kind = folder_kind(out)
    if kind == "file":
        raise OutputError(f"--out {out}: exists and is not a folder")
    if kind in ("missing", "empty"):
        return False
    if kind == "run":
        ident = run_identity(out)
        if not explicit or force or ident.get("key") == scn.key():
            return False
        what = " · ".join(str(ident.get(k, "?")) for k in ("scenario", "controller", "level"))
        raise OutputError(
            f"--out {out}: holds another run ({what}); pass --force to replace it or choose "
            "another --out"
        )
    if force:
        return True
    what = "not an avic run folder" if kind == "foreign" else f"an avic {kind} folder"
    try:
        entries = sorted(os.listdir(out))
    except OSError:
        entries = []
    shown = ", ".join(entries[:3]) + (", ..." if len(entries) > 3 else "")
    raise OutputError(
        f"--out {out}: {what} (it holds {shown}); pass --force to write into it or choose "
        "another --out"
    )


def cmd_run(args: argparse.Namespace) -> int:
    """Run one scenario (a built-in name or a TOML file) headless; write the trace
    (Parquet), metrics.json, the resolved scenario and plots into one folder, which
    appears complete or not at all; print a summary. Exit status 0, 1 if the run stopped
    early (a safety stop, divergence)."""
    from avic.core.io import ensure_writable_dir
    from avic.runner import run, summary, write_run

    scn = _scenario_from_args(args)
    explicit = bool(args.out)
    out = Path(args.out) if explicit else default_run_dir(scn, args.set)
    in_place = _check_run_out(out, scn, explicit=explicit, force=args.force)
    existed = out.exists()
    ensure_writable_dir(out)  # before any simulation: created and proven writable
    observer = None
    try:
        if args.rerun:
            from avic.recorder.modes import quiet_logs

            quiet_logs(verbose=args.verbose)  # before rerun is imported: it reads RUST_LOG then
            from avic.recorder import RerunRecorder

            # checks the mode here, before the run: the path, a display for spawn, a viewer
            # listening for connect
            observer = RerunRecorder(args.rerun, say=print, warn=_warn_line)
        res = run(scn, observer=observer)
        write_run(res, out, plots=not args.no_plots, in_place=in_place)
    except BaseException:
        if not existed:  # nothing of ours is left behind
            with contextlib.suppress(OSError):
                out.rmdir()
        raise
    print(summary(res))
    print(f"wrote {out}/")
    if observer is not None:
        observer.serve_until_interrupted()  # serve: until Ctrl-C
    return 0 if res.status == "ok" else 1


def _warn_line(msg: str) -> None:
    print(f"avic: warning: {msg}", file=sys.stderr)


def _describe_case(scn) -> str:
    """What a built-in scenario is, with what changes during it (force and stiffness
    steps) spelt out."""
    text = scn.description
    st = scn.stiffness
    if st.times:
        steps = " → ".join(f"{v:g}" for v in st.values)
        at = ", ".join(f"{t:g}" for t in st.times)
        text += f"; k_e steps {steps} N/m at t = {at} s"
    fp = scn.force
    if fp.times:
        parts = []
        for i, off in enumerate(fp.offset):
            amp = fp.amplitude[i] if i < len(fp.amplitude) else 0.0
            om = fp.omega[i] if i < len(fp.omega) else 0.0
            parts.append(f"{off:g}" + (f" + {amp:g} sin {om:g}t" if amp else ""))
        at = ", ".join(f"{t:g}" for t in fp.times)
        text += f"; f_d {' → '.join(parts)} N at t = {at} s"
    return text


def _listing(rows: Sequence[tuple[str, str]], width: int) -> list[str]:
    """``name  text`` rows wrapped to ``width`` columns, text in a hanging column."""
    col = min(28, max((len(n) for n, _ in rows), default=0) + 4)
    out = []
    for name, text in rows:
        first = f"  {name}"
        if len(first) >= col - 1:
            out.append(first)
            first = ""
        wrapped = textwrap.wrap(text, width=max(20, width - col)) or [""]
        out.append(first.ljust(col) + wrapped[0])
        out += [" " * col + w for w in wrapped[1:]]
    return out


def cmd_list(args: argparse.Namespace) -> int:
    """List built-in scenarios (with what each varies), controllers and surface kinds."""
    import shutil

    from avic.controllers import registry
    from avic.geometry.surfaces import SURFACE_KINDS
    from avic.scenario import all_scenarios

    width = min(100, shutil.get_terminal_size((80, 24)).columns)
    what = args.what
    lines: list[str] = []
    if what in ("all", "scenarios"):
        scns = all_scenarios()
        for level, title in (("1d", "the paper's cases (1-D model by default)"),
                             ("arm", "arm demonstrations (MuJoCo Panda)")):  # fmt: skip
            rows = [(n, _describe_case(s)) for n, s in scns.items() if s.level == level]
            lines += [f"scenarios: {title}, {len(rows)}", *_listing(rows, width), ""]
    if what in ("all", "controllers"):
        rows = []
        for kind, spec in registry.specs().items():  # ours, then the plug-ins'
            origin = "" if spec.origin == "avic" else f" [plug-in: {spec.origin}]"
            rows.append((kind, f"{spec.line()}{origin}"))
        lines += ["controllers:", *_listing(rows, width), ""]
    if what in ("all", "surfaces"):
        rows = [(k, clean(surf.__doc__).split("\n\n")[0].replace("\n", " "))
                for k, surf in SURFACE_KINDS.items()]  # fmt: skip
        lines += ["surfaces:", *_listing(rows, width), ""]
    if what == "all":
        lines.append("run one: avic run NAME; change a field: --set key=value (docs/scenarios.md)")
    print("\n".join(lines).rstrip())
    return 0


def cmd_validate(args: argparse.Namespace) -> int:
    """Check scenarios without running them: every check `avic run` makes before its first
    step, on the scenario's level (or --level), with --controller and --set applied. Print
    what each resolves to. Exit status 0 when all are accepted, 2 at the first refusal."""
    for f in args.files:
        ns = argparse.Namespace(scenario=f, controller=args.controller, level=args.level,
                                set=args.set)  # fmt: skip
        scn = _scenario_from_args(ns)
        print(f"{f}: ok ({scn.name}: {scn.level}, {scn.controller.KIND}, "
              f"{scn.surface.KIND} surface, {scn.duration:g} s)")  # fmt: skip
    return 0


_KIND_NAMES = {
    "run": "an avic run folder",
    "compare": "an avic compare folder",
    "reproduce": "an avic reproduce folder",
    "train-anfis": "an avic train-anfis folder",
    "foreign": "not an avic results folder",
}


def _own_out(path: str, kind: str, *, force: bool) -> Path:
    """``--out`` of a command that writes folders of ``kind``: refused, unless ``force``,
    when it holds anything but such a folder (another command's, a run's, the user's own
    files); then created, proven writable and marked as ``kind`` (the marker first, so a
    folder left by an interrupted command is still recognised)."""
    from avic.core.io import write_json
    from avic.runner import FOLDER_MARKERS, folder_kind

    out = Path(path)
    held = folder_kind(out)
    if held == "file":
        raise OutputError(f"--out {out}: exists and is not a folder")
    if held not in ("missing", "empty", kind) and not force:
        try:
            entries = sorted(os.listdir(out))
        except OSError:
            entries = []
        shown = ", ".join(entries[:3]) + (", ..." if len(entries) > 3 else "")
        what = "" if held == "foreign" else f", not an avic {kind} folder"
        raise OutputError(
            f"--out {out}: {_KIND_NAMES.get(held, held)} (it holds {shown}){what}; pass "
            "--force to write into it or choose another --out"
        )
    out = _out_dir(path)
    write_json(out / FOLDER_MARKERS[kind], {"kind": kind, "version": __version__})
    return out


def cmd_reproduce(args: argparse.Namespace) -> int:
    """Figure 2 and Tables 2-7 on the 1-D model, as a Markdown report with plots."""
    from avic.reproduce import available_controllers, write_report

    names = available_controllers()
    if args.controllers:
        wanted = [c.strip() for c in args.controllers.split(",") if c.strip()]
        unknown = [c for c in wanted if c not in names]
        if unknown:
            raise AvicError(
                f"--controllers: unknown {', '.join(unknown)}; available: {', '.join(names)}"
            )
        names = wanted
    out = _own_out(args.out, "reproduce", force=args.force)
    path = write_report(out, names, plots=not args.no_plots)
    print(f"wrote {path}")
    return 0


def cmd_train_anfis(args: argparse.Namespace) -> int:
    """Generate σ training data from the 1-D model, train the ANFIS (and the 3/5/7/9-MF
    study of the paper's Figure 5), write the model, a report and rule surfaces.
    Deterministic: the same options give the same model file."""
    from avic.sigma_training import (
        VALIDATION_SIZE,
        SigmaDataConfig,
        SigmaModelConfig,
        arm_sigma_data,
        arm_sigma_model,
        write_training,
    )

    out = _own_out(args.out, "train-anfis", force=args.force)
    data_cfg = SigmaDataConfig(workers=args.jobs)
    model_cfg = SigmaModelConfig(epochs=args.epochs, n_mfs=args.mfs)
    if args.loop == "arm":  # the arm scenarios' gains, a 5 ms servo lag, 1 kHz loop
        data_cfg = arm_sigma_data(data_cfg)
        model_cfg = arm_sigma_model(model_cfg)
    if args.quick:  # a smoke run: two short runs, one sweep, three σ values
        data_cfg = data_cfg.replace(n_runs=2, sweeps=1, duration=0.6,
                                    sigma_grid=(0.0, 0.01, 0.05))  # fmt: skip
    counts = () if args.no_study else (3, 5, 7, 9)
    rep = write_training(out, data_cfg, model_cfg, counts, plots=not args.no_plots,
                         install=args.install, builtin="builtin-arm" if args.loop == "arm" else "builtin",
                         validation=(2, 1) if args.quick else VALIDATION_SIZE)  # fmt: skip
    sm = rep.models[model_cfg.n_mfs]
    print(f"wrote {out / 'sigma_anfis.json'} ({model_cfg.n_mfs} x {model_cfg.n_mfs} rules, "
          f"validation MAE {sm.mae_val:.4f}) and {out / 'report.md'} in {rep.wall:.1f} s")  # fmt: skip
    if rep.validation is not None:
        v = rep.validation
        print(f"validation family: no worse than fixed σ on {v.n_no_worse} of {len(v.rows)} "
              f"runs × noise realisations, better on {v.n_better}")  # fmt: skip
    if args.install:
        print(f"installed it as the built-in model for the {args.loop} loop")
    return 0


# ----------------------------------------------------------------------------------------
# parser


TOP_EXAMPLES = (
    "avic list                                 # scenarios, controllers, surfaces",
    "avic run plane-constant                   # a paper case, 1-D model",
    "avic run arm-plane --rerun spawn          # the arm, watched live",
    "avic run arm-raster --rerun save=r.rrd    # a recording to open later",
    "avic run plane-constant --controller pid_p_anfis_avic --set controller.k_p=4.5",
    "avic run my.toml --out /tmp/r --force     # replace what /tmp/r holds",
    "avic validate examples/*/*.toml           # check files, run nothing",
    "avic compare                              # Tables 2-7, 1-D: 48 runs",
    "avic compare --level arm -j 2             # the same cases on the arm",
    "avic compare --suite my-suite.toml --resume# continue after Ctrl-C",
    "avic compare --address ray://head:10001   # on a Ray cluster",
    "avic reproduce                            # Figure 2, Tables 2-7: a report",
    "avic train-anfis --quick --no-study       # a seconds-long σ training",
    "avic COMMAND --help                       # options and more examples",
)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    parser = OneLineParser(
        prog="avic",
        description=clean(
            """Force-tracking impedance controllers (PID-P-ANFIS-AVIC and baselines) on the
            paper's 1-D contact model and on a MuJoCo Franka Panda cleaning surfaces.
            A mistake is one line on stderr and exit status 2 (docs/robustness.md)."""
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=examples_epilog(*TOP_EXAMPLES),
    )
    parser.add_argument("--version", action="version", version=f"avic {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser(
        "run",
        help="run one scenario headless (optionally streamed to Rerun)",
        **parser_kwargs(
            cmd_run.__doc__,
            "avic run plane-constant                       # the paper's plane case, 1-D",
            "avic run arm-plane --rerun spawn              # the arm, watched live",
            "avic run plane-constant --level arm --controller pid_p_anfis_avic",
            "avic run examples/arm/arm-freeform.toml --set force.offset=[30.0] --out /tmp/r",
            "avic run arm-raster --rerun save=raster.rrd",
            "avic run arm-raster --rerun serve             # headless: open the printed URL",
        ),
    )
    p.add_argument("scenario", help="built-in scenario name (avic list) or a TOML file")
    _scenario_options(p)
    p.add_argument("--out", default="",
                   help="output folder (default: results/runs/SCENARIO__CONTROLLER__LEVEL, "
                        "plus __set-DIGEST with --set)")  # fmt: skip
    p.add_argument("--force", action="store_true",
                   help="replace another run in --out, or write into a folder that is not an "
                        "avic run folder")  # fmt: skip
    p.add_argument("--rerun", default="", metavar="spawn|connect[=ADDR]|serve[=PORT]|save=FILE",
                   help="watch the run in Rerun: spawn a viewer, connect to one, serve the "
                        "web viewer (headless or remote machines: open the printed URL; "
                        "Ctrl-C stops), or save a recording")  # fmt: skip
    p.add_argument("-v", "--verbose", action="store_true",
                   help="show the Rerun viewer's and SDK's own log messages")  # fmt: skip
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.set_defaults(func=cmd_run)

    from avic.batch import add_compare_parser  # light: heavy modules load when it runs

    add_compare_parser(sub)

    p = sub.add_parser(
        "list",
        help="list built-in scenarios, controllers and surfaces",
        **parser_kwargs(cmd_list.__doc__, "avic list", "avic list controllers"),
    )
    p.add_argument("what", nargs="?", default="all",
                   choices=("all", "scenarios", "controllers", "surfaces"),
                   help="what to list (default: all)")  # fmt: skip
    p.set_defaults(func=cmd_list)

    p = sub.add_parser(
        "validate",
        help="check scenarios as `avic run` would, without running them",
        **parser_kwargs(
            cmd_validate.__doc__,
            "avic validate examples/*/*.toml",
            "avic validate my.toml --level arm --set controller.sigma=0.02",
        ),
    )
    p.add_argument("files", nargs="+", help="scenario TOML files or built-in names")
    _scenario_options(p)
    p.set_defaults(func=cmd_validate)

    p = sub.add_parser(
        "reproduce",
        help="reproduce Figure 2 and Tables 2-7 on the 1-D model (seconds)",
        **parser_kwargs(
            cmd_reproduce.__doc__,
            "avic reproduce                       # writes results/reproduce/report.md",
            "avic reproduce --out /tmp/rep --controllers aic,pid_p_avic",
            "avic reproduce --no-plots",
        ),
    )
    p.add_argument("--out", default="results/reproduce", help="output folder")
    p.add_argument("--controllers", default="", help="comma-separated subset of the columns")
    p.add_argument("--force", action="store_true",
                   help="write into a folder that is not an avic reproduce folder")  # fmt: skip
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.set_defaults(func=cmd_reproduce)

    p = sub.add_parser(
        "train-anfis",
        help="train the σ ANFIS from 1-D simulations (about a minute on 2 cores)",
        **parser_kwargs(
            cmd_train_anfis.__doc__,
            "avic train-anfis                     # writes results/anfis/",
            "avic train-anfis --install           # also replace the built-in model",
            "avic train-anfis --loop arm --install  # the model the arm uses",
            "avic train-anfis --quick --no-study  # a seconds-long smoke run",
        ),
    )
    p.add_argument("--out", default="results/anfis", help="output folder")
    p.add_argument("--mfs", type=_bounded_int(2, 15), default=7, help="MFs per input of the model")
    p.add_argument("--epochs", type=_bounded_int(1, 10000), default=100,
                   help="hybrid-learning epochs")  # fmt: skip
    p.add_argument("-j", "--jobs", type=_bounded_int(1, 64), default=2, help="worker processes")
    p.add_argument("--install", action="store_true", help="replace the built-in model")
    p.add_argument("--force", action="store_true",
                   help="write into a folder that is not an avic train-anfis folder")  # fmt: skip
    p.add_argument("--loop", choices=("paper", "arm"), default="paper",
                   help="train for the paper's 1-D loop or the arm's loop (gains, servo lag, 1 kHz)")  # fmt: skip
    p.add_argument("--quick", action="store_true", help="tiny data set (smoke test)")
    p.add_argument("--no-study", action="store_true", help="skip the 3/5/7/9-MF study")
    p.add_argument("--no-plots", action="store_true", help="skip the rule surfaces")
    p.set_defaults(func=cmd_train_anfis)
    return parser


def _scenario_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--controller", default="", help="controller kind (avic list controllers)")
    p.add_argument("--level", choices=("1d", "arm"), default="",
                   help="simulation level (default: the scenario's own)")  # fmt: skip
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario field, e.g. controller.sigma=0.02 (repeatable; "
                        "one line each)")  # fmt: skip


def _bounded_int(lo: int, hi: int) -> Callable[[str], int]:
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"{v} is out of range; allowed [{lo}, {hi}]")
        return v

    parse.__name__ = "integer"
    return parse


def _on_interrupt(signum: int, frame: FrameType | None) -> None:
    """Ctrl-C or SIGTERM: a clean stop (temporaries removed, one line); any further ones
    are ignored until the process has exited, so that the clean-up is not cut short
    (``avic compare`` installs its own handler while its runs go: docs/batch.md)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    raise KeyboardInterrupt


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``avic`` console script."""
    warnings.simplefilter("ignore", RuntimeWarning)  # numpy overflow etc.: never on stderr
    os.environ.setdefault("PYTHONWARNINGS", "ignore::RuntimeWarning")  # worker processes
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:
        return int(e.code or 0)
    func: Callable[[argparse.Namespace], int] | None = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return 2
    name = f"avic {args.command}"
    old: dict[signal.Signals, object] = {}
    with contextlib.suppress(ValueError):  # not the main thread
        for sig in (signal.SIGINT, signal.SIGTERM):
            old[sig] = signal.signal(sig, _on_interrupt)
    interrupted = False
    try:
        rc = func(args)
        # (not under a tracer or profiler: coverage and cProfile write their data at exit)
        if argv is None and getattr(args, "exit_now", False) and not (
                sys.gettrace() or sys.getprofile()):  # fmt: skip
            exit_now(rc)
        return rc
    except AvicError as e:
        print(f"{name}: error: {' '.join(str(e).split())}", file=sys.stderr)
        return e.exit_code
    except BrokenPipeError:  # `avic list | head`
        with contextlib.suppress(OSError):
            sys.stdout = None  # nothing more to flush
        return 0
    except OSError as e:
        from avic.core.io import fs_error

        err = fs_error(e)
        print(f"{name}: error: {err}", file=sys.stderr)
        return err.exit_code
    except MemoryError:
        print(f"{name}: error: out of memory (lower the run's size or AVIC_MEMORY_BUDGET)",
              file=sys.stderr)  # fmt: skip
        return EnvironmentFault.exit_code
    except KeyboardInterrupt:
        interrupted = True
        _on_interrupt_ignore()
        print(f"{name}: interrupted", file=sys.stderr)
        return 130
    finally:
        # the console script keeps ignoring signals after an interrupt, to the end of the
        # interpreter's shutdown; called from Python, the caller's handlers come back
        if not (interrupted and argv is None):
            for sig, handler in old.items():
                signal.signal(sig, handler)  # type: ignore[arg-type]


def exit_now(rc: int) -> None:
    """End the console script at once with ``rc``: stdout and stderr flushed, no interpreter
    shutdown. A command sets ``args.exit_now`` when it has nothing left to clean up (every
    file of its own closed and renamed): tearing down MuJoCo, Pinocchio and matplotlib
    costs 0.3-1.5 s here (``avic compare``, docs/batch.md; not after Ray, whose exit
    hooks stop its processes)."""
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            if stream is not None:
                stream.flush()
    os._exit(rc)


def _on_interrupt_ignore() -> None:
    with contextlib.suppress(ValueError):  # not the main thread
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
