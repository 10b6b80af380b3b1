"""Evaluation on the paper authors' published key poses (``shared/reference/paper_data``).

``combined_actions_filtered.csv`` holds one Nuitrack key pose per participant and
action (257 rows, 19 participants x 14 actions); ``robot_angles_qt.csv`` holds, for
the same rows, **the authors' own chosen robot pose** for each key pose (radians): the
angle vectors they set by hand as training data for their learning method. It is *not*
the output of their linear mapping - no per-joint affine map of the Table I angles fits
it (R² 0.27-0.59 for the arm joints, 0.00 for HeadPitch, measured by
``benchmarks/mapping_quality.py``) - so it is no fidelity reference for a mapping; it says
how close a method comes to the pose the authors wanted the robot to show. Those poses are
mirrored: the robot's left arm follows the performer's right, so the comparison runs our
mapping with ``mirror=True``. (Function names keep the word "targets" for compatibility.)

* :func:`preset_differences`: per joint, the mean absolute difference (deg)
  between each linear preset and the authors' chosen robot poses.
* :func:`tracking_table`: E_t (deg; the paper's Eq.: the signed mean over the joints) and, beside
  it, the mean absolute joint error of executing our targets with Alg. 1, per participant x action. Each participant's poses run
  back to back in the file's order, from the authors' start pose, as the paper's
  executions ran actions in sequence.

The key poses are read by the ``nuitrack_paper`` reader
(:mod:`retarget.skeleton.readers.nuitrack_paper`, which documents the file
layout); this module reads only the authors' chosen robot poses and evaluates.
"""

from __future__ import annotations

import csv
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from retarget.errors import InputError
from retarget.motion.path import JointPath
from retarget.robot import QT_JOINT_NAMES, stock_robot
from retarget.skeleton.demonstration import Demonstration
from retarget.execution.interface import AUTHORS_START_POSE, OpenLoopRobot, SimulatedRobot
from retarget.execution.pid import PIDConfig, reproduce_motion
from retarget.mapping.linear import retarget_linear
from retarget.skeleton.body_frame import mirror as mirror_demo, to_torso_frame
from retarget.skeleton.cleaning import clean
from retarget.skeleton.readers import load
from retarget.viz.figures import execution_error_figure, paper_fig4_figure, save_figure

KEY_POSES_FILE = "combined_actions_filtered.csv"
TARGETS_FILE = "robot_angles_qt.csv"

_NUM = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


def default_paper_dir() -> Path:
    """``$RETARGET_SHARED/reference/paper_data``, else ``<repo>/../shared/reference/paper_data``."""
    shared = os.environ.get("RETARGET_SHARED") or Path(__file__).resolve().parents[3] / "shared"  # <repo>/../shared
    return Path(shared) / "reference" / "paper_data"


def _vector(cell: str, n: int, *, file: str, line: int, joint: str) -> np.ndarray:
    nums = _NUM.findall(cell)
    if len(nums) != n:
        raise InputError(f"expected {n} numbers in {cell!r}", file=file, line=line, joint=joint)
    v = np.array([float(x) for x in nums])
    if not np.all(np.isfinite(v)):
        raise InputError("non-finite value", file=file, line=line, joint=joint)
    return v


def _rows(path: Path) -> list[dict[str, str]]:
    try:
        with path.open(newline="") as fh:
            rows = list(csv.DictReader(fh))
    except OSError as exc:
        raise InputError(f"cannot read ({exc.strerror})", file=str(path)) from None
    if not rows:
        raise InputError("no rows", file=str(path))
    return rows


def _label(row: dict[str, str]) -> str:
    return f"p{int(row['participant_id'])}/{row['action']}"


def load_key_poses(paper_dir: str | os.PathLike[str] | None = None) -> Demonstration:
    """The authors' key poses as a performer-frame ``kind="key_poses"`` Demonstration.

    Read by :func:`retarget.skeleton.readers.load` (format ``nuitrack_paper``): labels
    ``"p<participant>/<action>"``, times the row index in seconds, ``metadata``
    ``participant`` and ``action`` per row.
    """
    return load(Path(paper_dir or default_paper_dir()) / KEY_POSES_FILE, format="nuitrack_paper")


def load_author_targets(paper_dir: str | os.PathLike[str] | None = None) -> JointPath:
    """The authors' chosen robot pose per key pose (radians, QT_JOINT_NAMES order; hand-set
    training data, not their mapping's output)."""
    path = Path(paper_dir or default_paper_dir()) / TARGETS_FILE
    rows = _rows(path)
    q = np.empty((len(rows), len(QT_JOINT_NAMES)))
    for i, row in enumerate(rows):
        head = _vector(row["head_robot"], 2, file=str(path), line=i + 2, joint="head_robot")
        left = _vector(row["left_arm_robot"], 3, file=str(path), line=i + 2, joint="left_arm_robot")
        right = _vector(row["right_arm_robot"], 3, file=str(path), line=i + 2, joint="right_arm_robot")
        q[i] = np.concatenate([head, right, left])  # HeadYaw, HeadPitch, Right x3, Left x3
    return JointPath(QT_JOINT_NAMES, np.arange(len(rows), dtype=float), q, method="authors",
                     source=str(path), labels=tuple(_label(r) for r in rows))


def _aligned(demo: Demonstration, targets: JointPath) -> tuple[Demonstration, JointPath]:
    if demo.labels != targets.labels:
        index = {lab: i for i, lab in enumerate(targets.labels or ())}
        missing = [lab for lab in demo.labels or () if lab not in index]
        if missing:
            raise InputError(f"key poses without the authors' chosen robot pose: {', '.join(missing[:5])}")
        order = [index[lab] for lab in demo.labels]
        targets = targets.replace(positions=targets.positions[order], times=targets.times[order],
                                  labels=tuple(demo.labels))
    return demo, targets


def our_targets(demo: Demonstration, preset: str = "calibrated", *, mirror: bool = True) -> JointPath:
    """Our linear mapping of the key poses onto the paper's robot, the stock QTrobot V1 (no
    cleaning: the poses are independent)."""
    return retarget_linear(stock_robot("v1"), demo, preset=preset, mirror=mirror)


def preset_differences(paper_dir: str | os.PathLike[str] | None = None,
                       presets: Sequence[str] = ("calibrated", "paper", "code"), *,
                       mirror: bool = True) -> dict[str, dict[str, float]]:
    """Per preset and joint, the mean absolute difference (deg) to the authors' chosen robot poses.

    HeadYaw is included for completeness (ours is held at 0; theirs varies).
    """
    demo, authors = _aligned(load_key_poses(paper_dir), load_author_targets(paper_dir))
    out: dict[str, dict[str, float]] = {}
    for name in presets:
        ours = our_targets(demo, name, mirror=mirror)
        d = np.degrees(np.abs(ours.positions - authors.positions)).mean(axis=0)
        out[name] = {j: float(v) for j, v in zip(QT_JOINT_NAMES, d)}
    return out


@dataclass(frozen=True)
class TrackingTable:
    """Per participant x action (NaN where a participant has no pose for an action), degrees:
    ``e_t_deg`` the paper's E_t (signed mean over the joints of target - achieved) and
    ``mean_abs_error_deg`` the mean absolute joint error."""

    participants: tuple[int, ...]
    actions: tuple[str, ...]
    e_t_deg: np.ndarray  # (participants, actions), signed
    iterations_capped: int
    mean_abs_error_deg: np.ndarray | None = None  # (participants, actions)

    def format(self, width: int = 7, *, which: str = "e_t") -> str:
        """A plain-text table, actions as columns (names shortened to ``width`` - 1).

        ``which``: ``"e_t"`` (the signed E_t) or ``"abs"`` (mean |error|).
        """
        data = self.e_t_deg if which == "e_t" else self.mean_abs_error_deg
        if data is None:
            raise ValueError("this table has no mean |error| values")
        cell = "{:>+{w}.2f}" if which == "e_t" else "{:>{w}.2f}"
        head = "part." + "".join(f"{a[: width - 1]:>{width}}" for a in self.actions) + f"{'mean':>{width}}"
        lines = [head]
        for p, row in zip(self.participants, data):
            cells = "".join(f"{'-':>{width}}" if np.isnan(v) else cell.format(v, w=width) for v in row)
            lines.append(f"{p:>5d}{cells}{cell.format(np.nanmean(row), w=width)}")
        col = np.nanmean(data, axis=0)
        lines.append(" mean" + "".join(cell.format(v, w=width) for v in col) + cell.format(np.nanmean(data), w=width))
        return "\n".join(lines)


def execute_key_poses(paper_dir: str | os.PathLike[str] | None = None, *, preset: str = "calibrated",
                      mirror: bool = True, open_loop: bool = False, config=None) -> dict[int, Any]:
    """Alg. 1 on each participant's key poses, run back to back from the authors' start pose.

    Returns participant id -> :class:`retarget.execution.pid.ExecutionResult` (its
    ``labels``-ordered targets are that participant's actions). Closed loop runs on
    the simulated servo (seeded by participant), open loop takes the control output
    as the measurement, as in the paper's Fig. 4.
    """
    demo = load_key_poses(paper_dir)
    ours = our_targets(demo, preset, mirror=mirror)
    parts = np.asarray(demo.metadata["participant"])
    cfg = config or PIDConfig(dt_s=None if not open_loop else 0.01)
    results: dict[int, Any] = {}
    for p in sorted(set(parts.tolist())):
        rows = np.flatnonzero(parts == p)
        path = ours.replace(positions=ours.positions[rows], times=ours.times[rows],
                            labels=tuple(ours.labels[i] for i in rows))
        robot = OpenLoopRobot() if open_loop else SimulatedRobot(seed=int(p))
        results[int(p)] = (path.labels, reproduce_motion(path, robot, cfg, start=AUTHORS_START_POSE))
    return results


def _action(label: str) -> str:
    return label.split("/", 1)[-1]


def tracking_table(paper_dir: str | os.PathLike[str] | None = None, *, preset: str = "calibrated",
                   mirror: bool = True, open_loop: bool = False, config=None) -> TrackingTable:
    """E_t (signed) and mean |error| of Alg. 1 per participant x action (closed loop on the simulated
    servo by default; ``config`` a :class:`retarget.execution.pid.PIDConfig`, e.g. ``stopping="literal"``)."""
    runs = execute_key_poses(paper_dir, preset=preset, mirror=mirror, open_loop=open_loop, config=config)
    actions = tuple(dict.fromkeys(_action(lab) for labels, _ in runs.values() for lab in labels))
    participants = tuple(runs)
    table = np.full((len(participants), len(actions)), np.nan)
    capped = 0
    absolute = table.copy()
    for pi, (labels, res) in enumerate(runs.values()):
        capped += res.iterations_capped
        rep = res.report()
        for lab, e, a in zip(labels, rep.e_t_signed_deg, rep.e_t_deg):
            table[pi, actions.index(_action(lab))] = e
            absolute[pi, actions.index(_action(lab))] = a
    return TrackingTable(participants, actions, table, capped, absolute)


def per_cycle_errors_deg(result: Any, *, signed: bool = True) -> np.ndarray:
    """``(K, n_observed)`` target - measured (deg) at every control cycle of an Alg. 1 run.

    Signed by default: their mean over the joints is the paper's E_t and their std over the
    joints the spread the authors shade in Fig. 5 (``imitation_error_analyser.py``: mean and
    std over the joints of the signed errors); ``signed=False`` gives |target - measured|.
    """
    cols = [result.joint_names.index(j) for j in result.observed_joints]
    k = np.arange(result.trace_times.shape[0])
    target_of_cycle = np.clip(np.searchsorted(result.target_start_index, k, side="right") - 1, 0, None)
    diff = np.degrees(result.targets[target_of_cycle][:, cols] - result.trace_measured[:, cols])
    return diff if signed else np.abs(diff)


def paper_figures(out_dir: str | os.PathLike[str], paper_dir: str | os.PathLike[str] | None = None, *,
                  preset: str = "calibrated", joint: str = "RightElbowRoll",
                  participants: int = 4) -> dict[str, Path]:
    """The paper's Fig. 4 and Fig. 5 on the authors' key poses, as PNG files in ``out_dir``.

    Fig. 4: open-loop PID tracking of ``joint`` per action (target vs executed over the
    participants' poses of that action). Fig. 5: E_t over time (the signed mean ± the std over
    the observed joints of the signed errors, as the authors plot it) for the first ``participants`` participants, executing their
    poses back to back, open and closed loop.
    """
    out = Path(out_dir)
    open_runs = execute_key_poses(paper_dir, preset=preset, open_loop=True)
    per_action: dict[str, tuple[list[float], list[float]]] = {}
    for labels, res in open_runs.values():
        j = res.joint_names.index(joint)
        for lab, t, a in zip(labels, res.targets[:, j], res.achieved[:, j]):
            pair = per_action.setdefault(_action(lab), ([], []))
            pair[0].append(t)
            pair[1].append(a)
    fig4 = paper_fig4_figure({a: (np.array(t), np.array(e)) for a, (t, e) in per_action.items()}, joint=joint,
                             title=f"PID open-loop tracking of {joint} per action (authors' key poses, preset {preset})",
                             cols=4)
    closed_runs = execute_key_poses(paper_dir, preset=preset, open_loop=False)
    picked = list(open_runs)[:participants]
    panels = {
        f"{mode} loop": {f"participant {p}": per_cycle_errors_deg(runs[p][1]) for p in picked}
        for mode, runs in (("open", open_runs), ("closed", closed_runs))
    }
    fig5 = execution_error_figure(panels, title="E_t over time, key poses back to back (signed mean ± std over joints)")
    return {"fig4": save_figure(fig4, out / "fig4_open_loop_per_action.png"),
            "fig5": save_figure(fig5, out / "fig5_execution_error.png")}


def _segment_directions(model, q: np.ndarray) -> np.ndarray:
    """``(frames, 4, 3)`` unit upper-arm and forearm directions (right, left) by FK."""
    frames = []
    for side in ("Right", "Left"):
        frames += [f"{side}ShoulderRoll_link", f"{side}ElbowRoll_link", f"{side}Hand_link"]
    out = np.empty((q.shape[0], 4, 3))
    for i, qi in enumerate(q):
        p = model.positions(qi, frames)
        segs = np.stack([p[1] - p[0], p[2] - p[1], p[4] - p[3], p[5] - p[4]])
        out[i] = segs / np.linalg.norm(segs, axis=1, keepdims=True)
    return out


SEGMENTS: tuple[str, ...] = ("right_upper_arm", "right_forearm", "left_upper_arm", "left_forearm")


def _human_directions(demo: Demonstration, mirror: bool) -> np.ndarray:
    """``(frames, 4, 3)`` unit human segment directions in the torso frame (mirrored if asked)."""
    t = to_torso_frame(demo)
    t = mirror_demo(t) if mirror else t
    segs = []
    for side in ("right", "left"):
        s, e, w = (t.joint(f"{side}_{j}") for j in ("shoulder", "elbow", "wrist"))
        segs += [e - s, w - e]
    v = np.stack(segs, axis=1)
    return v / np.linalg.norm(v, axis=2, keepdims=True)


def segment_direction_errors(paper_dir: str | os.PathLike[str] | None = None,
                             presets: Sequence[str] = ("calibrated", "paper", "code"), *,
                             against: str = "human", mirror: bool = True) -> dict[str, dict[str, float]]:
    """Mean angle (deg) between robot arm segments (by FK) and a reference, per segment.

    Args:
        against: ``"human"`` (the performer's own segments, torso frame; the
            authors' chosen robot poses are included as the row ``"authors"``) or
            ``"authors"`` (the robot segments of the authors' chosen poses).

    Joint-space differences overstate disagreement where the arm points along
    the shoulder line (roll near 0), where shoulder pitch barely moves the arm;
    directions do not.
    """
    if against not in ("human", "authors"):
        raise ValueError("against must be 'human' or 'authors'")
    model = stock_robot("v1").model  # the paper's robot
    demo, authors = _aligned(load_key_poses(paper_dir), load_author_targets(paper_dir))
    rows = {p: our_targets(demo, p, mirror=mirror).positions for p in presets}
    if against == "human":
        ref = _human_directions(demo, mirror)
        rows = {"authors": authors.positions, **rows}
    else:
        ref = _segment_directions(model, authors.positions)
    out: dict[str, dict[str, float]] = {}
    for name, q in rows.items():
        mine = _segment_directions(model, q)
        ang = np.degrees(np.arccos(np.clip(np.einsum("tsk,tsk->ts", mine, ref), -1.0, 1.0))).mean(axis=0)
        out[name] = {n: float(v) for n, v in zip(SEGMENTS, ang)}
    return out


def sample_recording() -> Path:
    """The bundled Kinect v2 sample (right hand raised and waved)."""
    from importlib import resources

    return Path(str(resources.files("retarget.data").joinpath("samples", "Ges01_wavehand.csv")))


def run_paper_pipeline(recording: str | os.PathLike[str] | None = None, out_dir: str | os.PathLike[str] | None = None,
                       *, preset: str = "calibrated", mirror: bool = False, open_loop: bool = False,
                       seed: int = 0) -> dict:
    """The paper's method end to end: load, clean, Table I angles + linear mapping, Alg. 1.

    Args:
        recording: a skeleton recording (default: the bundled sample).
        out_dir: if given, ``motion.json`` and ``tracking.png`` (Fig. 4 style) are written there.
        open_loop: the paper's open-loop evaluation instead of the simulated 30 Hz servo.
    Returns:
        A JSON-ready summary: frames, clipped values, E_t (signed) and mean |error| statistics (deg),
        per-joint errors, capped loops and the written paths.
    """
    src = Path(recording) if recording is not None else sample_recording()
    demo = clean(load(src))
    path = retarget_linear(stock_robot("v1"), demo, preset=preset, mirror=mirror)  # the paper's robot
    robot = OpenLoopRobot() if open_loop else SimulatedRobot(seed=seed)
    config = PIDConfig() if open_loop else PIDConfig(dt_s=None)
    result = reproduce_motion(path, robot, config, start=AUTHORS_START_POSE)
    report = result.report()
    summary = {"recording": str(src), "frames": path.n_frames, "repairs": len(demo.repairs),
               "preset": preset, "mirrored": mirror, "loop": "open" if open_loop else "closed",
               "clipped_values": path.diagnostics["clipped_total"], **report.to_dict(),
               "iterations_capped": result.iterations_capped, "clipped_commands": result.clipped_commands}
    if out_dir is not None:
        from retarget.viz.plots import plot_tracking

        out = Path(out_dir)
        summary["motion"] = str(path.save(out / "motion.json"))
        summary["plot"] = str(plot_tracking(result, out / "tracking.png",
                                            title=f"{src.name}: target vs executed ({summary['loop']} loop)"))
    return summary
