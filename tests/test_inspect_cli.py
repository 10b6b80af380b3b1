"""``retarget inspect``: text and JSON reports, errors as one line, cheap import."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from conftest import DATA, requires_shared
from retarget.cli.main import main

REQUIRED_KEYS = {"format", "frames", "fps", "duration_s", "joints", "repaired_frames", "repairs", "kind",
                 "segments"}


def run_json(capsys, *args: str) -> dict:
    assert main(["inspect", *args, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_json_report_of_the_sample(capsys, sample_path) -> None:
    r = run_json(capsys, str(sample_path))
    assert REQUIRED_KEYS <= set(r)
    assert r["format"] == "kinect_v2" and r["kind"] == "motion" and r["frames"] == 154
    assert 30.0 < r["fps"] < 30.6 and r["duration_s"] == pytest.approx(5.1669, abs=1e-3)
    assert "right_hand" in r["joints"] and "head" in r["joints"]
    assert r["repaired_frames"] == sorted({rep["frame"] for rep in r["repairs"] if rep["frame"] >= 0})
    for seg in r["segments"]:
        assert 0 <= seg["start"] < seg["stop"] <= r["frames"]


def test_text_report(capsys, sample_path) -> None:
    assert main(["inspect", str(sample_path)]) == 0
    out = capsys.readouterr().out
    for word in ("kinect_v2", "154", "Hz", "joints", "cleaning", "segments"):
        assert word in out


def test_format_override_and_errors(capsys, sample_path, tmp_path) -> None:
    assert run_json(capsys, str(sample_path), "--format", "kinect_v2")["format"] == "kinect_v2"
    assert main(["inspect", str(sample_path), "--format", "msr_action3d"]) == 2
    assert "expected 4 values" in capsys.readouterr().err
    assert main(["inspect", str(sample_path), "--format", "nope"]) == 2
    err = capsys.readouterr().err
    assert "unknown format 'nope'" in err and "kinect_v2" in err and "bvh" in err
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    assert main(["inspect", str(empty)]) == 2
    assert "empty" in capsys.readouterr().err


def test_without_cleaning_module_reports_no_repairs(capsys, sample_path, monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "retarget.skeleton.cleaning", None)  # import now fails
    r = run_json(capsys, str(sample_path))
    assert r["repairs"] == [] and r["repaired_frames"] == [] and r["cleaning"].startswith("cleaning unavailable")


def test_canonical_file_round_trip_through_inspect(capsys, sample_path, tmp_path) -> None:
    from retarget.skeleton.readers import load, save_canonical

    path = save_canonical(load(sample_path), tmp_path / "s.skel.json")
    r = run_json(capsys, str(path))
    assert r["format"] == "canonical" and r["frames"] == 154


@requires_shared
def test_msrc12_report_has_dropped_untracked_frames_and_labelled_segments(capsys) -> None:
    r = run_json(capsys, str(DATA / "msrc12" / "P1_1_1_p19.csv"))
    assert r["format"] == "msrc12" and r["action_points"] == 10
    assert set(range(20)) <= set(r["repaired_frames"])  # the 20 leading all-zero frames
    if r["cleaning"] == "ran":
        assert any(rep["reason"] == "untracked" for rep in r["repairs"])
    if r["segmentation"] == "labels":
        assert len(r["segments"]) == 10


def test_module_imports_only_the_standard_library() -> None:
    code = ("import sys; import retarget.cli.cmd_inspect; "
            "bad = [m for m in ('numpy', 'scipy', 'pinocchio', 'casadi', 'matplotlib') if m in sys.modules]; "
            "print(bad); sys.exit(1 if bad else 0)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_key_poses_report_no_rate_or_duration(capsys, sample_path, tmp_path) -> None:
    """A set of independent poses has no clock: fps/duration_s are null, poses counts them."""
    import numpy as np

    from retarget.skeleton.readers import load, save_canonical

    demo = load(sample_path)
    poses = demo.select_frames(np.array([0, 40, 80, 120]))
    poses = poses.replace(kind="key_poses", times=np.arange(4.0), labels=tuple(f"pose{k}" for k in range(4)))
    path = save_canonical(poses, tmp_path / "poses.skel.json")
    r = run_json(capsys, str(path))
    assert r["kind"] == "key_poses"
    assert r["fps"] is None and r["duration_s"] is None
    assert r["poses"] == 4 and r["frames"] == 4
    assert main(["inspect", str(path)]) == 0
    text = capsys.readouterr().out
    assert "4 key poses" in text and " Hz" not in text
    # a motion keeps its rate and duration and has no pose count
    motion = run_json(capsys, str(sample_path))
    assert motion["fps"] > 0 and motion["duration_s"] > 0 and "poses" not in motion
