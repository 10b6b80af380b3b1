"""Time -> transitions -> playback check: the one composition behind ``retarget time``,
``retarget demo``, ``retarget author`` and examples/author_motion.py.

:func:`time_pipeline` times an untimed motion (:func:`retarget.motion.timing.time_checked`:
playback-checked smoothing), optionally brackets it with planned transitions from a
start pose and back home (:func:`retarget.motion.transitions.bracket`), and returns the timed
motion with its playback report for the whole result - each sample checked once: the
motion's report and each transition's are joined, not recomputed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from retarget.motion.path import JointPath


@dataclass(frozen=True)
class PipelineResult:
    """A timed motion and what checked it.

    Attributes:
        motion: the timed motion (``diagnostics["timing"]``: its :class:`~retarget.motion.timed.TimingRecord`;
            ``diagnostics["playback"]``: the playback summary when checked).
        playback: the 5 ms playback report of the whole motion (None without a collision model).
        core: the timed motion alone (edited, if asked), before transitions were added.
        timed: the timing stage's output (before any edit).
    """

    motion: JointPath
    playback: Any | None
    core: JointPath
    timed: JointPath | None = None

    @property
    def record(self):
        from retarget.motion.timed import timing_of

        return timing_of(self.motion)


def time_pipeline(path: JointPath, *, policy: str = "optimal", limits: Any, dt: float = 0.005,
                  smooth_sigma: float = 2.0, collision_model: Any | None = None, transitions: bool = False,
                  start: np.ndarray | None = None, end: np.ndarray | None | bool = None,
                  speed_fraction: float = 1.0, edit: Any | None = None,
                  progress: Any | None = None) -> PipelineResult:
    """Time ``path``, add transitions if asked, and playback-check the result.

    Args:
        path: untimed motion (a timed one is re-timed from its samples).
        policy / limits / dt / smooth_sigma: see :func:`retarget.motion.timing.time_motion`.
        collision_model: checks the smoothing, plans the transitions and plays everything back.
        transitions: bracket the motion by moves from ``start`` (default home) and back to
            ``end`` (default home; ``False``: none).
        edit: optional ``(timed motion) -> timed motion`` applied before the transitions (e.g.
            :func:`retarget.motion.authoring.trim`); the edited motion is played back once.
        progress: optional ``(stage: str) -> None`` told as each stage starts (progress bars).
    """
    from retarget.motion.timing import time_checked
    from retarget.motion.transitions import bracket

    if progress is not None:
        progress("time")
    core, report = time_checked(path, policy=policy, limits=limits, dt=dt, smooth_sigma=smooth_sigma,
                                collision_model=collision_model)
    timed = core
    if edit is not None:
        if progress is not None:
            progress("edit")
        core = edit(core)
        if collision_model is not None:
            from retarget.checks.playback import check_playback

            report = check_playback(core, collision_model)
    motion = core
    if transitions:
        if progress is not None:
            progress("transitions")
        motion, report = bracket(core, start=start, end=end, limits=limits, collision_model=collision_model,
                                 speed_fraction=speed_fraction, motion_report=report)
    return PipelineResult(motion, report, core, timed)
