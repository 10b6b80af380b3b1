"""Regression tests for the adversarial review (issue 10): limits only from the active robot
profile, schemas at the edges, a library that refuses and never races, bounded work, one-line
errors, checked outputs. Each test replays one attack and checks it is refused or handled."""

from __future__ import annotations

import errno
import json
import multiprocessing
import os
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from retarget.cli.main import main
from retarget.errors import InputError, RetargetError, VerificationError
from retarget.library import Library
from retarget.motion.path import JointPath
from retarget.robot import QT_JOINT_NAMES, Robot, RobotProfile, stock_robot
from retarget.motion.timing import time_motion
from retarget.robot import stock_robot

SAMPLE = Path(__file__).resolve().parents[1] / "retarget" / "data" / "samples" / "Ges01_wavehand.csv"


def _clear_timed(shift: float = 0.3) -> JointPath:
    """Head and both arms' pitch moving about home: inside the limits, clear of the body; timed
    under the active profile."""
    q1 = stock_robot("v1").home.copy()
    q1[[1, 2, 5]] += [0.2, shift, shift]
    return time_motion(JointPath(QT_JOINT_NAMES, [0.0, 1.0], np.vstack([stock_robot("v1").home.copy(), q1]), method="test"), limits=stock_robot("v1").limits)


@pytest.fixture(scope="module")
def clear(tmp_path_factory) -> Path:
    return _clear_timed().save(tmp_path_factory.mktemp("clear") / "clear.json")


@pytest.fixture(scope="module")
def entry_text(tmp_path_factory, clear: Path) -> str:
    root = tmp_path_factory.mktemp("entry")
    Library(root).add(stock_robot(), "m", JointPath.load(clear))
    return (root / "m.json").read_text()


def _one_line_error(capsys, code: int, *needles: str) -> str:
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    for n in needles:
        assert n in err, err
    return err


# --------------------------------------------------------------------------- one source of limits
def test_motion_cannot_choose_its_own_limits(tmp_path: Path, capsys) -> None:
    """diagnostics.robot_profile.limits_file pointing at a permissive YAML is provenance only."""
    loose = tmp_path / "loose.yaml"
    loose.write_text("units: degrees\njoints:\n" + "".join(
        f"  {j}: {{lower: -179, upper: 179, velocity: 700, acceleration: 9000}}\n" for j in QT_JOINT_NAMES))
    m = JointPath(QT_JOINT_NAMES, [0.0, 1.0], np.vstack([stock_robot("v1").home.copy(), stock_robot("v1").home.copy() + 0.1]),
                  diagnostics={"robot_profile": {"variant": "v1", "limits_file": str(loose)}})
    src, out = m.save(tmp_path / "m.json"), tmp_path / "t.json"
    assert main(["time", str(src), "--out", str(out), "--no-collision-check"]) == 0
    timed = JointPath.load(out)
    np.testing.assert_allclose(timed.velocity_limits, stock_robot("v1").limits.velocity)  # the stock V1 limits
    assert timed.diagnostics["timing"]["robot_profile"]["limits_file"] is None


def test_failed_limits_file_is_not_echoed(tmp_path: Path, capsys) -> None:
    secret = tmp_path / "secret.yaml"
    secret.write_text("token: [SECRET-VALUE-42\n  : : {\n")
    code = main(["--limits", str(secret), "run", str(SAMPLE), "--out", str(tmp_path / "x.json")])
    err = _one_line_error(capsys, code, "secret.yaml", "line")
    assert "SECRET" not in err
    secret.write_text("joints:\n  HeadYaw: {velocity: SECRET-VALUE-42}\n")
    err = _one_line_error(capsys, main(["--limits", str(secret), "run", str(SAMPLE), "--out",
                                        str(tmp_path / "x.json")]), "HeadYaw")
    assert "SECRET" not in err


def test_one_robot_value_owns_every_part(tmp_path: Path) -> None:
    from retarget.backends.ros.limits import command_limits
    from retarget.execution.limits import joint_limits
    from retarget.mapping.optimised.problem import robot_parts

    robot = stock_robot("v2")
    assert isinstance(robot, Robot) and robot.profile.variant == "v2"
    assert robot is stock_robot("v2") and robot == Robot(RobotProfile("v2"))
    np.testing.assert_array_equal(command_limits(robot).upper, robot.limits.upper)
    np.testing.assert_array_equal(joint_limits(robot.limits)[1], robot.limits.upper)
    reversed_model_names = QT_JOINT_NAMES[::-1]
    np.testing.assert_array_equal(robot.home_in(reversed_model_names), robot.home[::-1])
    model, collision, q_home, lim = robot_parts(robot)
    assert model is robot.model and collision is robot.collision_model
    np.testing.assert_array_equal(q_home, robot.home)
    np.testing.assert_array_equal(lim.upper, robot.limits.upper)
    assert np.isclose(robot.limits.upper[0], np.radians(60.0))
    with pytest.raises(Exception):
        robot.profile = RobotProfile()  # frozen
    with pytest.raises(ValueError):
        robot.home[0] = 1.0  # read-only
    assert not hasattr(robot.collision_model, "_robot_context")  # nothing written onto solvers objects


# --------------------------------------------------------------------------- schemas at the edges
MOTION_ATTACKS = {
    "diagnostics not an object": ({"diagnostics": 5}, "diagnostics"),
    "labels a number": ({"labels": 5}, "labels"),
    "velocity_limits a string": ({"velocity_limits": "fast"}, "velocity_limits"),
    "velocity_limits of wrong length": ({"velocity_limits": [1, 2]}, "velocity_limits"),
    "strings as positions": ({"positions": [["0.1"] * 8, [0.0] * 8]}, "positions"),
    "duplicate joint": ({"joint_names": ["HeadYaw"] * 8}, "HeadYaw"),
    "times in microseconds": ({"times": [0.0, 5e6]}, "RETARGET_MAX_DURATION_S"),
    "an 11.6-day gap": ({"times": [0.0, 11.6 * 86400]}, "RETARGET_MAX_"),
    "all-equal times": ({"times": [2.0, 2.0]}, "equal"),
}


@pytest.mark.parametrize("attack", MOTION_ATTACKS)
def test_bad_motion_fields_are_one_line_errors(attack: str, tmp_path: Path, capsys) -> None:
    change, needle = MOTION_ATTACKS[attack]
    d = {"format": "retarget.motion", "version": 1, "joint_names": list(QT_JOINT_NAMES), "times": [0.0, 1.0],
         "positions": [stock_robot("v1").home.tolist()] * 2, **change}
    f = tmp_path / "m.json"
    f.write_text(json.dumps(d))
    with pytest.raises(InputError, match=needle):
        JointPath.load(f)
    _one_line_error(capsys, main(["time", str(f), "--out", str(tmp_path / "o.json")]), "m.json", needle)
    assert not (tmp_path / "o.json").exists()


def test_deep_nesting_is_refused(tmp_path: Path, capsys) -> None:
    f = tmp_path / "deep.json"
    f.write_text('{"format": "retarget.motion", "diagnostics": ' + "[" * 100_000 + "]" * 100_000 + "}")
    _one_line_error(capsys, main(["time", str(f), "--out", str(tmp_path / "o.json")]), "nested")
    f.write_text(json.dumps({"format": "retarget.motion", "joint_names": list(QT_JOINT_NAMES), "times": [0.0],
                             "positions": [[0.0] * 8], "diagnostics": json.loads("[" * 200 + "]" * 200)}))
    with pytest.raises(InputError, match="nested"):
        JointPath.load(f)


def test_old_motion_files_still_load(tmp_path: Path) -> None:
    """A file written by the format's first writers: no version/robot/diagnostics, null strings."""
    f = tmp_path / "old.json"
    f.write_text(json.dumps({"format": "retarget.motion", "joint_names": list(QT_JOINT_NAMES),
                             "times": [0, 1], "positions": [[0] * 8, [0.1] * 8], "method": None, "source": None,
                             "labels": ["a", None]}))
    m = JointPath.load(f)
    assert m.robot == "qtrobot-v1" and m.method == "" and m.diagnostics == {} and m.labels == ("a", None)
    assert JointPath.load(m.save(tmp_path / "again.json")).n_frames == 2


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(doc=st.recursive(st.none() | st.booleans() | st.floats() | st.integers() | st.text(max_size=5),
                        lambda kids: st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=5), kids, max_size=4),
                        max_leaves=20),
       key=st.sampled_from(["joint_names", "times", "positions", "diagnostics", "labels", "velocity_limits",
                            "robot", "version", "method"]))
def test_motion_loader_fuzz(doc, key: str) -> None:
    """Any value in any field: a JointPath or one InputError, never another exception."""
    d = {"format": "retarget.motion", "joint_names": list(QT_JOINT_NAMES), "times": [0.0, 1.0],
         "positions": [[0.0] * 8, [0.1] * 8], key: doc}
    try:
        m = JointPath.from_dict(json.loads(json.dumps(d)), file="fuzz.json")
    except InputError as exc:
        assert "\n" not in str(exc)
        return
    assert m.positions.shape == (m.n_frames, len(m.joint_names)) and np.all(np.isfinite(m.positions))


# --------------------------------------------------------------------------- the library
def test_library_checks_under_the_active_profile(tmp_path: Path) -> None:
    lib = Library(tmp_path / "lib")
    good = _clear_timed()
    fast = good.replace(times=good.times / 100, velocity_limits=np.full(8, 1e9), acceleration_limits=np.full(8, 1e9))
    with pytest.raises(VerificationError, match="velocity .* exceeds its limit"):
        lib.add(stock_robot(), "fast", fast)
    out_of_range = good.replace(positions=good.positions + [np.radians(100), 0, 0, 0, 0, 0, 0, 0])
    with pytest.raises(VerificationError, match="HeadYaw up to .* outside the joint limits"):
        lib.add(stock_robot(), "wide", out_of_range)
    missing = JointPath(QT_JOINT_NAMES[:7], good.times, good.positions[:, :7],
                        velocity_limits=good.velocity_limits[:7], acceleration_limits=good.acceleration_limits[:7])
    with pytest.raises(VerificationError, match="lacks joint.*LeftElbowRoll"):
        lib.add(stock_robot(), "missing", missing)
    typo = good.replace(joint_names=("HeadYawn",) + QT_JOINT_NAMES[1:])
    with pytest.raises(VerificationError, match="HeadYawn"):
        lib.add(stock_robot(), "typo", typo)
    entry = lib.add(stock_robot(), "forced", fast, force=True)
    assert entry.verification["forced"] and Library(tmp_path / "lib").get("forced").verification["forced"]
    assert not lib.add(stock_robot(), "good", good).verification["forced"]
    assert lib.names() == ["forced", "good"]
    with pytest.raises(VerificationError, match="velocity"):  # exports use the active limits too
        lib.export(stock_robot(), "forced", "ros", tmp_path / "r.json")
    assert not (tmp_path / "r.json").exists()


def _add_worker(args: tuple[str, str, object]) -> str:
    root, motion_file, barrier = args
    motion = JointPath.load(motion_file)
    barrier.wait()
    try:
        Library(root).add(stock_robot(), "same", motion)
        return "added"
    except RetargetError as exc:
        return str(exc)


def test_concurrent_adds_store_exactly_one(tmp_path: Path, clear: Path) -> None:
    ctx = multiprocessing.get_context("fork")
    n = 8
    with ctx.Manager() as manager:
        barrier = manager.Barrier(n)
        with ctx.Pool(n) as pool:
            results = pool.map(_add_worker, [(str(tmp_path / "lib"), str(clear), barrier)] * n)
    assert results.count("added") == 1, results
    assert all("already exists" in r or "someone else" in r for r in results if r != "added"), results
    assert sorted(p.name for p in (tmp_path / "lib").iterdir()) == ["same.json"]  # no temporaries left
    assert Library(tmp_path / "lib").get("same").motion.n_frames == JointPath.load(clear).n_frames


def test_source_must_be_a_regular_recording(tmp_path: Path, clear: Path) -> None:
    lib, motion = Library(tmp_path / "lib"), JointPath.load(clear)
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    start = time.monotonic()
    with pytest.raises(InputError, match="not a regular file"):
        lib.add(stock_robot(), "m", motion, source_demonstration=str(fifo))
    with pytest.raises(InputError, match="not a regular file"):
        lib.add(stock_robot(), "m", motion, source_demonstration="/dev/zero")
    assert time.monotonic() - start < 30  # refused before opening: no hang
    (tmp_path / "notes.txt").write_text("not a recording")
    with pytest.raises(InputError, match="unrecognised"):
        lib.add(stock_robot(), "m", motion, source_demonstration=str(tmp_path / "notes.txt"))
    # the motion's own `source` is never opened nor copied
    entry = lib.add(stock_robot(), "m", motion.replace(source=str(SAMPLE)))
    assert entry.demonstration is None and entry.source_hash is None and entry.source_demonstration == str(SAMPLE)
    assert lib.names() == ["m"]


def test_stale_temporaries_are_cleaned_fresh_ones_kept(tmp_path: Path, clear: Path) -> None:
    lib = Library(tmp_path)
    old, fresh = tmp_path / ".x.json.old.tmp", tmp_path / ".y.json.new.tmp"
    old.write_text("{")
    fresh.write_text("{")
    os.utime(old, (time.time() - 3600, time.time() - 3600))
    lib.add(stock_robot(), "m", JointPath.load(clear))
    assert not old.exists() and fresh.exists()


@pytest.mark.parametrize("code,needle", [(errno.EROFS, "read-only"), (errno.ENOSPC, "full disk"),
                                         (errno.EACCES, "not writable")])
def test_unwritable_library_folder_is_one_line(code: int, needle: str, tmp_path: Path, clear: Path, capsys,
                                               monkeypatch) -> None:
    import tempfile

    def refuse(*_a, **_k):
        raise OSError(code, os.strerror(code))

    monkeypatch.setattr(tempfile, "mkstemp", refuse)
    _one_line_error(capsys, main(["library", "--library", str(tmp_path / "lib"), "add", "m", str(clear)]), needle)


def test_library_path_that_is_a_file(tmp_path: Path, clear: Path, capsys) -> None:
    f = tmp_path / "lib"
    f.write_text("")
    for action in (["add", "m", str(clear)], ["list"]):
        _one_line_error(capsys, main(["library", "--library", str(f), *action]), "is a file")


# --------------------------------------------------------------------------- recordings: bounds
def _kinect_v2(path: Path, ticks: list[int]) -> Path:
    rows = []
    for t in ticks:
        rows.append(",".join([str(t)] + ["0.1,0.2,2.0,2"] * 25))
    path.write_text("\n".join(rows) + "\n")
    return path


def test_recording_gap_equal_times_and_size_are_bounded(tmp_path: Path, capsys, monkeypatch) -> None:
    from retarget.skeleton.readers import load

    day = 86400 * 10**7  # Kinect v2 ticks are 100 ns
    gap = _kinect_v2(tmp_path / "gap.csv", [0, 10**5, int(11.6 * day)])
    with pytest.raises(InputError, match="RETARGET_MAX_"):
        load(gap, format="kinect_v2")
    with pytest.raises(InputError, match="timestamps are equal"):
        load(_kinect_v2(tmp_path / "eq.csv", [5, 5, 5]), format="kinect_v2")
    monkeypatch.setenv("RETARGET_MAX_FILE_MB", "0.001")
    with pytest.raises(InputError, match="RETARGET_MAX_FILE_MB"):
        load(SAMPLE)
    _one_line_error(capsys, main(["run", str(SAMPLE), "--out", str(tmp_path / "o.json")]), "RETARGET_MAX_FILE_MB")
    monkeypatch.setenv("RETARGET_MAX_DURATION_S", "1e7")  # the override works
    monkeypatch.delenv("RETARGET_MAX_FILE_MB")
    monkeypatch.setenv("RETARGET_MAX_GAP_S", str(12 * 86400))
    assert load(gap, format="kinect_v2").duration_s == pytest.approx(11.6 * 86400)


def test_timing_sample_count_is_capped(monkeypatch) -> None:
    monkeypatch.setenv("RETARGET_MAX_TIMING_SAMPLES", "100")
    with pytest.raises(InputError, match="RETARGET_MAX_TIMING_SAMPLES"):
        _clear_timed()


@pytest.mark.parametrize("frames", [1, 2])
def test_one_and_two_frame_recordings_with_the_optimised_method(frames: int, tmp_path: Path) -> None:
    rec = tmp_path / "short.csv"
    rec.write_text("".join(SAMPLE.read_text().splitlines(keepends=True)[:frames]))
    out = tmp_path / "o.json"
    assert main(["run", str(rec), "--method", "optimised", "--mode", "streaming", "--out", str(out)]) == 0
    assert JointPath.load(out).n_frames == frames


# --------------------------------------------------------------------------- outputs
def test_outputs_are_checked_before_the_work(tmp_path: Path, capsys, monkeypatch) -> None:
    rec = tmp_path / "in.csv"
    rec.write_bytes(SAMPLE.read_bytes())
    _one_line_error(capsys, main(["run", str(rec), "--out", str(rec)]), "also an input")
    assert rec.read_bytes() == SAMPLE.read_bytes()
    _one_line_error(capsys, main(["run", str(rec), "--out", str(tmp_path)]), "is a directory")
    _one_line_error(capsys, main(["run", str(rec), "--out", str(tmp_path / "no" / "x.json")]), "--mkdir")
    assert not (tmp_path / "no").exists()
    assert main(["run", str(rec), "--out", str(tmp_path / "no" / "x.json"), "--mkdir"]) == 0
    import retarget.evaluation.compare as compare

    monkeypatch.setattr(compare, "compare_files", lambda *a, **k: pytest.fail("compare ran before the check"))
    (tmp_path / "existing").write_text("keep me")
    _one_line_error(capsys, main(["compare", str(rec), "--out", str(tmp_path / "existing")]), "not a folder")  # noqa: E501
    assert (tmp_path / "existing").read_text() == "keep me"


def test_execute_of_a_too_fast_motion_fails(tmp_path: Path, clear: Path, capsys) -> None:
    good = JointPath.load(clear)
    fast = good.replace(times=good.times / 20, velocity_limits=np.full(8, 1e9), acceleration_limits=np.full(8, 1e9))
    f = fast.save(tmp_path / "fast.json")
    assert main(["execute", str(f)]) == 1
    assert "fails the verdict" in capsys.readouterr().err
    assert main(["execute", str(clear)]) == 0


def test_messages_are_one_bounded_line(tmp_path: Path, capsys) -> None:
    """A file that is not what it claims is never reproduced in the message."""
    bvh = tmp_path / "x.bvh"
    bvh.write_text("HIERARCHY\nROOT Hips\n{\n  OFFSET " + "SECRET " * 2000 + "\n}\n")
    code = main(["inspect", str(bvh)])
    err = _one_line_error(capsys, code, "x.bvh")
    assert len(err) < 1100 and err.count("SECRET") < 100


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(key=st.sampled_from(["name", "motion", "parameters", "robot", "created", "content_hash", "verification",
                            "demonstration", "format"]),
       value=st.none() | st.integers() | st.text(max_size=4) | st.lists(st.integers(), max_size=3)
       | st.dictionaries(st.text(max_size=3), st.integers(), max_size=2))
def test_library_entry_loader_fuzz(key: str, value, tmp_path_factory, entry_text: str) -> None:
    """Any value in any field of an entry: a valid entry or one RetargetError, never another exception."""
    root = tmp_path_factory.mktemp("fuzz")
    lib = Library(root)
    f = root / "m.json"
    d = json.loads(entry_text)
    d[key] = value
    f.write_text(json.dumps(d))
    try:
        entry = lib.get("m")
    except RetargetError as exc:
        assert "\n" not in str(exc)
        return
    assert entry.motion.n_frames > 1 and isinstance(entry.parameters, dict)


def test_authoring_retimes_under_the_active_limits_not_the_files(clear: Path) -> None:
    from retarget.motion import authoring
    from retarget.motion.timing import verify_motion

    good = JointPath.load(clear)
    claims = good.replace(times=good.times / 4, velocity_limits=np.full(8, 1e9), acceleration_limits=np.full(8, 1e9))
    out = authoring.speed_scale(claims, 1.0, limits=stock_robot("v1").limits)
    assert verify_motion(out, stock_robot("v1").limits).ok  # slowed to what the profile allows, not timed at the claimed 1e9
    np.testing.assert_allclose(out.velocity_limits, stock_robot("v1").limits.velocity)
