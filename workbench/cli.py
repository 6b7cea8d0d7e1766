"""The ``avic`` command line.

Every user mistake is an :class:`avic.core.errors.AvicError`; it is printed as one line and the
command exits with status 2. Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import sys
import textwrap
from collections.abc import Callable, Sequence
from pathlib import Path

from avic import __version__
from avic.core.errors import AvicError, OutputError
from avic.helptext import examples_epilog


def _out_dir(path: str) -> Path:
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise OutputError(f"--out {path}: exists and is not a folder")
    return p


# ----------------------------------------------------------------------------------------
# commands


def _scenario_from_args(args: argparse.Namespace):
    """The scenario named on the command line with --level, --controller and --set applied."""
    from avic.scenario import apply_sets, resolve

    scn = resolve(args.scenario)
    if args.controller:
        scn = scn.with_controller(args.controller)
    if args.level == "arm":  # a 1-D scenario gets its controller mapped by the arm's rule
        from avic.envs.arm.defaults import arm_scenario

        scn = arm_scenario(scn)
    elif args.level:
        scn = scn.with_level(args.level)
    if args.set:
        scn = apply_sets(scn, args.set)
    return scn


def cmd_run(args: argparse.Namespace) -> int:
    """Run one scenario (a built-in name or a TOML file) headless; write the trace
    (Parquet), metrics.json, the resolved scenario and plots; print a summary."""
    from avic.runner import check_out_dir, run, summary, write_run

    scn = _scenario_from_args(args)
    out = Path(args.out) if args.out else Path("results") / "runs" / scn.name
    check_out_dir(out)
    observer = None
    if args.rerun:
        from avic.recorder.modes import quiet_logs

        quiet_logs(verbose=args.verbose)  # before rerun is imported: it reads RUST_LOG then
        from avic.recorder import RerunRecorder

        # checks the mode here, before the run: the path, a display for spawn, a viewer
        # listening for connect
        observer = RerunRecorder(args.rerun, say=print, warn=_warn_line)
    res = run(scn, observer=observer)
    write_run(res, out, plots=not args.no_plots)
    print(summary(res))
    print(f"wrote {out}/")
    if observer is not None:
        observer.serve_until_interrupted()  # serve: until Ctrl-C
    return 0 if res.status == "ok" else 1


def _warn_line(msg: str) -> None:
    print(f"avic: warning: {msg}", file=sys.stderr)


def cmd_list(args: argparse.Namespace) -> int:
    """List built-in scenarios, controllers and surface kinds."""
    from avic.controllers import registry
    from avic.geometry.surfaces import SURFACE_KINDS
    from avic.scenario import all_scenarios

    what = args.what
    if what in ("all", "scenarios"):
        print("scenarios:")
        for name, scn in all_scenarios().items():
            print(f"  {name:<28} [{scn.level:>3}] {scn.description}")
    if what in ("all", "controllers"):
        print("controllers:")
        for kind, spec in registry.specs().items():  # ours, then the plug-ins'
            origin = "" if spec.origin == "avic" else f" [plug-in: {spec.origin}]"
            print(f"  {kind:<28} {spec.line()}{origin}")
    if what in ("all", "surfaces"):
        print("surfaces:")
        for kind, surf in SURFACE_KINDS.items():
            doc = (surf.__doc__ or "").strip().splitlines()[0]
            print(f"  {kind:<28} {doc}")
    return 0


def cmd_validate(args: argparse.Namespace) -> int:
    """Check scenario files without running them; print what each resolves to."""
    from avic.scenario import load

    for f in args.files:
        scn = load(f)
        print(f"{f}: ok ({scn.name}: {scn.level}, {scn.controller.KIND}, "
              f"{scn.surface.KIND} surface, {scn.duration:g} s)")  # fmt: skip
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    """Figure 2 and Tables 2-7 on the 1-D model, as a Markdown report with plots."""
    from avic.reproduce import available_controllers, write_report

    out = _out_dir(args.out)
    names = available_controllers()
    if args.controllers:
        wanted = [c.strip() for c in args.controllers.split(",") if c.strip()]
        unknown = [c for c in wanted if c not in names]
        if unknown:
            raise AvicError(
                f"--controllers: unknown {', '.join(unknown)}; available: {', '.join(names)}"
            )
        names = wanted
    path = write_report(out, names, plots=not args.no_plots)
    print(f"wrote {path}")
    return 0


def cmd_train_anfis(args: argparse.Namespace) -> int:
    """Generate σ training data from the 1-D model, train the ANFIS (and the 3/5/7/9-MF
    study of the paper's Figure 5), write the model, a report and rule surfaces.
    Deterministic: the same options give the same model file."""
    from avic.sigma_training import (
        SigmaDataConfig,
        SigmaModelConfig,
        arm_sigma_data,
        write_training,
    )

    out = _out_dir(args.out)
    data_cfg = SigmaDataConfig(workers=args.jobs)
    if args.loop == "arm":  # the arm scenarios' gains, a 5 ms servo lag, 1 kHz loop
        data_cfg = arm_sigma_data(data_cfg)
    if args.quick:  # a smoke run: two short runs, one sweep, three σ values
        data_cfg = data_cfg.replace(n_runs=2, sweeps=1, duration=0.6,
                                    sigma_grid=(0.0, 0.01, 0.05))  # fmt: skip
    model_cfg = SigmaModelConfig(epochs=args.epochs, n_mfs=args.mfs)
    counts = () if args.no_study else (3, 5, 7, 9)
    rep = write_training(out, data_cfg, model_cfg, counts, plots=not args.no_plots,
                         install=args.install, builtin="builtin-arm" if args.loop == "arm" else "builtin")  # fmt: skip
    sm = rep.models[model_cfg.n_mfs]
    print(f"wrote {out / 'sigma_anfis.json'} ({model_cfg.n_mfs} x {model_cfg.n_mfs} rules, "
          f"validation MAE {sm.mae_val:.4f}) and {out / 'report.md'} in {rep.wall:.1f} s")  # fmt: skip
    if args.install:
        print(f"installed it as the built-in model for the {args.loop} loop")
    return 0


# ----------------------------------------------------------------------------------------
# parser


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    parser = argparse.ArgumentParser(
        prog="avic",
        description=textwrap.dedent(
            """\
            Force-tracking impedance controllers (PID-P-ANFIS-AVIC and baselines) on the
            paper's 1-D contact model and on a MuJoCo Franka Panda cleaning surfaces."""
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=examples_epilog("avic reproduce --out report", "avic reproduce --help"),
    )
    parser.add_argument("--version", action="version", version=f"avic {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser(
        "run",
        help="run one scenario headless (optionally streamed to Rerun)",
        description=cmd_run.__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=examples_epilog(
            "avic run plane-constant                       # the paper's plane case, 1-D",
            "avic run arm-plane --rerun spawn              # the arm, watched live",
            "avic run plane-constant --level arm --controller pid_p_anfis_avic",
            "avic run examples/arm/arm-freeform.toml --set force.offset=[30.0] --out /tmp/r",
            "avic run arm-raster --rerun save=raster.rrd",
            "avic run arm-raster --rerun serve             # headless: open the printed URL",
        ),
    )
    p.add_argument("scenario", help="built-in scenario name (avic list) or a TOML file")
    p.add_argument("--controller", default="", help="controller kind (avic list controllers)")
    p.add_argument("--level", choices=("1d", "arm"), default="", help="simulation level")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario field, e.g. controller.sigma=0.02 (repeatable)")  # fmt: skip
    p.add_argument("--out", default="", help="output folder (default results/runs/NAME)")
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
        description=cmd_list.__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=examples_epilog("avic list", "avic list controllers"),
    )
    p.add_argument("what", nargs="?", default="all",
                   choices=("all", "scenarios", "controllers", "surfaces"))  # fmt: skip
    p.set_defaults(func=cmd_list)

    p = sub.add_parser(
        "validate",
        help="check scenario files without running them",
        description=cmd_validate.__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=examples_epilog("avic validate examples/*/*.toml"),
    )
    p.add_argument("files", nargs="+", help="scenario TOML files")
    p.set_defaults(func=cmd_validate)

    p = sub.add_parser(
        "reproduce",
        help="reproduce Figure 2 and Tables 2-7 on the 1-D model (seconds)",
        description=cmd_reproduce.__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=examples_epilog(
            "avic reproduce                       # writes results/reproduce/report.md",
            "avic reproduce --out /tmp/rep --controllers aic,pid_p_avic",
            "avic reproduce --no-plots",
        ),
    )
    p.add_argument("--out", default="results/reproduce", help="output folder")
    p.add_argument("--controllers", default="", help="comma-separated subset of the columns")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.set_defaults(func=cmd_reproduce)

    p = sub.add_parser(
        "train-anfis",
        help="train the σ ANFIS from 1-D simulations (about a minute on 2 cores)",
        description=cmd_train_anfis.__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=examples_epilog(
            "avic train-anfis                     # writes results/anfis/",
            "avic train-anfis --install           # also replace the built-in model",
            "avic train-anfis --loop arm --install  # the model the arm uses",
            "avic train-anfis --quick --no-study  # a seconds-long smoke run",
        ),
    )
    p.add_argument("--out", default="results/anfis", help="output folder")
    p.add_argument("--mfs", type=int, default=7, help="MFs per input of the model (default 7)")
    p.add_argument("--epochs", type=int, default=100, help="hybrid-learning epochs")
    p.add_argument("-j", "--jobs", type=int, default=2, help="worker processes")
    p.add_argument("--install", action="store_true", help="replace the built-in model")
    p.add_argument("--loop", choices=("paper", "arm"), default="paper",
                   help="train for the paper's 1-D loop or the arm's loop (gains, servo lag, 1 kHz)")  # fmt: skip
    p.add_argument("--quick", action="store_true", help="tiny data set (smoke test)")
    p.add_argument("--no-study", action="store_true", help="skip the 3/5/7/9-MF study")
    p.add_argument("--no-plots", action="store_true", help="skip the rule surfaces")
    p.set_defaults(func=cmd_train_anfis)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``avic`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    func: Callable[[argparse.Namespace], int] | None = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return 2
    try:
        return func(args)
    except AvicError as e:
        print(f"avic {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"avic {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `avic list | head`
        sys.stderr.close()
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
