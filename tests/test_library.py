"""Motion library: add/list/show/remove/export, names, location, crash safety."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from retarget.errors import InputError, RetargetError, UnknownNameError, VerificationError
from retarget.library import Library, content_hash, default_library_dir, validate_name
from retarget.motion.path import JointPath
from retarget.robot import QT_JOINT_NAMES, stock_robot
from retarget.motion.timing import time_motion
from retarget.robot import stock_robot

def make_timed(seed: int = 0) -> JointPath:
    """A small random walk about home, inside the stock limits, timed under the active profile."""

    rng = np.random.default_rng(seed)
    lim = stock_robot("v1").limits
    walk = np.cumsum(rng.normal(0, 0.01, (30, 8)), axis=0) * [1, 1, 1, 0, 0, 1, 0, 0]  # head and arm pitch:
    q = np.clip(stock_robot("v1").home.copy() + walk, lim.lower + 0.05, lim.upper - 0.05)               # clear of the body
    return time_motion(JointPath(QT_JOINT_NAMES, np.arange(30) / 30, q, method="linear"), limits=stock_robot("v1").limits)


def test_add_list_show_remove(tmp_path: Path) -> None:
    lib = Library(tmp_path / "lib")
    assert lib.list() == []
    m = make_timed()
    entry = lib.add(stock_robot(), "wave", m, parameters={"preset": "paper"})
    assert entry.method == "linear" and entry.content_hash == content_hash(m)
    got = lib.get("wave")
    np.testing.assert_array_equal(got.motion.positions, m.positions)
    np.testing.assert_array_equal(got.motion.velocity_limits, m.velocity_limits)
    assert got.parameters == {"preset": "paper"} and got.created
    lib.add(stock_robot(), "bow", make_timed(1))
    assert [e["name"] for e in lib.list()] == ["bow", "wave"]
    with pytest.raises(RetargetError, match="already exists"):
        lib.add(stock_robot(), "wave", m)
    lib.remove("wave")
    with pytest.raises(UnknownNameError, match="valid: bow"):
        lib.get("wave")


def test_names_are_validated() -> None:
    for bad in ["", "../x", "a/b", ".hidden", "x" * 65, "sp ace"]:
        with pytest.raises(InputError):
            validate_name(bad)
    assert validate_name("wave_2.v1-a") == "wave_2.v1-a"


def test_untimed_or_over_limit_motions_are_refused(tmp_path: Path) -> None:
    lib = Library(tmp_path)
    with pytest.raises(InputError, match="not timed"):
        lib.add(stock_robot(), "raw", JointPath(QT_JOINT_NAMES, [0, 1], np.zeros((2, 8))))
    m = make_timed()
    fast = m.replace(times=m.times / 3)  # three times faster than it was timed for
    with pytest.raises(VerificationError, match="exceeds its limit"):
        lib.add(stock_robot(), "fast", fast)


def test_survives_a_crash_during_add(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    lib = Library(tmp_path)
    old = make_timed(0)
    lib.add(stock_robot(), "wave", old)

    def crash(*_args: object, **_kw: object) -> None:
        raise KeyboardInterrupt("power cut")

    monkeypatch.setattr(os, "replace", crash)
    with pytest.raises(KeyboardInterrupt):
        lib.add(stock_robot(), "wave", make_timed(1), overwrite=True)
    monkeypatch.setattr(os, "link", crash)  # a new name is linked in (exclusive), not renamed
    with pytest.raises(KeyboardInterrupt):
        lib.add(stock_robot(), "new", make_timed(2))
    monkeypatch.undo()
    assert lib.names() == ["wave"]
    assert lib.get("wave").content_hash == content_hash(old)
    # a leftover temporary file from a hard kill is ignored and cleaned
    (tmp_path / ".new.json.abc.tmp").write_text('{"half": ')
    assert lib.names() == ["wave"]
    assert lib.clean_temporaries() == 1


def test_damaged_entry_is_reported(tmp_path: Path) -> None:
    lib = Library(tmp_path)
    lib.add(stock_robot(), "wave", make_timed())
    f = tmp_path / "wave.json"
    d = json.loads(f.read_text())
    d["motion"]["positions"][3][2] += 0.1
    f.write_text(json.dumps(d))
    with pytest.raises(InputError, match="hash mismatch"):
        lib.get("wave")
    assert "error" in lib.list()[0]


def test_location_follows_environment(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("RETARGET_LIBRARY", str(tmp_path / "mine"))
    assert default_library_dir() == tmp_path / "mine"
    monkeypatch.delenv("RETARGET_LIBRARY")
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "xdg"))
    assert default_library_dir() == tmp_path / "xdg" / "retarget" / "library"
    monkeypatch.delenv("XDG_DATA_HOME")
    assert default_library_dir() == Path.home() / ".local" / "share" / "retarget" / "library"


def test_cli(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    from retarget.cli.main import main

    monkeypatch.setenv("RETARGET_LIBRARY", str(tmp_path / "lib"))
    src = make_timed().save(tmp_path / "timed.json")
    assert main(["library", "add", "wave", str(src), "--param", "preset=paper"]) == 0
    assert main(["library", "--json", "list"]) == 0
    capsys.readouterr()
    assert main(["library", "--json", "show", "wave"]) == 0
    shown = json.loads(capsys.readouterr().out)
    assert shown["parameters"] == {"preset": "paper"} and shown["limits"]["velocity"] == make_timed().velocity_limits.tolist()
    assert main(["library", "export", "wave", "--format", "csv", "--out", str(tmp_path / "w.csv")]) == 0
    assert (tmp_path / "w.csv").exists()
    assert main(["library", "show", "nope"]) == 2
    assert "valid: wave" in capsys.readouterr().err
    assert main(["library", "remove", "wave"]) == 0


def test_entry_carries_its_source_demonstration_and_survives_the_file_moving(tmp_path):
    """The library stores the recording itself, not only its path, so moving the file loses nothing."""
    import shutil
    from importlib import resources

    import numpy as np

    from retarget.library import Library
    from retarget.mapping import get_method
    from retarget.skeleton.readers import load
    from retarget.motion.timing import time_motion

    sample = tmp_path / "wave.csv"
    shutil.copy(str(resources.files("retarget.data") / "samples" / "Ges01_wavehand.csv"), sample)
    demo = load(sample)
    motion = time_motion(get_method("linear")(stock_robot("v1"), demo.select_frames(slice(0, 30))).replace(source=str(sample)), limits=stock_robot("v1").limits)
    lib = Library(tmp_path / "lib")
    assert lib.add(stock_robot(), "copy-not-asked", motion).demonstration is None  # the motion's own source is only text
    lib.add(stock_robot(), "wave", motion, source_demonstration=str(sample))
    sample.unlink()
    entry = Library(tmp_path / "lib").get("wave")
    stored = entry.source()
    assert stored is not None and stored.n_frames == demo.n_frames
    np.testing.assert_array_equal(stored.positions, demo.positions)
    assert entry.source_hash and entry.source_demonstration == str(sample)


def test_entry_without_a_readable_recording_has_no_demonstration(tmp_path):
    from retarget.library import Library
    from retarget.motion.path import JointPath
    from retarget.robot import QT_JOINT_NAMES, stock_robot
    from retarget.motion.timing import time_motion

    import numpy as np

    q = np.vstack([stock_robot("v1").home.copy(), stock_robot("v1").home.copy() + 0.1])
    motion = time_motion(JointPath(QT_JOINT_NAMES, [0.0, 1.0], q, source=str(tmp_path / "missing.csv")), limits=stock_robot("v1").limits)
    entry = Library(tmp_path / "lib").add(stock_robot(), "m", motion)
    assert entry.demonstration is None and Library(tmp_path / "lib").get("m").source() is None
    assert entry.source_demonstration.endswith("missing.csv") and entry.source_hash is None
    with pytest.raises(InputError, match="missing.csv"):  # named explicitly: it must be readable
        Library(tmp_path / "lib").add(stock_robot(), "m2", motion, source_demonstration=str(tmp_path / "missing.csv"))
