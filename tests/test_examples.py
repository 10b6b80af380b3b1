"""Every script in examples/ runs as a user runs it: a subprocess, exit code 0, the files and lines it promises.

Inputs are kept short (the first 2 s of the bundled Kinect v2 wave), the motion library is a
temporary ``RETARGET_LIBRARY`` and every output goes to a temporary folder. What the scripts
write is read back and checked, not just found.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import PAPER_DATA, SAMPLE
from retarget.robot import stock_robot

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
TESTED = {"author_motion.py", "playback_library_motion.py", "compare_linear_vs_optimised.py", "paper_keyposes.py"}


def run(script: str, *args: str, cwd: Path, library: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    env = {**os.environ, "RETARGET_LIBRARY": str(library), "MPLBACKEND": "Agg"}
    return subprocess.run([sys.executable, str(EXAMPLES / script), *map(str, args)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=timeout)


def ok(proc: subprocess.CompletedProcess) -> str:
    assert proc.returncode == 0, f"exit {proc.returncode}\n{proc.stdout}\n{proc.stderr}"
    assert "Traceback" not in proc.stderr, proc.stderr
    return proc.stdout


def assert_png(path: Path) -> None:
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", path


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> dict[str, Path]:
    """A 2 s recording (canonical .skel.json), an empty library, and the author_motion run on it."""
    from retarget.skeleton.readers import load, save_canonical

    root = tmp_path_factory.mktemp("examples")
    demo = load(SAMPLE)
    short = save_canonical(demo.select_frames(slice(0, 60)), root / "wave_2s.skel.json")
    return {"root": root, "recording": short, "library": root / "library"}


def test_every_example_is_tested() -> None:
    assert {p.name for p in EXAMPLES.glob("*.py")} == TESTED


@pytest.fixture(scope="module")
def authored(work) -> str:
    return ok(run("author_motion.py", work["recording"], "--name", "wave", cwd=work["root"], library=work["library"]))


def test_author_motion_stores_a_checked_collision_free_motion(work, authored: str) -> None:
    from retarget.library import Library
    from retarget.checks.playback import check_playback
    from retarget.robot import stock_robot
    from retarget.motion.timing import verify_motion

    assert "wave_2s.skel.json: 60 frames" in authored
    assert "optimised mapping, timed (smoothing " in authored
    assert "with home transitions:" in authored and " 0 colliding samples" in authored
    assert f"stored 'wave' in {work['library'].resolve()}" in authored
    entry = Library(work["library"]).get("wave")  # the temporary RETARGET_LIBRARY, not ./motion-library
    assert not (work["root"] / "motion-library").exists()
    motion = entry.motion
    assert entry.method == "optimised" and motion.is_timed
    assert verify_motion(motion, stock_robot("v1").limits).ok
    assert not check_playback(motion, stock_robot("v1").collision_model).collides
    home = np.asarray(stock_robot("v1").home.copy())
    q = motion.reordered(tuple(motion.joint_names)).positions
    names = list(motion.joint_names)
    from retarget.robot import QT_JOINT_NAMES

    order = [names.index(n) for n in QT_JOINT_NAMES]
    np.testing.assert_allclose(q[0, order], home, atol=1e-6)  # from home ...
    np.testing.assert_allclose(q[-1, order], home, atol=1e-6)  # ... and back
    timing = motion.diagnostics["timing"]
    assert timing["transitions"] is True
    # the smoothing retry lives in time_motion (collision-checked timing): the example reports its choice
    assert timing["source_collides"] is False and isinstance(timing["rejected_smoothing"], list)
    assert f"(smoothing {timing['smooth_sigma']:g} frames)" in authored
    assert authored.count("optimised mapping, timed") == 1


def test_author_motion_refuses_to_overwrite(work, authored: str) -> None:
    proc = run("author_motion.py", work["recording"], "--name", "wave", cwd=work["root"], library=work["library"])
    assert proc.returncode != 0
    assert proc.stderr.startswith("error:") and "Traceback" not in proc.stderr and "wave" in proc.stderr


def test_playback_library_motion_executes_and_writes_figures(work, authored: str) -> None:
    out = work["root"] / "playback"
    text = ok(run("playback_library_motion.py", "wave", "--out", out, cwd=work["root"], library=work["library"]))
    assert "wave: " in text and "made by optimised" in text
    assert "step 5.0 ms" in text and "refusing" not in text
    line = next(ln for ln in text.splitlines() if ln.startswith("executed on the simulated servos: E_t"))
    assert float(line.split("mean |joint error| ")[1].split()[0]) < 2.0  # degrees; the servo tracks a timed motion closely
    assert abs(float(line.split("E_t (signed) ")[1].split()[0])) < 2.0
    for name in ("joint_angles.png", "clearance.png"):
        assert_png(out / name)
    html = (out / "scene.html").read_text()
    assert "<html" in html.lower() and len(html) > 10_000
    assert f"wrote {out}/: joint_angles.png clearance.png scene.html" in text


def test_playback_of_an_unknown_name_is_one_clear_line(work) -> None:
    proc = run("playback_library_motion.py", "no-such-motion", "--out", work["root"] / "x", cwd=work["root"],
               library=work["root"] / "empty-library")
    assert proc.returncode != 0
    assert proc.stderr.startswith("error:") and "no-such-motion" in proc.stderr and "Traceback" not in proc.stderr


def test_compare_linear_vs_optimised_writes_both_motions_and_figures(work) -> None:
    from retarget.motion.path import JointPath

    out = work["root"] / "compare"
    text = ok(run("compare_linear_vs_optimised.py", work["recording"], "--out", out, cwd=work["root"],
                  library=work["library"]))
    lines = text.splitlines()
    assert lines[0].startswith("wave_2s.skel.json: 60 frames")
    header = lines[1].split()
    assert header == ["metric", "linear", "optimised"]
    table = {ln.split()[0]: ln.split()[1:] for ln in lines[2:] if ln.split() and ln.split()[0] != "wrote"}
    for key in ("pose_error_deg_mean", "hand_error_norm", "collision_frames", "min_clearance_m", "jerk_rms",
                "ms_per_frame"):
        assert len(table[key]) == 2 and all(np.isfinite(float(v)) for v in table[key]), key
    assert float(table["collision_frames"][1]) == 0  # the optimised mapping never collides
    for name in ("linear", "optimised"):
        path = JointPath.load(out / f"{name}.json")
        assert path.n_frames == 60 and np.all(np.isfinite(path.positions))
    for name in ("joint_angles.png", "clearance.png"):
        assert_png(out / name)
    assert "<html" in (out / "scene.html").read_text().lower()
    assert f"wrote {out}/: linear.json optimised.json joint_angles.png clearance.png scene.html" in text


@pytest.mark.skipif(not PAPER_DATA.exists(), reason=f"paper data not found at {PAPER_DATA}")
def test_paper_keyposes_prints_its_three_tables(work) -> None:
    text = ok(run("paper_keyposes.py", "--paper-dir", PAPER_DATA, cwd=work["root"], library=work["library"]))
    assert text.startswith("Mean |ours - authors' chosen robot pose| per joint, deg")
    assert "Mean angle between robot segment (FK) and the performer's segment, deg" in text
    what = "of Alg. 1 (robust, derivative iteration), closed loop, preset calibrated, per participant x action"
    assert f"E_t (deg, signed: the paper's Eq.) {what}" in text
    assert f"mean |joint error| (deg) {what}" in text
    lines = text.splitlines()
    presets = [ln.split()[0] for ln in lines[2:5]]
    assert presets == ["calibrated", "paper", "code"]
    signed, absolute = [ln for ln in lines if ln.startswith(" mean ")]  # the tables' last rows
    assert abs(float(signed.split()[-1])) <= float(absolute.split()[-1])  # |mean of signed| <= mean of |.|
    assert 0 < float(absolute.split()[-1]) < 5.0  # overall mean |error|, degrees
    assert lines[-1].startswith("loops stopped at the iteration cap: ")
