"""Acceptance-audit regressions for issues 2 and 3 (CLI error messages and options)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from retarget.cli.main import main

SAMPLE = Path(__file__).resolve().parents[1] / "retarget" / "data" / "samples" / "Ges01_wavehand.csv"


@pytest.fixture(scope="module")
def motion(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("audit") / "motion.json"
    assert main(["run", str(SAMPLE), "--method", "linear", "--out", str(out)]) == 0
    return out


def test_execute_motion_with_a_wrong_joint_name_names_file_and_missing_joint(motion: Path, tmp_path, capsys) -> None:
    d = json.loads(motion.read_text())
    d["joint_names"][2] = "RightShoulder"  # a typo of RightShoulderPitch
    bad = tmp_path / "typo.json"
    bad.write_text(json.dumps(d))
    capsys.readouterr()
    assert main(["execute", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert str(bad) in err
    assert "joint RightShoulderPitch" in err  # the QTrobot joint the motion lacks
    assert "RightShoulder," in err or "RightShoulder " in err or "RightShoulder)" in err  # what it has instead
