"""The foundation every other part of avic stands on; it imports nothing else of ours.

:mod:`avic.core.errors` (the exception hierarchy), :mod:`avic.core.config` (validated frozen
configuration dataclasses and their TOML mapping), :mod:`avic.core.io` (atomic file output)
and :mod:`avic.core.trace` (the typed time series of a run, the same on both levels).
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("avic-sim")
except PackageNotFoundError:  # running from a source tree that was not installed
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
