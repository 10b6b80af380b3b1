"""Robot profile from the command line: ``retarget [--robot-variant] [--limits] [--calibration] COMMAND``.

One mechanism for every command: the global options (or ``RETARGET_*`` variables) build a
``retarget.robot.RobotProfile`` that the loaders use while the command runs, and every motion
written records it.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from retarget.cli.main import main
from retarget.errors import UnknownNameError
from retarget.robot import (ENV_CALIBRATION, ENV_LIMITS, ENV_VARIANT, QT_JOINT_NAMES, RobotProfile, profile_change_note,
                            robot_for, stock_robot)

SAMPLE = Path(__file__).resolve().parents[1] / "retarget" / "data" / "samples" / "Ges06_chickenwing.csv"  # reaches beyond the V2 elbow and shoulder-roll ranges under V1


@pytest.fixture(autouse=True)
def _no_profile_env(monkeypatch) -> None:
    for name in (ENV_VARIANT, ENV_LIMITS, ENV_CALIBRATION):
        monkeypatch.delenv(name, raising=False)


def _deg(d: dict, joint: str) -> np.ndarray:
    return np.degrees(np.array(d["positions"])[:, d["joint_names"].index(joint)])


@pytest.fixture(scope="module")
def v2_motion(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("profile") / "v2.json"
    assert main(["--robot-variant", "v2", "run", str(SAMPLE), "--out", str(out)]) == 0
    return out


def _slow_limits(tmp_path: Path) -> Path:
    f = tmp_path / "slow.yaml"
    f.write_text("units: degrees\njoints:\n"
                 + "".join(f"  {j}: {{velocity: 15.0, acceleration: 40.0}}\n"
                           for j in ("RightShoulderPitch", "RightShoulderRoll", "RightElbowRoll")))
    return f


def test_run_under_v2_keeps_v2_limits_and_labels_the_motion(v2_motion: Path) -> None:
    d = json.loads(v2_motion.read_text())
    assert d["robot"] == "qtrobot-v2"
    assert d["diagnostics"]["robot_profile"] == {"robot": "qtrobot-v2", "variant": "v2", "limits_file": None,
                                                 "calibration_file": None}
    tol = 1e-9
    assert np.all(np.abs(_deg(d, "HeadYaw")) <= 60.0 + tol)
    for side in ("Right", "Left"):
        assert np.all(_deg(d, f"{side}ShoulderRoll") <= -5.0 + tol)
        elbow = _deg(d, f"{side}ElbowRoll")
        assert np.all((elbow >= -80.0 - tol) & (elbow <= -5.0 + tol))
    # the V1 run of the same recording does leave the V2 ranges (so the test can fail)
    from retarget.mapping import get_method
    from retarget.skeleton.cleaning import clean
    from retarget.skeleton.readers import load

    v1 = stock_robot("v1").stamp(get_method("linear")(stock_robot("v1"), clean(load(SAMPLE))))
    assert v1.robot == "qtrobot-v1"
    v2 = stock_robot("v2").limits.reordered(v1.joint_names)
    assert np.any((v1.positions < v2.lower - 1e-6) | (v1.positions > v2.upper + 1e-6))


def test_environment_sets_the_profile_and_the_option_wins(monkeypatch, tmp_path) -> None:
    monkeypatch.setenv(ENV_VARIANT, "v2")
    out = tmp_path / "env.json"
    assert main(["run", str(SAMPLE), "--out", str(out)]) == 0
    assert json.loads(out.read_text())["robot"] == "qtrobot-v2"
    assert main(["--robot-variant", "v1", "run", str(SAMPLE), "--out", str(out), "--overwrite"]) == 0
    assert json.loads(out.read_text())["robot"] == "qtrobot-v1"
    # nothing outlives the command: without the variable there is no configured profile
    monkeypatch.delenv(ENV_VARIANT)
    assert RobotProfile.from_env() is None and np.isclose(stock_robot("v1").limits.upper[0], np.radians(90.0))


def test_bad_variant_lists_the_valid_names(monkeypatch, tmp_path, capsys) -> None:
    with pytest.raises(SystemExit) as info:
        main(["--robot-variant", "v3", "run", str(SAMPLE), "--out", str(tmp_path / "x.json")])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "v3" in err and "v1" in err and "v2" in err
    monkeypatch.setenv(ENV_VARIANT, "v7")
    assert main(["run", str(SAMPLE), "--out", str(tmp_path / "x.json")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and ENV_VARIANT in err and "v7" in err and "v1, v2" in err
    with pytest.raises(UnknownNameError):
        RobotProfile("v3")


def test_missing_limits_file_is_named(tmp_path, capsys) -> None:
    missing = tmp_path / "nope.yaml"
    assert main(["--limits", str(missing), "run", str(SAMPLE), "--out", str(tmp_path / "x.json")]) == 2
    err = capsys.readouterr().err
    assert "nope.yaml" in err and "Traceback" not in err


def test_limits_override_file_changes_the_timing_and_is_recorded(v2_motion: Path, tmp_path, capsys) -> None:
    slow = _slow_limits(tmp_path)
    stock, slowed = tmp_path / "stock.json", tmp_path / "slow.json"
    assert main(["time", str(v2_motion), "--out", str(stock), "--no-collision-check", "--smooth", "0"]) == 0
    assert main(["--robot-variant", "v2", "--limits", str(slow), "time", str(v2_motion), "--out", str(slowed),
                 "--no-collision-check", "--smooth", "0"]) == 0
    a, b = json.loads(stock.read_text()), json.loads(slowed.read_text())
    # without options the active profile (stock V1) times it, never the one the motion records
    # (a motion file cannot choose its limits); the difference is reported
    assert a["robot"] == "qtrobot-v1" and a["diagnostics"]["timing"]["robot_profile"]["variant"] == "v1"
    assert "made for qtrobot-v2, timed under qtrobot-v1" in capsys.readouterr().err
    k = b["joint_names"].index("RightShoulderPitch")
    assert b["velocity_limits"][k] == pytest.approx(np.radians(15.0))
    assert a["velocity_limits"][k] == pytest.approx(stock_robot("v1").limits.velocity[k])
    assert b["times"][-1] > 1.5 * a["times"][-1]
    assert b["diagnostics"]["timing"]["robot_profile"]["limits_file"] == str(slow.resolve())
    assert b["diagnostics"]["robot_profile"]["variant"] == "v2"  # what the motion was made under stays


def test_timed_motion_reverified_under_other_limits_says_so(v2_motion: Path, tmp_path, capsys) -> None:
    from retarget.motion.path import JointPath

    timed = tmp_path / "timed.json"
    assert main(["time", str(v2_motion), "--out", str(timed), "--no-collision-check"]) == 0
    path = JointPath.load(timed)
    assert profile_change_note(path, stock_robot("v1")) is None  # same profile: silent
    slow = _slow_limits(tmp_path)
    capsys.readouterr()
    # too fast for the slower limits: said so, and a non-zero exit (docs/safety.md)
    assert main(["--robot-variant", "v2", "--limits", str(slow), "execute", str(timed), "--json"]) == 1
    cap = capsys.readouterr()
    assert "fails the verdict" in cap.err
    assert "timed under qtrobot-v1" in cap.err and "slow.yaml" in cap.err and "RightShoulderPitch" in cap.err
    assert json.loads(cap.out)["robot_profile_notes"]
    assert main(["--robot-variant", "v2", "play", str(timed), "--dry-run", str(tmp_path / "dry.json")]) in (0, 2)
    assert "timed under qtrobot-v1" in capsys.readouterr().out
    # under its own profile: no note, and its speeds pass; the verdict still fails it on clearance
    # (the paper's linear mapping of this wave drives the forearm through the head)
    assert main(["execute", str(timed), "--json"]) == 1
    cap = capsys.readouterr()
    out = json.loads(cap.out)
    assert "timed under" not in cap.err and out["robot_profile_notes"] == []
    assert all("clearance" in p for p in out["verdict"]["problems"])


def test_run_calibration_alias_and_global_option_agree(tmp_path) -> None:
    cal = tmp_path / "robot.yaml"
    cal.write_text("units: degrees\njoints:\n  RightShoulderRoll: {zero_offset: 0.0, lower: -50.0, upper: 5.0}\n")
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    assert main(["run", str(SAMPLE), "--calibration", str(cal), "--out", str(a)]) == 0
    assert main(["--calibration", str(cal), "run", str(SAMPLE), "--out", str(b)]) == 0
    da, db = json.loads(a.read_text()), json.loads(b.read_text())
    assert da["positions"] == db["positions"] and _deg(da, "RightShoulderRoll").min() >= -50.0 - 1e-9
    assert da["diagnostics"]["robot_profile"]["calibration_file"] == str(cal.resolve())
    other = tmp_path / "other.yaml"
    other.write_text(cal.read_text())
    assert main(["--calibration", str(other), "run", str(SAMPLE), "--calibration", str(cal), "--out", str(a)]) == 2


def test_a_profile_with_files_gives_its_robot_those_limits(tmp_path) -> None:
    slow = _slow_limits(tmp_path)
    robot = robot_for(RobotProfile("v2", limits=str(slow)))
    lim, model = robot.limits, robot.model
    assert np.isclose(lim.upper[0], np.radians(60.0))
    assert np.isclose(lim.velocity[2], np.radians(15.0))
    assert np.allclose(model.upper, lim.upper)
    assert robot.collision_model.model is model  # one robot: its collision model is on its own model
    assert np.isclose(stock_robot("v1").limits.velocity[2], np.radians(60.0))  # other robots are untouched
    assert robot_for(None) is stock_robot("v1") and robot_for(RobotProfile("v2")) is stock_robot("v2")


def test_retarget_robot_has_no_ambient_state() -> None:
    """The robot is a value passed in: no ContextVar anywhere in the project, none of the old
    argument-less accessors (or the shim that filled a missing robot argument) in
    ``retarget.robot``, and no module importing one."""
    import ast

    import retarget.robot as robot_module

    gone = {"active_context", "using_context", "load_model", "load_limits", "load_collision_model",
            "home_pose", "batch_clearance", "takes_robot", "active_profile", "using_profile",
            "configured_profile", "profile_for_motion", "context_for", "RobotContext"}
    assert not gone & set(vars(robot_module)), f"ambient accessors are back: {sorted(gone & set(vars(robot_module)))}"
    root = Path(robot_module.__file__).resolve().parents[2]
    importers, contextvars_users = set(), set()
    for package in ("retarget", "solvers"):
        for f in sorted((root / package).rglob("*.py")):
            rel = f.relative_to(root).as_posix()
            for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
                if isinstance(node, ast.ImportFrom) and node.module == "retarget.robot":
                    if any(a.name in gone for a in node.names):
                        importers.add(rel)
                if isinstance(node, (ast.Import, ast.ImportFrom)):
                    names = [a.name for a in node.names] + [getattr(node, "module", None) or ""]
                    if "contextvars" in names:
                        contextvars_users.add(rel)
    assert not importers, f"modules importing a removed ambient accessor: {sorted(importers)}"
    assert not contextvars_users, f"ambient state (contextvars) in: {sorted(contextvars_users)}"


def test_functions_that_need_the_robot_require_it() -> None:
    """Nothing falls back to a default robot: a missing robot or limits is a caller's error, now."""
    from retarget.backends.ros.limits import command_limits
    from retarget.mapping.linear import retarget_linear
    from retarget.motion.path import JointPath
    from retarget.motion.timing import motion_limits, time_motion

    path = JointPath(QT_JOINT_NAMES, np.array([0.0, 1.0]), np.zeros((2, 8)))
    with pytest.raises(TypeError):
        time_motion(path)  # no limits keyword
    with pytest.raises(TypeError):
        motion_limits(path, None)
    with pytest.raises(TypeError):
        command_limits()
    with pytest.raises(TypeError):
        retarget_linear(object())  # a demonstration where the robot belongs
