"""Exceptions raised by :mod:`solvers`.

Every error carries a one-line message a user can act on; lookups by name
list the valid names.
"""

from __future__ import annotations

from collections.abc import Iterable


class SolverError(Exception):
    """Base class of every error raised by :mod:`solvers`."""


class DescriptionError(SolverError):
    """A robot description or data file (URDF, limits, calibration) is unusable."""


class UnknownNameError(SolverError, KeyError):
    """A joint, frame, geometry or option name that does not exist."""

    def __init__(self, kind: str, name: str, valid: Iterable[str]) -> None:
        self.kind = kind
        self.name = name
        self.valid = tuple(valid)
        super().__init__(f"unknown {kind} {name!r}; valid: {', '.join(self.valid)}")

    def __str__(self) -> str:  # KeyError would quote the whole message
        return self.args[0]


class QPError(SolverError):
    """A quadratic programme could not be built or solved."""


class TimingError(SolverError):
    """A path could not be time-parameterised within its limits."""
