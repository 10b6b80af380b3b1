"""Progress bars for commands that run for seconds: one tqdm bar over named stages (stderr)."""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable, Iterator, Sequence


def _show(disable: bool) -> bool:
    import os

    return not disable and (sys.stderr.isatty() or os.environ.get("RETARGET_PROGRESS") == "1")


def count_bar(total: int, *, desc: str, unit: str, disable: bool = False):
    """A tqdm bar over ``total`` items on stderr (hidden as :func:`stage_bar`)."""
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, disable=not _show(disable), file=sys.stderr,
                dynamic_ncols=True, leave=False)


@contextlib.contextmanager
def stage_bar(stages: Sequence[str], *, desc: str, disable: bool = False) -> Iterator[Callable[[str], None]]:
    """A bar with one step per stage; the yielded ``advance(stage)`` marks ``stage`` as started
    (the previous one done). Hidden when ``disable`` or stderr is not a terminal, unless
    ``RETARGET_PROGRESS=1`` forces it (tests)."""
    bar = count_bar(len(stages), desc=desc, unit="stage", disable=disable)
    started: list[str] = []

    def advance(stage: str) -> None:
        if started:
            bar.update(1)
        started.append(stage)
        bar.set_postfix_str(stage)

    try:
        yield advance
        if started:
            bar.update(1)
    finally:
        bar.close()
