"""``retarget author``: the authoring operations reachable from the command line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from retarget.cli.main import main
from retarget.library import Library
from retarget.motion.path import JointPath
from retarget.robot import QT_JOINT_NAMES, stock_robot
from retarget.motion.timing import time_motion, verify_motion
from retarget.robot import stock_robot

SAMPLE = Path(__file__).resolve().parents[1] / "retarget" / "data" / "samples" / "Ges01_wavehand.csv"


@pytest.fixture(scope="module")
def timed(tmp_path_factory) -> Path:
    """A short timed motion of the bundled sample (first 1.5 s, linear mapping)."""
    d = tmp_path_factory.mktemp("author")
    raw = d / "raw.json"
    assert main(["run", str(SAMPLE), "--out", str(raw)]) == 0
    m = JointPath.load(raw)
    keep = m.times <= m.times[0] + 1.5
    m = m.replace(times=m.times[keep] - m.times[0], positions=m.positions[keep])
    return time_motion(m, limits=stock_robot("v1").limits).save(d / "timed.json")


def _checked(path: Path) -> JointPath:
    m = JointPath.load(path)
    assert m.is_timed and verify_motion(m, stock_robot("v1").limits).ok
    return m


def _json(capsys) -> dict | list:
    return json.loads(capsys.readouterr().out)


def test_trim_and_segment(timed: Path, tmp_path: Path, capsys) -> None:
    src = JointPath.load(timed)
    out = tmp_path / "trim.json"
    assert main(["author", "trim", str(timed), "--start", "0.5", "--end", "1.5", "--out", str(out), "--json"]) == 0
    s = _json(capsys)
    m = _checked(out)
    assert s["authoring"][-1] == {"op": "trim", "start_s": 0.5, "end_s": 1.5}
    assert s["collision_samples"] == 0 and s["min_clearance_m"] is not None
    assert m.duration_s >= 1.0 - 1e-9  # re-timed to rest at both ends: never faster than the cut
    t_mid = src.times[0] + 0.5
    q_src = [np.interp(t_mid, src.times, src.positions[:, j]) for j in range(8)]
    np.testing.assert_allclose(m.positions[0], q_src, atol=1e-6)  # starts where the cut starts
    pattern = str(tmp_path / "piece_{i}.json")
    half = src.duration_s / 2
    assert main(["author", "segment", str(timed), "--at", f"{half}", "--out", pattern, "--json"]) == 0
    pieces = _json(capsys)
    assert [p["out"] for p in pieces] == [pattern.format(i=1), pattern.format(i=2)]
    a, b = (_checked(Path(p["out"])) for p in pieces)
    np.testing.assert_allclose(a.positions[-1], b.positions[0], atol=1e-6)  # consecutive pieces
    assert main(["author", "segment", str(timed), "--at", "1", "--out", str(tmp_path / "x.json")]) == 2


def test_loop_join_speed_mirror(timed: Path, tmp_path: Path, capsys) -> None:
    src = JointPath.load(timed)
    assert main(["author", "loop", str(timed), "--repeats", "2", "--out", str(tmp_path / "loop.json")]) == 0
    loop = _checked(tmp_path / "loop.json")
    assert loop.duration_s >= 2 * src.duration_s
    assert main(["author", "join", str(timed), str(tmp_path / "loop.json"), "--out", str(tmp_path / "j.json"),
                 "--no-collision-check"]) == 0
    join = _checked(tmp_path / "j.json")
    assert join.duration_s >= src.duration_s + loop.duration_s
    np.testing.assert_allclose(join.positions[-1], loop.positions[-1], atol=1e-9)
    capsys.readouterr()
    assert main(["author", "speed", str(timed), "--factor", "0.5", "--out", str(tmp_path / "s.json"), "--json"]) == 0
    slow = _checked(tmp_path / "s.json")
    assert slow.duration_s >= 2 * src.duration_s - 1e-6
    assert _json(capsys)["authoring"][-1]["op"] == "speed_scale"
    assert main(["author", "mirror", str(timed), "--out", str(tmp_path / "m.json")]) == 0
    mir = _checked(tmp_path / "m.json")
    i, j = QT_JOINT_NAMES.index("RightShoulderPitch"), QT_JOINT_NAMES.index("LeftShoulderPitch")
    np.testing.assert_allclose(mir.positions[:, i], -src.positions[:, j], atol=1e-9)
    np.testing.assert_allclose(mir.positions[:, 0], -src.positions[:, 0], atol=1e-9)


def test_library_names_and_errors(timed: Path, tmp_path: Path, capsys, monkeypatch) -> None:
    lib_dir = tmp_path / "lib"
    monkeypatch.setenv("RETARGET_LIBRARY", str(lib_dir))
    Library(lib_dir).add(stock_robot(), "wave", JointPath.load(timed))
    assert main(["author", "mirror", "wave", "--out", str(tmp_path / "m.json"), "--no-collision-check"]) == 0
    _checked(tmp_path / "m.json")
    capsys.readouterr()
    assert main(["author", "mirror", "nope", "--out", str(tmp_path / "x.json")]) == 2
    assert "valid: wave" in capsys.readouterr().err
    assert main(["author", "trim", "wave", "--end", "100", "--out", str(tmp_path / "x.json")]) == 2
    assert "trim range" in capsys.readouterr().err
    assert not (tmp_path / "x.json").exists()


def test_colliding_result_is_refused_unless_allowed(tmp_path: Path, capsys) -> None:
    """A motion through a pose with the right hand inside the body: every result collides."""
    from retarget.robot import stock_robot

    h = np.asarray(stock_robot("v1").home.copy(), float)
    bad = np.radians([65.4, 6.7, -56.1, -40.3, -87.6, -105.2, -20.0, -36.3])
    assert stock_robot("v1").collision_model.min_clearance(bad).clearance < 0  # known answer: Body / RightHand overlap
    path = JointPath(QT_JOINT_NAMES, np.linspace(0, 3, 3), np.vstack([h, bad, h]), method="test")
    f = time_motion(path, limits=stock_robot("v1").limits).save(tmp_path / "m.json")
    out = tmp_path / "mirror.json"
    assert main(["author", "mirror", str(f), "--out", str(out)]) == 2
    assert "inside a margin" in capsys.readouterr().err and not out.exists()
    assert main(["author", "mirror", str(f), "--out", str(out), "--allow-collision", "--json"]) == 0
    assert _json(capsys)["collision_samples"] > 0 and out.exists()


def test_speed_says_the_factor_reached_and_why(timed: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "fast.json"
    assert main(["author", "speed", str(timed), "--factor", "4", "--out", str(out), "--no-collision-check"]) == 0
    text = capsys.readouterr().out
    src, got = JointPath.load(timed), _checked(out)
    reached = src.duration_s / got.duration_s
    assert reached < 4  # optimally timed already: it cannot go 4x faster ...
    assert f"reached {reached:.2f}x of the asked 4x" in text and "limit" in text  # ... and it says so


def test_trim_error_names_the_motion_file(timed: Path, tmp_path: Path, capsys) -> None:
    assert main(["author", "trim", str(timed), "--start", "5", "--end", "90", "--out", str(tmp_path / "x.json")]) == 2
    err = capsys.readouterr().err
    assert str(timed) in err and "Ges01_wavehand" not in err


def test_execute_plot_draws_target_vs_executed_per_joint(timed: Path, tmp_path: Path, capsys) -> None:
    png = tmp_path / "exec.png"
    assert main(["execute", str(timed), "--plot", str(png), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["plot"] == str(png) and png.stat().st_size > 10_000
    assert Path(res["clearance_plot"]).stat().st_size > 1000
