"""Help text shared by every command of the CLI."""

from __future__ import annotations


def examples_epilog(*lines: str) -> str:
    """The ``examples:`` block under a command's --help."""
    return "examples:\n" + "\n".join(f"  {line}" for line in lines)
