"""Help text shared by every command of the CLI: examples, clean descriptions, defaults,
one-line argparse errors with "did you mean"."""

from __future__ import annotations

import argparse
import difflib
import inspect
import re
import sys
import textwrap
from typing import Any, NoReturn


def examples_epilog(*lines: str) -> str:
    """The ``examples:`` block under a command's --help."""
    return "examples:\n" + "\n".join(f"  {line}" for line in lines)


def clean(doc: str | None, width: int = 78) -> str:
    """A docstring as help text: indentation removed (:func:`inspect.cleandoc`), each
    paragraph refilled to ``width`` columns."""
    paras = inspect.cleandoc(doc or "").split("\n\n")
    return "\n\n".join(textwrap.fill(" ".join(p.split()), width) for p in paras)


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Descriptions and epilogs as written (examples keep their columns); every option
    with a meaningful default says it: ``(default: results/reproduce)``."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        d = action.default
        if "%(default)" in text or "default" in text or action.option_strings == []:
            return text
        if d is None or d is argparse.SUPPRESS or d is False or d == "" or d == []:
            return text
        if isinstance(action, argparse.BooleanOptionalAction):
            return f"{text} (default: {'on' if d else 'off'})"
        return f"{text} (default: %(default)s)"


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line (with "did you mean" for a misspelt
    choice or option) and exit status 2.

    Abbreviated options are refused (``allow_abbrev=False``): ``--resum`` is a typo to
    report, not ``--resume``; a prefix that means one option today would silently mean
    another when an option is added."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        message = " ".join(message.split())
        m = re.search(r"invalid choice: '([^']*)' \(choose from (.*)\)", message)
        if m:
            options = [o.strip().strip("'") for o in m.group(2).split(",")]
            close = difflib.get_close_matches(m.group(1), options, n=1, cutoff=0.5)
            if close:
                message += f"; did you mean {close[0]!r}?"
        prog = self.prog
        m = re.search(r"unrecognized arguments: (\S+)", message)
        if m and m.group(1).startswith("-"):
            # unknown options of a subcommand reach the top parser: judge them by the
            # subcommand's own options
            sub = self._subcommand()
            prog = sub.prog if sub is not None else prog
            opt = m.group(1).split("=")[0]
            opts = sorted(set(_options(sub if sub is not None else self)))
            close = difflib.get_close_matches(opt, opts, n=1, cutoff=0.6)
            others = sorted(set(_options(self)) - set(opts))
            if opt in others:
                message += f"; {opt} is not an option of {prog}"
            elif close:
                message += f"; did you mean {close[0]}?"
        self.exit(2, f"{prog}: error: {message} (see {prog} --help)\n")

    def parse_known_args(self, args: Any = None, namespace: Any = None) -> Any:
        self._argv = list(sys.argv[1:] if args is None else args)
        return super().parse_known_args(args, namespace)

    def _subcommand(self) -> argparse.ArgumentParser | None:
        """The parser of the subcommand named in the arguments being parsed, if any."""
        for a in self._actions:
            if isinstance(a, argparse._SubParsersAction):
                for word in getattr(self, "_argv", []):
                    if word in a.choices:
                        return a.choices[word]
        return None

    def exit(self, status: int = 0, message: str | None = None) -> NoReturn:
        if message:
            sys.stderr.write(message)
        raise SystemExit(status)


def _options(parser: argparse.ArgumentParser) -> list[str]:
    """Every option string of ``parser`` and of its subcommands' parsers."""
    out = []
    for a in parser._actions:
        out += [o for o in a.option_strings if o not in ("-h", "--help")]
        if isinstance(a, argparse._SubParsersAction):
            for sub in a.choices.values():
                out += _options(sub)
    return out


def parser_kwargs(doc: str | None, *examples: str) -> dict[str, Any]:
    """The keyword arguments of ``add_parser`` for a command: description, examples,
    formatter."""
    return {
        "description": clean(doc),
        "epilog": examples_epilog(*examples) if examples else None,
        "formatter_class": HelpFormatter,
    }


def plural(n: int, word: str, many: str | None = None) -> str:
    """``"1 run"``, ``"2 runs"``."""
    return f"{n} {word if n == 1 else (many or word + 's')}"
