"""The ``avic`` command line.

Every user mistake is an :class:`avic.errors.AvicError`; it is printed as one line and the
command exits with status 2. Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import sys
import textwrap
from collections.abc import Callable, Sequence
from pathlib import Path

from avic import __version__
from avic.errors import AvicError, OutputError


def _examples(*lines: str) -> str:
    return "examples:\n" + "\n".join(f"  {line}" for line in lines)


def _out_dir(path: str) -> Path:
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise OutputError(f"--out {path}: exists and is not a folder")
    return p


# ----------------------------------------------------------------------------------------
# commands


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
    from avic.sigma_training import SigmaDataConfig, SigmaModelConfig, write_training

    out = _out_dir(args.out)
    data_cfg = SigmaDataConfig(workers=args.jobs)
    if args.quick:  # a smoke run: one run, one sweep, few epochs
        data_cfg = data_cfg.replace(surfaces=("plane",), forces=("constant",), sweeps=1,
                                    duration=1.0, sigma_grid=(0.0, 0.01, 0.05))  # fmt: skip
    model_cfg = SigmaModelConfig(epochs=args.epochs, n_mfs=args.mfs)
    counts = () if args.no_study else (3, 5, 7, 9)
    rep = write_training(out, data_cfg, model_cfg, counts, plots=not args.no_plots,
                         install=args.install)  # fmt: skip
    sm = rep.models[model_cfg.n_mfs]
    print(f"wrote {out / 'sigma_anfis.json'} ({model_cfg.n_mfs} x {model_cfg.n_mfs} rules, "
          f"validation MAE {sm.mae_val:.4f}) and {out / 'report.md'} in {rep.wall:.1f} s")  # fmt: skip
    if args.install:
        print("installed it as the built-in model")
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
        epilog=_examples("avic reproduce --out report", "avic reproduce --help"),
    )
    parser.add_argument("--version", action="version", version=f"avic {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser(
        "reproduce",
        help="reproduce Figure 2 and Tables 2-7 on the 1-D model (seconds)",
        description=cmd_reproduce.__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=_examples(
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
        epilog=_examples(
            "avic train-anfis                     # writes results/anfis/",
            "avic train-anfis --install           # also replace the built-in model",
            "avic train-anfis --quick --no-study  # a seconds-long smoke run",
        ),
    )
    p.add_argument("--out", default="results/anfis", help="output folder")
    p.add_argument("--mfs", type=int, default=7, help="MFs per input of the model (default 7)")
    p.add_argument("--epochs", type=int, default=100, help="hybrid-learning epochs")
    p.add_argument("-j", "--jobs", type=int, default=2, help="worker processes")
    p.add_argument("--install", action="store_true", help="replace the built-in model")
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


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
