"""``retarget demo``: the whole pipeline on the bundled sample into a report folder.

One full run of the CLI in a subprocess (from an unrelated working directory,
``--json``) is shared by most tests; a second, short run (first frames,
mirrored, no HTML) calls :func:`retarget.demo.run.run_demo` directly.

Bounds on E_t, and why:

* Alg. 1 stops each joint's loop once ``|e| < epsilon`` (1 deg by default), so
  every target that is not iteration-capped ends with each joint within about
  epsilon; the lagging servo can carry a joint a little further after its loop,
  so the mean over targets is asserted below 2 epsilon.
* Timed tracking runs PID with velocity feedforward matched to the servo's lag,
  so the error is of the order of what the reference moves in one control
  period; it is asserted below max velocity limit x control period (deg), which
  is the error of a controller that is one whole tick late at full speed.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from retarget.demo.run import (
    CHECK_TEXT,
    OUTPUT_FILES,
    TIMED_METHODS,
    DemoStageError,
    _stage,
    format_summary,
    run_demo,
)
from retarget.motion.path import JointPath
from retarget.robot import QT_JOINT_NAMES, stock_robot

SAMPLE = Path(__file__).resolve().parents[1] / "retarget" / "data" / "samples" / "Ges01_wavehand.csv"
REPO = Path(__file__).resolve().parents[1]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _python_env() -> dict[str, str]:
    env = dict(os.environ)
    env.pop("RETARGET_DEBUG", None)
    env["MPLBACKEND"] = "Agg"
    return env


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory) -> tuple[dict, Path, str]:
    """``python -m retarget.cli.main demo --out DIR --json`` from an unrelated working directory."""
    cwd = tmp_path_factory.mktemp("elsewhere")
    out = cwd / "report"
    proc = subprocess.run([sys.executable, "-m", "retarget.cli.main", "demo", "--out", "report", "--json"],
                          cwd=cwd, env=_python_env(), capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout), out, proc.stderr


@pytest.fixture(scope="module")
def limits():

    return stock_robot("v1").limits


def test_cli_writes_every_file(cli_run) -> None:
    summary, out, _ = cli_run
    assert Path(summary["out_dir"]) == out.resolve()
    for key, name in OUTPUT_FILES.items():
        path = out / name
        assert path.is_file() and path.stat().st_size > 0, name
        assert Path(summary["files"][key]) == path.resolve()
        if name.endswith(".png"):
            assert path.read_bytes()[:8] == PNG_MAGIC, name
    html = (out / "scene.html").read_text()
    assert "<html" in html.lower() and "meshcat" in html.lower()
    assert json.loads((out / "summary.json").read_text()) == summary


def test_cli_uses_the_bundled_sample(cli_run) -> None:
    summary, _, _ = cli_run
    assert Path(summary["recording"]).name == "Ges01_wavehand.csv"
    assert summary["frames"] > 100 and 4.0 < summary["duration_s"] < 7.0  # 154 frames at 30 Hz
    assert summary["mirrored"] is False


def test_cli_progress_goes_to_stderr_one_line_per_stage(cli_run) -> None:
    _, _, stderr = cli_run
    from retarget.demo.run import STAGES

    lines = [ln for ln in stderr.splitlines() if ln.startswith("[")]  # no terminal: one line per stage
    assert [ln.split("]")[0] for ln in lines] == [f"[{k}/{len(STAGES)}" for k in range(1, len(STAGES) + 1)]
    assert "Traceback" not in stderr


def test_motion_files_load_and_match_the_methods(cli_run) -> None:
    """linear.json is exactly the registered linear mapping of the cleaned sample."""
    from retarget.mapping import get_method
    from retarget.skeleton.cleaning import clean
    from retarget.skeleton.readers import load

    _, out, _ = cli_run
    lin = JointPath.load(out / "linear.json")
    ref = get_method("linear")(stock_robot("v1"), clean(load(SAMPLE)))
    assert lin.joint_names == QT_JOINT_NAMES and lin.method == "linear"
    np.testing.assert_allclose(lin.positions, ref.positions, atol=1e-12)
    opt = JointPath.load(out / "optimised.json")
    assert opt.method == "optimised" and opt.n_frames == lin.n_frames
    assert opt.diagnostics["mode"] == "trajectory"
    for name in TIMED_METHODS:
        timed = JointPath.load(out / f"{name}_timed.json")
        assert timed.is_timed and timed.diagnostics["timing"]["transitions"] is True


def test_timed_motions_start_and_end_at_home_within_limits(cli_run, limits) -> None:
    from retarget.robot import stock_robot
    from retarget.motion.timing import verify_motion

    _, out, _ = cli_run
    q_home = np.asarray(stock_robot("v1").home.copy(), float)
    for name in TIMED_METHODS:
        timed = JointPath.load(out / f"{name}_timed.json")
        np.testing.assert_allclose(timed.positions[0], q_home, atol=1e-9)
        np.testing.assert_allclose(timed.positions[-1], q_home, atol=1e-9)
        check = verify_motion(timed, stock_robot("v1").limits)  # re-verified from the file, not trusted from the summary
        assert check.ok, check.as_dict()
        assert np.all(timed.positions >= np.asarray(limits.lower) - 1e-9)
        assert np.all(timed.positions <= np.asarray(limits.upper) + 1e-9)


def test_headline_numbers_are_sane(cli_run, limits) -> None:
    summary, _, _ = cli_run
    assert summary["ok"] is True and set(summary["checks"]) == set(CHECK_TEXT)
    lin, opt = summary["methods"]["linear"], summary["methods"]["optimised"]
    # The sample raises the right hand above the head: the paper's linear mapping
    # drives the forearm through the head, the optimised one must not.
    assert lin["collision_frames"] > 0 and lin["min_clearance_m"] < 0
    assert opt["collision_frames"] == 0 and opt["min_clearance_m"] >= 0
    assert opt["limit_violations"] == 0 and lin["limit_violations"] == 0
    assert opt["timed_collision_samples"] == 0
    # What the optimiser minimises: it must not follow the performer worse than linear.
    assert 0 < opt["pose_error_deg_mean"] <= lin["pose_error_deg_mean"] < 90
    from retarget.execution.pid import PIDConfig

    eps_deg = math.degrees(PIDConfig().epsilon_rad)
    tick_deg = math.degrees(float(np.max(limits.velocity)) / 30.0)
    for m in (lin, opt):
        for key in ("alg1_abs_error_deg_mean", "alg1_abs_error_deg_std", "tracking_abs_error_deg_mean",
                    "tracking_abs_error_deg_std", "alg1_e_t_deg_std", "tracking_e_t_deg_std"):
            assert math.isfinite(m[key]) and m[key] >= 0, key
        # E_t is the paper's signed mean: never larger in size than the mean |error|
        assert abs(m["alg1_e_t_deg_mean"]) <= m["alg1_abs_error_deg_mean"] + 1e-12
        assert abs(m["tracking_e_t_deg_mean"]) <= m["tracking_abs_error_deg_mean"] + 1e-12
        assert m["alg1_abs_error_deg_mean"] < 2 * eps_deg
        assert m["tracking_abs_error_deg_mean"] < tick_deg
        assert 0 < m["max_velocity_ratio"] <= 1 + 1e-9 and 0 < m["max_acceleration_ratio"] <= 1 + 1e-9
        # the transitions alone take time; the whole must be longer than the motion part
        assert m["timed_duration_s"] > m["timed_motion_s"] >= summary["duration_s"] * 0.5


def test_alg1_numbers_equal_the_paper_pipeline(cli_run) -> None:
    """The demo's linear E_t is run_paper_pipeline's on the same recording (same seed)."""
    from retarget.evaluation.paper import run_paper_pipeline

    summary, _, _ = cli_run
    ref = run_paper_pipeline(SAMPLE)
    lin = summary["methods"]["linear"]
    assert lin["alg1_abs_error_deg_mean"] == pytest.approx(ref["tracking_error_deg_mean"])
    assert lin["alg1_abs_error_deg_std"] == pytest.approx(ref["tracking_error_deg_std"])
    assert lin["alg1_e_t_deg_mean"] == pytest.approx(ref["e_t_paper_eq_signed_deg_mean"])
    assert lin["alg1_e_t_deg_std"] == pytest.approx(ref["e_t_paper_eq_signed_deg_std"])


def test_report_table_matches_summary(cli_run) -> None:
    summary, out, _ = cli_run
    text = (out / "report.md").read_text()
    rows = {ln.split("|")[1].strip(): [c.strip() for c in ln.split("|")[2:-1]]
            for ln in text.splitlines() if ln.startswith("| linear") or ln.startswith("| optimised")}
    assert set(rows) == set(TIMED_METHODS)
    for name in TIMED_METHODS:
        m = summary["methods"][name]
        assert rows[name][0] == f"{m['pose_error_deg_mean']:.1f}"
        assert rows[name][1] == str(m["collision_frames"])
        assert rows[name][3] == f"{m['alg1_e_t_deg_mean']:+.2f} ± {m['alg1_e_t_deg_std']:.2f}"
        assert rows[name][4] == f"{m['alg1_abs_error_deg_mean']:.2f} ± {m['alg1_abs_error_deg_std']:.2f}"
    assert "FAIL" not in text


def test_short_mirrored_run_without_html(tmp_path) -> None:
    lines: list[str] = []
    res = run_demo(stock_robot("v1"), SAMPLE, tmp_path / "short", mirror=True, html=False, max_frames=40, progress=lines.append)
    assert res.frames == 40 and res.mirrored and len(lines) == 9
    assert not (tmp_path / "short" / "scene.html").exists() and "scene" not in res.files
    for key, path in res.files.items():
        assert Path(path).is_file(), key
    assert JointPath.load(res.files["linear"]).diagnostics["mirrored"] is True
    assert JointPath.load(res.files["optimised"]).diagnostics["mirrored"] is True
    assert res.checks["optimised_collision_free"] and res.checks["e_t_finite"]
    assert res.methods["optimised"]["collision_frames"] == 0
    text = format_summary(res)
    assert str(tmp_path / "short") in text and "optimised" in text and "scene.html" not in text
    # the one verdict of each timed motion, as `retarget check` prints it for the written file
    from retarget.checks.verdict import check

    for name in ("linear", "optimised"):
        written = check(stock_robot("v1"), JointPath.load(res.files[f"{name}_timed"]))
        assert f"verdict ({name}, timed): {written.line()}" in text.splitlines()
    assert res.checks["optimised_timed_verdict_safe"] is res.methods["optimised"]["verdict_safe"] is True


@pytest.mark.parametrize("case", ["missing", "empty", "not_a_recording", "out_is_a_file"])
def test_bad_input_fails_with_one_line(tmp_path, capsys, case: str) -> None:
    from retarget.cli.main import main

    out = tmp_path / "report"
    recording = tmp_path / "rec.csv"
    if case == "empty":
        recording.write_text("")
    elif case == "not_a_recording":
        recording.write_text("a,b\n1,2\n")
    elif case == "out_is_a_file":
        recording = SAMPLE
        out.write_text("x")
    rc = main(["demo", str(recording), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1 and err.startswith("retarget demo: error: ")
    assert (str(out) if case == "out_is_a_file" else str(recording)) in err


def test_unexpected_failure_names_the_stage() -> None:
    seconds: dict[str, float] = {}
    with pytest.raises(DemoStageError, match="stage 'time' failed unexpectedly: ZeroDivisionError"):
        with _stage("time", seconds, None, "timing"):
            1 / 0
    assert "time" in seconds


def test_help_does_not_import_heavy_packages() -> None:
    code = ("import sys; from retarget.cli.main import build_parser; build_parser(); "
            "print([m for m in ('pinocchio', 'casadi', 'matplotlib', 'toppra', 'fcl', 'meshcat', 'luxai', 'zmq') "
            "if m in sys.modules])")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"


def _sample_slice(path: Path, frames: slice, **changes) -> Path:
    from retarget.skeleton.cleaning import clean
    from retarget.skeleton.readers import load, save_canonical

    return save_canonical(clean(load(SAMPLE)).select_frames(frames).replace(**changes), path)


def test_recording_that_starts_in_collision(tmp_path) -> None:
    """Frames where the linear forearm is in the head from the first frame on: the
    demo still runs (linear is shown colliding), the optimised motion stays clear."""
    rec = _sample_slice(tmp_path / "hand_over_head.skel.json", slice(53, 73))
    res = run_demo(stock_robot("v1"), rec, tmp_path / "out", html=False)
    lin, opt = res.methods["linear"], res.methods["optimised"]
    assert lin["collision_frames"] > 0 and lin["timed_collision_samples"] > 0
    assert opt["collision_frames"] == 0 and opt["timed_collision_samples"] == 0
    assert res.ok, res.checks


def test_key_poses_are_refused_with_one_line(tmp_path, capsys) -> None:
    from retarget.cli.main import main

    rec = _sample_slice(tmp_path / "poses.skel.json", slice(0, 5), kind="key_poses")
    assert main(["demo", str(rec), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "key poses, not a motion" in err


def test_report_summary_table_is_filled_and_clearance_is_in_mm(cli_run) -> None:
    summary, out, _ = cli_run
    text = (out / "report.md").read_text()
    pooled = text.split("## Summary (all frames of all files pooled", 1)[1].split("\n## ", 1)[0]
    rows = [ln for ln in pooled.splitlines() if ln.startswith("| ") and not ln.startswith("| metric")]
    assert any(ln.startswith("| pose_error_deg_mean |") for ln in rows)
    cells = dict((ln.split("|")[1].strip(), ln.split("|")[2].strip()) for ln in rows)
    assert cells["pose_error_deg_mean"] == f"{summary['methods']['linear']['pose_error_deg_mean']:.3g}"
    assert "min clearance (mm)" in text and " cm" not in text


def test_pooled_totals_get_no_error_bars(tmp_path, monkeypatch) -> None:
    from retarget.viz import figures, report

    seen = {}

    def capture(summary, *, metrics, spread=None, title=""):
        seen.setdefault("spread", spread)
        return figures._plt().figure()

    monkeypatch.setattr(figures, "dataset_bars_figure", capture)
    files = [{"file": f"f{i}.csv", "dataset": "d", "error": None,
              "linear": {"pose_error_deg_mean": 10.0 + i, "collision_frames": 40 * i}} for i in range(3)]
    report.write_report({"methods": ["linear"], "files": files}, tmp_path)
    spread = seen["spread"]["all files"]["linear"]
    assert "pose_error_deg_mean" in spread and "collision_frames" not in spread


def test_run_demo_refuses_an_unusable_report_folder_before_any_work(tmp_path):
    """The library entry point checks its folder like the CLI does (retarget.formats.outputs): one line
    naming the argument, the path and why, and nothing is loaded or written."""
    from retarget.demo.run import run_demo
    from retarget.errors import InputError

    a_file = tmp_path / "report.txt"
    a_file.write_text("x")
    with pytest.raises(InputError, match=r"out_dir .*report.txt is an existing file, not a folder"):
        run_demo(stock_robot("v1"), out_dir=a_file)
    with pytest.raises(InputError, match=r"out_dir .*report.txt/sub: cannot create the folder \(.*is not a folder\)"):
        run_demo(stock_robot("v1"), out_dir=a_file / "sub")
    assert a_file.read_text() == "x"
