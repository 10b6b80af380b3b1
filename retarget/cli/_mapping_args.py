"""Command-line options shared by the commands that map recordings (stdlib only).

``--neutral-head {auto,off,DEG}`` (``run``, ``demo``, ``compare``, ``batch``; ``live`` takes
``{off,DEG}``: a stream has no median): the mappings' ``neutral_head`` option
(:mod:`retarget.skeleton.neutral_head`), checked while the command line is parsed, so a bad
value costs one line and exit 2 before any work.
"""

from __future__ import annotations

import argparse
import math
from typing import Any

#: The named choices of ``retarget.skeleton.neutral_head.NEUTRAL_CHOICES`` (not imported: the
#: CLI stays free of numpy at import; a test keeps the two equal).
NEUTRAL_CHOICES: tuple[str, ...] = ("auto", "off")
#: A neutral neck->head lean is a lean: within a quarter turn of upright (degrees).
MAX_NEUTRAL_LEAN_DEG = 90.0

NEUTRAL_HEAD_HELP = ("neutral head of the performer: auto (the recording's median head lean is "
                     "looking ahead), off (the skeleton as recorded), or DEG, their neck->head lean "
                     "when looking ahead in degrees, + forward (default: the method's own: auto for "
                     "the calibrated preset and the optimised method, off for the paper/code presets "
                     "and key-pose sets; docs/mapping.md)")


#: ``retarget live``: a single frame has no median to call "auto".
LIVE_NEUTRAL_CHOICES: tuple[str, ...] = ("off",)
LIVE_NEUTRAL_HEAD_HELP = ("neutral head of the performer (linear and optimised): off (the skeleton as "
                          "tracked) or DEG, their neck->head lean when looking ahead in degrees, + forward "
                          "(auto needs a whole recording; docs/mapping.md)")


def parse_neutral_head(text: str, choices: tuple[str, ...] = NEUTRAL_CHOICES) -> str | float:
    """One of ``choices`` or a finite lean in (-90, 90) degrees; ValueError naming the valid forms."""
    value = text.strip().lower()
    if value in choices:
        return value
    try:
        lean = float(value)
    except ValueError:
        lean = math.nan
    if not (math.isfinite(lean) and abs(lean) < MAX_NEUTRAL_LEAN_DEG):
        raise ValueError(f"--neutral-head must be {', '.join(choices)} or a lean in degrees "
                         f"between -{MAX_NEUTRAL_LEAN_DEG:g} and {MAX_NEUTRAL_LEAN_DEG:g} (e.g. 12.5), got {text!r}")
    return lean


class _NeutralHead(argparse.Action):
    """Parses the value; a bad one prints one line (no usage block) and exits 2."""

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any,
                 option_string: str | None = None) -> None:
        try:
            setattr(namespace, self.dest, parse_neutral_head(str(values), self.const))
        except ValueError as exc:
            parser.exit(2, f"{parser.prog}: error: {exc}\n")


def add_neutral_head_argument(p: argparse.ArgumentParser, *, live: bool = False) -> None:
    """``--neutral-head {auto,off,DEG}`` (``live``: ``{off,DEG}``) into ``args.neutral_head``
    (None: the method's default)."""
    choices = LIVE_NEUTRAL_CHOICES if live else NEUTRAL_CHOICES
    p.add_argument("--neutral-head", action=_NeutralHead, const=choices, default=None,
                   metavar="{" + ",".join((*choices, "DEG")) + "}",
                   help=LIVE_NEUTRAL_HEAD_HELP if live else NEUTRAL_HEAD_HELP)


def neutral_head_options(args: argparse.Namespace) -> dict[str, Any]:
    """``{"neutral_head": value}`` for the mappings' options when the option was given, else ``{}``
    (so settings recorded before the option existed still match: ``--resume``)."""
    value = getattr(args, "neutral_head", None)
    return {} if value is None else {"neutral_head": value}
