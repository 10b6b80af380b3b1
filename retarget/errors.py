"""Exceptions raised by :mod:`retarget`.

``InputError`` names the file and, where known, the line, frame and joint, so
that the CLI can print one clear line instead of a traceback.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import NoReturn


#: Longest message text taken from an input (a message must never reproduce a file).
MAX_MESSAGE_CHARS = 600


def one_line(text: object, limit: int = MAX_MESSAGE_CHARS) -> str:
    """``text`` on one line (newlines and tabs as spaces), shortened to ``limit`` characters."""
    s = " ".join(str(text).split())
    return s if len(s) <= limit else s[: limit - 3] + "..."


class RetargetError(Exception):
    """Base class of every error raised by :mod:`retarget`."""


class InputError(RetargetError):
    """A recording or motion file that cannot be read as it is.

    Args:
        message: what is wrong, in a few words.
        file: the path of the offending file, if any.
        line: 1-based line number in that file.
        frame: 0-based frame index.
        joint: canonical (or source) joint name.
    """

    def __init__(
        self,
        message: str,
        *,
        file: str | None = None,
        line: int | None = None,
        frame: int | None = None,
        joint: str | None = None,
    ) -> None:
        message = one_line(message)
        self.message = message
        self.file = file
        self.line = line
        self.frame = frame
        self.joint = joint
        where = []
        if file is not None:
            where.append(str(file))
        if line is not None:
            where.append(f"line {line}")
        if frame is not None:
            where.append(f"frame {frame}")
        if joint is not None:
            where.append(f"joint {joint}")
        prefix = ", ".join(where)
        super().__init__(f"{prefix}: {message}" if prefix else message)


class UnknownNameError(RetargetError, KeyError):
    """A format, preset, method, joint or motion name that does not exist."""

    def __init__(self, kind: str, name: str, valid: Iterable[str]) -> None:
        self.kind = kind
        self.name = name
        self.valid = tuple(valid)
        super().__init__(f"unknown {kind} {name!r}; valid: {', '.join(self.valid)}")

    def __str__(self) -> str:
        return self.args[0]


class DegenerateSkeletonError(InputError):
    """A link has zero length or non-finite coordinates, so an angle is undefined."""


class RobotConnectionError(RetargetError):
    """The robot (its topics, services or hub) did not answer in time."""


class VerificationError(RetargetError):
    """An output failed its checks (joint limits, clearance, velocity, acceleration)."""


def run_script(main: Callable[[], int | None]) -> NoReturn:
    """Run a script's ``main()`` and exit with its return code (None = 0).

    A :class:`RetargetError` (bad input, unknown name, failed check) exits with
    status 1 and the single line ``error: <message>`` on stderr, not a traceback.
    For scripts such as ``examples/*.py``: ``if __name__ == "__main__": run_script(main)``.
    """
    try:
        raise SystemExit(main())
    except RetargetError as exc:
        raise SystemExit(f"error: {exc}") from None
