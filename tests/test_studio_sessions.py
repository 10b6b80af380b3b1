"""Sessions that survive (autosave, restore after a server restart, bounded folder), the export
folder (recordings roots read-only, never overwritten without asking), messages in the page's terms."""

from __future__ import annotations

import shutil
import warnings

import numpy as np
import pytest

pytest.importorskip("starlette")
pytest.importorskip("httpx")
with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    from starlette.testclient import TestClient

from retarget.motion.path import JointPath  # noqa: E402
from retarget.robot import QT_JOINT_NAMES, stock_robot  # noqa: E402
from retarget.studio.app import create_app  # noqa: E402
from retarget.studio.client import StudioClient, StudioError  # noqa: E402
from retarget.studio.persist import SessionStore  # noqa: E402
from retarget.studio.server import build_config, sample_dir  # noqa: E402
from retarget.studio.session import Session  # noqa: E402
from retarget.studio.wording import frames_to_seconds, page_terms  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


def wave(frames: int = 60, rate: float = 30.0) -> JointPath:
    """A slow untimed head turn from home (arms at home: clear of the body)."""
    t = np.arange(frames) / rate
    q = np.tile(np.array(stock_robot("v1").home, dtype=float), (frames, 1))
    col = {n: i for i, n in enumerate(QT_JOINT_NAMES)}
    q[:, col["HeadYaw"]] = np.radians(20) * np.sin(2 * np.pi * t / t[-1])
    return JointPath(QT_JOINT_NAMES, t, q, method="synthetic")


@pytest.fixture()
def setup(tmp_path):
    root = tmp_path / "recordings"
    root.mkdir()
    shutil.copy(sample_dir() / "Ges01_wavehand.csv", root / "Ges01_wavehand.csv")
    wave().save(root / "wave.json")
    cfg = build_config(roots=[str(root)], library=str(tmp_path / "lib"), exports=str(tmp_path / "out"),
                       sessions=str(tmp_path / "sessions"))
    cfg.allowed_hosts += ("testserver",)
    return cfg, root, tmp_path


def _http(cfg):  # noqa: ANN001, ANN202 - a server process: a new one is a restart
    return TestClient(create_app(cfg), raise_server_exceptions=False)


def test_session_survives_a_server_restart(setup):
    cfg, root, base = setup
    c = StudioClient(_http(cfg))
    c.call("POST", "/open", {"root": 0, "path": "wave.json"})
    c.call("POST", "/edit", {"op": "trim", "start_s": 0.2, "end_s": 1.5})
    before = c.call("POST", "/edit", {"op": "mirror"})
    assert before["dirty"] and (cfg.state_dir / f"{c.session}.json").is_file()
    # a new server (restart) from the same folders: the tab asks for its session back
    again = StudioClient(_http(cfg), new_session=False)
    st = again.request("POST", "/api/sessions", {"restore": c.session})
    assert st["restored"] and st["session"] == c.session
    again.session = st["session"]
    assert [h["label"] for h in st["history"]] == [h["label"] for h in before["history"]]
    assert st["working"]["check"] == before["working"]["check"] and st["dirty"]
    assert st["working"]["duration_s"] == pytest.approx(before["working"]["duration_s"])
    back = again.call("POST", "/undo")  # the history came back, not just the last state
    assert back["working"]["label"].startswith("trim")
    assert again.call("GET", "/plots?view=working")["times"]
    # an unknown or malformed id gives a new session, never another tab's
    fresh = again.request("POST", "/api/sessions", {"restore": "../../etc/passwd"})
    assert not fresh["restored"] and fresh["session"] != c.session and fresh["working"] is None
    # closing a session on purpose removes its file
    again.call("DELETE", "")
    assert not (cfg.state_dir / f"{c.session}.json").exists()


def test_restored_recording_keeps_the_performer(setup):
    cfg, root, _ = setup
    c = StudioClient(_http(cfg))
    info = c.call("POST", "/open", {"root": 0, "path": "Ges01_wavehand.csv"})
    again = StudioClient(_http(cfg), new_session=False)
    st = again.request("POST", "/api/sessions", {"restore": c.session})
    assert st["restored"] and st["recording"]["frames"] == info["frames"] and st["working"] is None
    session = next(iter(again.http.app.state.studio.sessions.values()))
    assert session.demo is not None and session.demo.n_frames == info["frames"]


def test_session_folder_is_bounded(tmp_path):
    store = SessionStore(tmp_path, max_sessions=3)
    robot = stock_robot("v1")
    ids = []
    for _ in range(5):
        s = Session(robot)
        store.save(s)
        ids.append(s.id)
        s.close()
    kept = sorted(p.stem for p in tmp_path.glob("*.json"))
    assert len(kept) == 3 and ids[-1] in kept
    assert store.load(ids[-1], robot).id == ids[-1]
    (tmp_path / f"{ids[-1]}.json").write_text("{not json")
    assert store.load(ids[-1], robot) is None  # damaged: a new session, not a half-restored one
    tiny = SessionStore(tmp_path / "tiny", max_bytes=1)
    s1, s2 = Session(robot), Session(robot)
    tiny.save(s1)
    tiny.save(s2)
    assert [p.stem for p in (tmp_path / "tiny").glob("*.json")] == [s2.id]  # the newest always stays


def test_exports_go_to_the_export_folder_and_never_overwrite_unasked(setup):
    from retarget.formats.exports import read_export

    cfg, root, base = setup
    c = StudioClient(_http(cfg))
    roots = c.request("GET", "/api/info")["roots"]
    assert [r["writable"] for r in roots] == [False, False, True] and cfg.exports_root == 2
    c.call("POST", "/open", {"root": 0, "path": "wave.json"})
    c.call("POST", "/time", {"policy": "optimal", "transitions": True})
    out = c.call("POST", "/export", {"format": "json", "path": "wave.json"})
    assert out["root"] == 2 and (base / "out" / "wave.json").is_file()
    assert read_export(stock_robot("v1"), root / "wave.json", "json").n_frames == 60  # the recording folder is untouched
    with pytest.raises(StudioError, match="read-only"):
        c.call("POST", "/export", {"format": "json", "root": 0, "path": "wave.json"})
    first = (base / "out" / "wave.json").read_bytes()
    with pytest.raises(StudioError, match="already exists") as e:
        c.call("POST", "/export", {"format": "csv", "path": "wave.json"})
    assert "--" not in str(e.value)  # the page's words, not the command line's
    assert (base / "out" / "wave.json").read_bytes() == first
    c.call("POST", "/export", {"format": "csv", "path": "wave.json", "overwrite": True})
    assert (base / "out" / "wave.json").read_bytes() != first
    assert not c.call("GET", "")["dirty"]


def test_messages_in_page_terms():
    line = ("library add of 'x' refused: UNSAFE for qtrobot: velocity 300 deg/s on HeadYaw near 1.000 s exceeds "
            "its limit (1.5x 200 deg/s); time it first (retarget time); pass --force to override "
            "(the result is marked failing)")
    said = page_terms(line)
    assert "--force" not in said and "retarget time" not in said
    assert "keep it although it fails" in said and "Time button" in said
    assert "tick 'overwrite'" in page_terms("motion 'a' already exists in /lib; remove it or pass --overwrite")
    times = np.arange(2000) * 0.005
    assert frames_to_seconds("tracking lost at frame 1101", times) == "tracking lost at 5.50 s"
    assert frames_to_seconds("HeadYaw at 99 deg (frame 4, 0.020 s) is outside", times) == \
        "HeadYaw at 99 deg (at 0.020 s) is outside"


def test_refusals_speak_in_the_page_terms(setup):
    cfg, root, _ = setup
    c = StudioClient(_http(cfg))
    c.call("POST", "/open", {"root": 0, "path": "wave.json"})  # untimed: fails the verdict
    with pytest.raises(StudioError) as e:
        c.call("POST", "/play")
    said = str(e.value)
    assert said.startswith("not played: UNSAFE") and "Time button" in said
    assert "retarget time" not in said and "--" not in said
    with pytest.raises(StudioError) as e:
        c.call("POST", "/save", {"name": "w"})
    assert "press Time first" in str(e.value) and "retarget time" not in str(e.value)


def test_a_restored_session_reads_only_files_inside_the_roots(setup):
    import json

    cfg, root, base = setup
    c = StudioClient(_http(cfg))
    c.call("POST", "/open", {"root": 0, "path": "Ges01_wavehand.csv"})
    snap = cfg.state_dir / f"{c.session}.json"
    data = json.loads(snap.read_text())
    outside = base / "elsewhere.csv"
    shutil.copy(root / "Ges01_wavehand.csv", outside)
    data["recording_path"] = str(outside)  # a snapshot edited to point outside every root
    snap.write_text(json.dumps(data))
    http = _http(cfg)
    StudioClient(http, new_session=False).request("POST", "/api/sessions", {"restore": c.session})
    restored = http.app.state.studio.sessions[c.session]
    assert restored.recording_path is None and restored.demo is not None
    data["recording_path"] = str(root / "Ges01_wavehand.csv")
    snap.write_text(json.dumps(data))
    http = _http(cfg)
    StudioClient(http, new_session=False).request("POST", "/api/sessions", {"restore": c.session})
    assert http.app.state.studio.sessions[c.session].recording_path == root / "Ges01_wavehand.csv"
