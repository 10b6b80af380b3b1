"""retarget.batch without a cluster: the store (keys, exact arrays, atomic results), the local
engine's retries when a pool worker dies, the output-folder checks, resume rules, the
`retarget batch run|time` command and the engine options' errors."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from retarget.batch.store import (ResultStore, decode_evaluations, encode_evaluations, recording_keys,
                                  stable_json, without_measured)
from retarget.cli.main import main
from retarget.errors import InputError
from retarget.robot import stock_robot

SAMPLES = Path(__file__).resolve().parents[1] / "retarget" / "data" / "samples"


def _clip(path: Path, src: str = "Ges01_wavehand.csv", frames: int = 25) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join((SAMPLES / src).read_text().splitlines()[:frames]) + "\n")
    return path


def _bad(path: Path) -> Path:
    """Detected as Kinect v2, but line 4 has one value too many (an InputError when read)."""
    lines = (SAMPLES / "Ges01_wavehand.csv").read_text().splitlines()
    path.write_text("\n".join(lines[:3] + [lines[3].rsplit(",", 5)[0] + ",x,y,z,2,1"]) + "\n")
    return path


def test_recording_keys_are_unique_safe_and_stable():
    keys = recording_keys(["set/a.csv", "set/a.bvh", "set/A.txt", "b c.csv", "../x.csv", "deep/er/y.skel.json"])
    assert keys == ["set/a", "set/a~2", "set/A~3", "b_c", "_/x", "deep/er/y.skel"]
    assert recording_keys(["set/a.csv", "set/a.bvh"]) == keys[:2]


def test_evaluations_round_trip_bit_for_bit(tmp_path):
    from retarget.metrics.pose import PoseEvaluation, summarise_evaluations

    rng = np.random.default_rng(3)
    err = rng.normal(size=(7, 4))
    err[2, 1] = np.nan  # untracked link
    evs = {"linear": PoseEvaluation(err, rng.normal(size=(7, 2)), rng.normal(size=7), 3, 1.25, 14, None),
           "optimised": PoseEvaluation(err * 0.5, rng.normal(size=(7, 2)), rng.normal(size=7), 0, 0.5, 14, 0.01)}
    store = ResultStore(tmp_path)
    store.write_result("set/a", {"file": "a.csv"}, encode_evaluations(evs))
    back = decode_evaluations(store.read_arrays("set/a"), ("linear", "optimised", "volumetric"))
    assert set(back) == {"linear", "optimised"}
    for m, ev in evs.items():
        np.testing.assert_array_equal(back[m].pose_error_deg, ev.pose_error_deg)
        assert back[m].seconds == ev.seconds and back[m].limit_violations == ev.limit_violations
        assert stable_json(summarise_evaluations([back[m]])) == stable_json(summarise_evaluations([ev]))
    assert store.finished("set/a") and store.read_entry("set/a")["file"] == "a.csv"
    assert not list(tmp_path.rglob("*.tmp"))  # atomic writes leave no temporary file behind


def test_stable_json_is_sorted_and_drops_only_measured_keys():
    a = {"b": 1.0000000000000002, "a": float("nan"), "m": {"ms_per_frame": 3.2, "x": [0.1]}}
    assert stable_json(a) == '{\n "a": null,\n "b": 1.0000000000000002,\n "m": {\n  "ms_per_frame": 3.2,\n  "x": [\n   0.1\n  ]\n }\n}\n'
    assert without_measured(a)["m"] == {"x": [0.1]}


# ----------------------------------------------------------------------------- local engine retries
def dies_sometimes(path: str, methods, options):  # noqa: ANN001, ANN201 - a per-file stand-in
    """``always*`` kills its worker process every time; ``once*`` only the first time."""
    name = Path(path).name
    marker = Path(path).with_suffix(".died")
    if name.startswith("always") or (name.startswith("once") and not marker.exists()):
        marker.write_text("")
        os._exit(1)
    return {"file": path, "frames": 1, "linear": {"pose_error_deg_mean": float(len(name))}}, {}


def test_local_pool_reruns_tasks_whose_worker_died(tmp_path):
    from retarget.evaluation.compare import compare_files

    for name in ("a.csv", "always.csv", "b.csv", "once.csv"):
        _clip(tmp_path / "in" / name, frames=3)
    out = tmp_path / "out"
    result = compare_files(stock_robot("v1"), [tmp_path / "in"], ("linear",), workers=2, per_file=dies_sometimes, out_dir=out)
    by_name = {Path(f["file"]).name: f for f in result["files"]}
    assert "error" not in by_name["a.csv"] and "error" not in by_name["b.csv"]
    assert by_name["once.csv"]["linear"]["pose_error_deg_mean"] == 8.0  # rerun after its worker died
    assert by_name["always.csv"]["error"] == "WorkerLost: its worker process died 3 times while running it"
    assert sorted(j["key"] for j in ResultStore(out).journal()) == ["a", "always", "b", "once"]
    assert result["engine"] == {"engine": "local", "workers": 2, "where": "process pool"}


def test_local_pool_and_this_process_give_the_same_results(tmp_path):
    from retarget.evaluation.compare import compare_files

    for src in ("Ges01_wavehand.csv", "Ges06_chickenwing.csv"):
        _clip(tmp_path / "in" / src, src, frames=20)
    _bad(tmp_path / "in" / "bad.csv")
    runs = {}
    for workers in (1, 2):
        out = tmp_path / f"w{workers}"
        result = compare_files(stock_robot("v1"), [tmp_path / "in"], ("linear", "optimised"), workers=workers, out_dir=out)
        files = {p.name: stable_json(without_measured(json.loads(p.read_text())))
                 for p in sorted((out / "results").glob("*.json"))}
        runs[workers] = (stable_json(without_measured(result["summary"])), files)
        assert "line 4" in next(f["error"] for f in result["files"] if f["file"].endswith("bad.csv"))
    assert runs[1] == runs[2]
    assert len(runs[1][1]) == 3


# ----------------------------------------------------------------------------- folder and resume rules
def stand_in(path: str, methods, options):  # noqa: ANN001, ANN201
    return {"file": path, "frames": 1, "linear": {"pose_error_deg_mean": 1.0}}, {}


def test_resume_and_overwrite_rules(tmp_path):
    from retarget.evaluation.compare import compare_files

    _clip(tmp_path / "in" / "a.csv", frames=3)
    out = tmp_path / "out"
    compare_files(stock_robot("v1"), [tmp_path / "in"], ("linear",), per_file=stand_in, out_dir=out)
    with pytest.raises(InputError, match="holds results of an earlier run: --resume continues it"):
        compare_files(stock_robot("v1"), [tmp_path / "in"], ("linear",), per_file=stand_in, out_dir=out)
    with pytest.raises(InputError, match="other settings"):
        compare_files(stock_robot("v1"), [tmp_path / "in"], ("linear",), per_file=stand_in, out_dir=out, resume=True, max_frames=9)
    again = compare_files(stock_robot("v1"), [tmp_path / "in"], ("linear",), per_file=stand_in, out_dir=out, resume=True)
    assert again["files"][0]["linear"]["pose_error_deg_mean"] == 1.0
    assert len(ResultStore(out).journal()) == 1  # nothing recomputed
    compare_files(stock_robot("v1"), [tmp_path / "in"], ("linear",), per_file=stand_in, out_dir=out, overwrite=True)
    assert len(ResultStore(out).journal()) == 1  # a fresh journal


def test_out_that_is_a_file_is_refused_before_any_work(tmp_path, capsys):
    out = tmp_path / "report.txt"
    out.write_text("keep me\n")
    for argv in (["compare", str(SAMPLES / "Ges01_wavehand.csv"), "--out", str(out)],
                 ["batch", "run", str(SAMPLES), "--out", str(out)]):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and "is an existing file, not a folder" in err
    assert out.read_text() == "keep me\n"


def _refused(argv: list[str], capsys) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0, err
    return err


@pytest.mark.parametrize("verb", ["run", "time"])
def test_batch_refuses_an_out_it_could_not_write_before_any_work(tmp_path, capsys, monkeypatch, verb):
    """The batch command's --out goes through retarget.cli._io.check_output_dir (OUTPUTS["batch"])."""
    import retarget.batch.runner as runner

    def no_work(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        raise AssertionError("the batch ran despite a bad --out")

    monkeypatch.setattr(runner, "run_batch", no_work)
    sample = str(SAMPLES / "Ges01_wavehand.csv")
    a_file = tmp_path / "report.txt"
    a_file.write_text("keep me\n")
    err = _refused(["batch", verb, sample, "--out", str(a_file)], capsys)
    assert err.endswith(f"--out {a_file} is an existing file, not a folder; name a folder (it is created if missing)")
    under = a_file / "sub"
    err = _refused(["batch", verb, sample, "--out", str(under)], capsys)
    assert err.endswith(f"--out {under}: cannot create the folder ({a_file} is not a folder)")
    assert a_file.read_text() == "keep me\n"

    locked = tmp_path / "locked"
    locked.mkdir()
    real_access = os.access
    # the tests may run as root, for whom every folder is writable: the check asks os.access
    monkeypatch.setattr(os, "access", lambda p, mode, **kw: Path(p) != locked and real_access(p, mode, **kw))
    err = _refused(["batch", verb, sample, "--out", str(locked)], capsys)
    assert err.endswith(f"--out {locked}: the folder is not writable")
    err = _refused(["batch", verb, sample, "--out", str(locked / "new" / "run")], capsys)
    assert err.endswith(f"--out {locked / 'new' / 'run'}: cannot create the folder ({locked} is not writable)")
    assert not (locked / "new").exists()


def test_run_batch_names_the_folder_it_cannot_create(tmp_path):
    from retarget.evaluation.compare import compare_files

    a_file = tmp_path / "report.txt"
    a_file.write_text("keep me\n")
    with pytest.raises(InputError, match=r"report.txt/sub: cannot create the output folder \(Not a directory\)"):
        compare_files(stock_robot("v1"), [SAMPLES / "Ges01_wavehand.csv"], ("linear",), out_dir=a_file / "sub")


def test_engine_option_errors(tmp_path, capsys, monkeypatch):
    sample = str(SAMPLES / "Ges01_wavehand.csv")
    cases = [(["--engine", "local", "--scheduler", "tcp://127.0.0.1:1"], "--scheduler needs --engine dask"),
             (["--resume"], "--resume/--overwrite need --out"),
             (["--workers", "0"], "--workers: 0 is not in [1, 256]")]  # refused while parsing
    for extra, message in cases:
        try:
            code = main(["compare", sample, *extra])
        except SystemExit as stop:  # argparse's exit: the flag's type refused it, one line
            code = stop.code
        assert code == 2
        assert message in capsys.readouterr().err
    monkeypatch.setitem(sys.modules, "distributed", None)  # as if it were not installed
    assert main(["compare", sample, "--engine", "dask", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and 'pip install "qt-retarget[cluster]"' in err


def test_help_imports_neither_numpy_nor_dask():
    code = ("import sys; from retarget.cli.main import build_parser; build_parser().format_help(); "
            "print([m for m in ('numpy', 'dask', 'distributed') if m in sys.modules])")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and res.stdout.strip() == "[]", res.stderr


# ----------------------------------------------------------------------------- retarget batch
def test_batch_run_writes_motions_records_failures_and_resumes(tmp_path, capsys):
    from retarget.motion.path import JointPath

    _clip(tmp_path / "in" / "set" / "wave.csv", frames=20)
    _clip(tmp_path / "in" / "set" / "wing.csv", "Ges06_chickenwing.csv", frames=20)
    _bad(tmp_path / "in" / "set" / "bad.csv")
    out = tmp_path / "out"
    argv = ["batch", "run", str(tmp_path / "in"), "--out", str(out), "--workers", "1", "--json"]
    assert main(argv) == 1  # one file failed; the others are done
    summary = json.loads(capsys.readouterr().out)
    assert summary["done"] == 2 and [Path(f["file"]).name for f in summary["failed"]] == ["bad.csv"]
    motion = JointPath.load(out / "motions" / "set" / "wave.json")
    assert motion.n_frames == 20 and motion.method == "linear" and motion.robot == "qtrobot-v1"
    entry = json.loads((out / "results" / "set" / "wave.json").read_text())
    assert entry["motion"] == "motions/set/wave.json" and entry["frames"] == 20
    assert not (out / "motions" / "set" / "bad.json").exists()
    assert main([*argv, "--resume"]) == 1
    capsys.readouterr()
    runs = [j["run"] for j in ResultStore(out).journal()]
    second = [j["key"] for j in ResultStore(out).journal() if j["run"] == runs[-1]]
    assert second == ["set/bad"]  # only the failed file was redone


def test_batch_time_times_verifies_and_checks_playback(tmp_path, capsys):
    from retarget.motion.path import JointPath
    from retarget.motion.timing import verify_motion

    _clip(tmp_path / "in" / "wave.csv", frames=15)
    out = tmp_path / "out"
    assert main(["batch", "time", str(tmp_path / "in"), "--out", str(out), "--workers", "1", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["done"] == 1
    entry = json.loads((out / "results" / "wave.json").read_text())
    assert entry["ok"] is True and entry["playback"]["samples_checked"] == entry["samples"]
    timed = JointPath.load(out / "motions" / "wave.json")
    assert timed.is_timed and timed.n_frames == entry["samples"]
    assert verify_motion(timed, stock_robot("v1").limits).ok  # the stored motion, re-verified from its own samples
    assert timed.diagnostics["playback"]["collision_samples"] == entry["playback"]["collision_samples"]
