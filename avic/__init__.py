"""avic: the workbench around the controllers, environments and ANFIS packages.

This package holds what every level shares: the exception hierarchy (:mod:`avic.errors`),
validated configuration (:mod:`avic.config`), metrics (:mod:`avic.metrics`), atomic file
output (:mod:`avic.io`) and the command line (:mod:`avic.cli`).
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("avic-sim")
except PackageNotFoundError:  # running from a source tree that was not installed
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
