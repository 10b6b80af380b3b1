"""The studio's library manager over the API: search, rename, notes and tags, delete, gesture XML
import (judged by the verdict) and export of a folder of gesture files (never overwriting unasked)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

pytest.importorskip("starlette")
pytest.importorskip("httpx")
with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    from starlette.testclient import TestClient

from retarget.formats.exports import read_export  # noqa: E402
from retarget.library import Library  # noqa: E402
from retarget.motion.path import JointPath  # noqa: E402
from retarget.motion.timing import time_motion  # noqa: E402
from retarget.robot import QT_JOINT_NAMES, stock_robot  # noqa: E402
from retarget.studio.app import create_app  # noqa: E402
from retarget.studio.client import StudioClient, StudioError  # noqa: E402
from retarget.studio.server import build_config  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")
ROBOT = stock_robot("v1")


def nod(amplitude_deg: float) -> JointPath:
    t = np.arange(30) / 30
    q = np.tile(np.array(ROBOT.home, dtype=float), (30, 1))
    q[:, QT_JOINT_NAMES.index("HeadPitch")] += np.radians(amplitude_deg) * np.sin(np.pi * t / t[-1])
    return time_motion(JointPath(QT_JOINT_NAMES, t, q, method="linear"), limits=ROBOT.limits)


@pytest.fixture()
def studio(tmp_path):
    root = tmp_path / "recordings"
    root.mkdir()
    lib = Library(tmp_path / "lib")
    lib.add(ROBOT, "nod", nod(10), parameters={"notes": "a small yes"})
    lib.add(ROBOT, "big_nod", nod(20))
    lib.export(ROBOT, "big_nod", "qtrobot-gesture", root / "yes gesture.xml", gesture_name="yes")
    cfg = build_config(roots=[str(root)], library=str(tmp_path / "lib"), exports=str(tmp_path / "out"),
                       sessions=str(tmp_path / "sessions"))
    cfg.allowed_hosts += ("testserver",)
    return StudioClient(TestClient(create_app(cfg), raise_server_exceptions=False)), lib, tmp_path


def test_search_rename_annotate_delete(studio):
    c, lib, _ = studio
    listed = c.request("GET", "/api/library")["motions"]
    assert [m["name"] for m in listed] == ["big_nod", "nod"] and all(m["verdict_ok"] for m in listed)
    assert [m["name"] for m in c.request("GET", "/api/library?q=small")["motions"]] == ["nod"]
    r = c.request("POST", "/api/library/rename", {"name": "nod", "new_name": "yes"})
    assert r["motion"]["name"] == "yes" and "nod" not in lib and lib.get("yes").parameters["notes"] == "a small yes"
    with pytest.raises(StudioError, match="already exists"):
        c.request("POST", "/api/library/rename", {"name": "yes", "new_name": "big_nod"})
    with pytest.raises(StudioError, match="invalid motion name"):
        c.request("POST", "/api/library/rename", {"name": "yes", "new_name": "../../x"})
    r = c.request("POST", "/api/library/annotate", {"name": "yes", "notes": "greets", "tags": "greeting, head"})
    assert r["motion"]["tags"] == ["greeting", "head"] and lib.get("yes").parameters["notes"] == "greets"
    assert [m["name"] for m in c.request("GET", "/api/library?q=greeting")["motions"]] == ["yes"]
    with pytest.raises(StudioError, match="invalid tag"):
        c.request("POST", "/api/library/annotate", {"name": "yes", "tags": ["no spaces allowed"]})
    assert c.request("POST", "/api/library/delete", {"name": "yes"})["deleted"] == "yes"
    assert lib.names() == ["big_nod"]
    with pytest.raises(StudioError, match="unknown motion"):
        c.request("POST", "/api/library/delete", {"name": "yes"})


def test_gesture_xml_import_and_open(studio):
    c, lib, base = studio
    r = c.call("POST", "/library/import", {"root": 0, "path": "yes gesture.xml"})
    assert r["imported"]["name"] == "yes_gesture" and r["imported"]["verdict_ok"]
    back = lib.get("yes_gesture").motion
    assert abs(back.duration_s - lib.get("big_nod").motion.duration_s) < 0.1
    with pytest.raises(StudioError, match="already exists"):
        c.call("POST", "/library/import", {"root": 0, "path": "yes gesture.xml"})
    (base / "recordings" / "notes.txt").write_text("not a gesture")
    with pytest.raises(StudioError, match="not a gesture XML"):
        c.call("POST", "/library/import", {"root": 0, "path": "notes.txt"})
    with pytest.raises(StudioError, match="not allowed"):
        c.call("POST", "/library/import", {"root": 0, "path": "../lib/nod.json"})
    opened = c.call("POST", "/open", {"root": 0, "path": "yes gesture.xml"})  # or opened to work on
    assert opened["timed"] and opened["check"]["ok"]


def test_library_exports_a_folder_of_gesture_files(studio):
    c, lib, base = studio
    r = c.call("POST", "/library/export", {"names": ["big_nod", "nod"], "folder": "gestures"})
    assert r["written"] == 2 and r["root"] == 2
    for name in ("big_nod", "nod"):
        g = read_export(stock_robot("v1"), base / "out" / "gestures" / f"{name}.xml", "qtrobot-gesture")
        assert abs(g.duration_s - lib.get(name).motion.duration_s) < 0.1
    kept = (base / "out" / "gestures" / "nod.xml").read_bytes()
    again = c.call("POST", "/library/export", {"names": ["nod"], "folder": "gestures"})
    assert again["written"] == 0 and "already exists" in again["results"][0]["error"]
    assert "--" not in again["results"][0]["error"] and (base / "out" / "gestures" / "nod.xml").read_bytes() == kept
    assert c.call("POST", "/library/export", {"names": ["nod"], "folder": "gestures", "overwrite": True})["written"] == 1
    with pytest.raises(StudioError):
        c.call("POST", "/library/export", {"names": ["nod"], "folder": "../escape"})
