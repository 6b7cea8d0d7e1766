"""The project's exception hierarchy.

Every error a user can cause (a bad scenario, a bad model file, an unstable gain) is an
:class:`AvicError`. The CLI turns these into one line and exit status 2; anything else is a
bug and keeps its traceback.
"""

from __future__ import annotations


class AvicError(Exception):
    """Base of every error this project raises on purpose.

    ``exit_code``: the CLI's exit status for it: 2 for a user's mistake (the default), 1 for
    a fault of the environment (a full disk, an unreachable cluster, not enough memory).
    """

    exit_code: int = 2


class ConfigError(AvicError, ValueError):
    """A configuration value is missing, of the wrong type or out of range.

    Attributes:
        field: dotted name of the offending field (``"controller.sigma"``), or ``""``.
    """

    def __init__(self, message: str, *, field: str = "") -> None:
        self.field = field
        super().__init__(f"{field}: {message}" if field else message)

    def within(self, prefix: str) -> ConfigError:
        """The same error with ``prefix`` prepended to its field name."""
        inner = str(self)
        if self.field:
            inner = inner[len(self.field) + 2 :]
        name = f"{prefix}.{self.field}" if self.field else prefix
        err = type(self).__new__(type(self))
        ConfigError.__init__(err, inner, field=name)
        return err


class StabilityError(ConfigError):
    """A fixed update rate sigma lies outside the Routh-Hurwitz bounds."""


class ScenarioError(AvicError):
    """A scenario file cannot be read or does not fit the schema."""


class ModelFileError(AvicError):
    """An ANFIS model file is missing, corrupted or of an unknown schema."""


class AssetError(AvicError):
    """A robot asset (URDF, meshes) cannot be found or built into a model."""


class SurfaceError(ConfigError):
    """A surface cannot be realised (for example a height field too fine for the tool)."""


class SimulationError(AvicError):
    """A run diverged or was stopped for safety; ``reason`` says why."""

    def __init__(self, message: str, *, reason: str = "") -> None:
        self.reason = reason or message
        super().__init__(message)


class OutputError(AvicError):
    """An output path cannot be used (it is a file, outside the output folder, ...)."""


class EnvironmentFault(AvicError):
    """The machine, not the user, is at fault: a full disk, an I/O error, too little memory,
    an unreachable Ray cluster. The CLI exits with status 1."""

    exit_code = 1


class OutputFault(EnvironmentFault, OutputError):
    """An output cannot be written because of the environment (ENOSPC, EIO, ...)."""


class BusyError(AvicError):
    """Another process holds the lock of a results folder."""
