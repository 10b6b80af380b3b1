"""API tests of ``retarget studio`` (Starlette TestClient): every endpoint, refused paths,
size limits, malformed recordings, per-session state, concurrent saves."""

from __future__ import annotations

import json
import os
import shutil
import threading
import warnings
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("starlette")
pytest.importorskip("httpx")
with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    from starlette.testclient import TestClient

from retarget.formats.exports import FORMATS, read_export  # noqa: E402
from retarget.library import Library  # noqa: E402
from retarget.studio.app import create_app  # noqa: E402
from retarget.studio.client import StudioClient, StudioError  # noqa: E402
from retarget.studio.server import build_config, sample_dir  # noqa: E402
from retarget.robot import stock_robot

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

SAMPLE = "Ges01_wavehand.csv"


@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    base = tmp_path_factory.mktemp("studio")
    root = base / "root"
    (root / "sub").mkdir(parents=True)
    shutil.copy(sample_dir() / SAMPLE, root / SAMPLE)
    (root / "broken.csv").write_text("time,a,b\n1,2\nnot,a,number\n")
    (base / "secret.txt").write_text("outside")
    os.symlink(base / "secret.txt", root / "link_out.txt")
    os.symlink(base, root / "dir_out")
    cfg = build_config(roots=[str(root)], library=str(base / "lib"), max_upload_mb=1,
                       exports=str(base / "exports"), sessions=str(base / "sessions"))
    cfg.allowed_hosts += ("testserver",)
    http = TestClient(create_app(cfg), raise_server_exceptions=False)
    return {"http": http, "cfg": cfg, "root": root, "lib": base / "lib", "exports": base / "exports",
            "sessions": base / "sessions"}


@pytest.fixture()
def client(studio):
    return StudioClient(studio["http"])


@pytest.fixture(scope="module")
def mapped(studio):
    """One session through open and map (linear + optimised), shared by the pipeline tests."""
    c = StudioClient(studio["http"])
    c.call("POST", "/open", {"root": 0, "path": SAMPLE})
    state = c.call("POST", "/map", {"linear": {"preset": "calibrated"}, "optimised": {"mode": "trajectory"}})
    return c, state


# ---------------------------------------------------------------------- page, token, host, origin
def test_page_embeds_token_and_api_refuses_without_it(studio):
    http, token = studio["http"], studio["cfg"].token
    page = http.get("/")
    assert page.status_code == 200 and token in page.text
    assert "/vendor/meshcat.js" in page.text and "http://" not in page.text.split("<body>")[0]
    assert "script-src 'self';" in page.headers["content-security-policy"]  # no inline or foreign script
    assert http.get("/api/info").status_code == 403
    assert http.get("/api/info", headers={"X-Studio-Token": "wrong"}).status_code == 403
    r = http.get("/api/info", headers={"X-Studio-Token": token})
    assert r.status_code == 200 and r.json()["export_formats"] == list(FORMATS)


def test_host_and_origin_checked(studio):
    http, token = studio["http"], studio["cfg"].token
    r = http.get("/", headers={"Host": "evil.example:8765"})
    assert r.status_code == 403 and "host" in r.json()["error"]
    r = http.post("/api/sessions", headers={"X-Studio-Token": token, "Origin": "http://evil.example"})
    assert r.status_code == 403 and "cross-origin" in r.json()["error"]
    r = http.post("/api/sessions", headers={"X-Studio-Token": token, "Origin": "http://testserver"})
    assert r.status_code == 201


def test_static_assets_and_meshcat_bundle_served(studio):
    http = studio["http"]
    js = http.get("/vendor/meshcat.js")
    assert js.status_code == 200 and "MeshCat" in js.text[:200000]
    for name in ("studio.js", "plots.js", "studio.css"):
        assert http.get(f"/static/{name}").status_code == 200
    assert http.get("/static/../app.py").status_code == 404


def test_route_list_documents_every_route(client):
    routes = client.request("GET", "/api")["routes"]
    assert len(routes) >= 20 and all(r["doc"] for r in routes)


# ---------------------------------------------------------------------- paths
def test_listing_hides_links_leaving_the_root(client):
    listing = client.request("GET", "/api/files?root=0&path=")
    names = {f["name"] for f in listing["files"]} | {d["name"] for d in listing["dirs"]}
    assert SAMPLE in names and "sub" in names
    assert "link_out.txt" not in names and "dir_out" not in names


@pytest.mark.parametrize("path, word", [
    ("../secret.txt", ".."), ("/etc/passwd", "absolute"), ("link_out.txt", "leaves"),
    ("dir_out/secret.txt", "leaves"), ("sub\\..\\x", "forbidden"), ("~/x", "absolute"),
])
def test_open_refuses_paths_outside_the_roots(client, path, word):
    with pytest.raises(StudioError) as e:
        client.call("POST", "/open", {"root": 0, "path": path})
    assert e.value.status == 400 and word in str(e.value)


def test_listing_and_export_refuse_outside_paths(client):
    for q in ("root=0&path=..", "root=0&path=/etc", "root=7&path=", "root=x"):
        with pytest.raises(StudioError):
            client.request("GET", f"/api/files?{q}")
    # the recordings folder and the samples are read-only: exports go to the export folder only
    for root in (0, 1):
        with pytest.raises(StudioError, match="read-only"):
            client.call("POST", "/export", {"format": "json", "root": root, "path": "x.json"})
    for bad in ("../x.json", "/tmp/x.json", "dir_out/x.json"):
        with pytest.raises(StudioError):
            client.call("POST", "/export", {"format": "json", "path": bad})


# ---------------------------------------------------------------------- bodies
def test_oversized_upload_and_request_refused(client, studio):
    r = client.raw("POST", f"/api/sessions/{client.session}/upload?name=big.csv", content=b"x" * (1024 * 1024 + 1))
    assert r.status_code == 413 and "too large" in r.json()["error"]
    r = client.raw("POST", f"/api/sessions/{client.session}/map", content=b"{" + b" " * (1024 * 1024 + 10) + b"}",
                   headers={"content-type": "application/json"})
    assert r.status_code == 413


def test_malformed_inputs_get_one_clear_line(client):
    with pytest.raises(StudioError) as e:
        client.call("POST", "/open", {"root": 0, "path": "broken.csv"})
    assert "broken.csv" in str(e.value) and "Traceback" not in str(e.value)
    r = client.raw("POST", f"/api/sessions/{client.session}/upload?name=junk.bvh", content=b"HIERARCHY\nROOT x {\n")
    job = r.json()["job"]
    with pytest.raises(StudioError) as e:
        client.wait(job)
    assert "junk.bvh" in str(e.value) and "\n" not in str(e.value)
    r = client.raw("POST", f"/api/sessions/{client.session}/map", content=b"not json",
                   headers={"content-type": "application/json"})
    assert r.status_code == 400 and "JSON" in r.json()["error"]
    with pytest.raises(StudioError, match="invalid upload name"):
        client.call("POST", "/upload?name=../../x.csv", content=b"abc")
    with pytest.raises(StudioError, match="edit operation"):
        client.call("POST", "/edit", {"op": "explode"})
    with pytest.raises(StudioError, match="nothing to work on"):
        client.call("POST", "/edit", {"op": "trim", "start_s": 0, "end_s": 1})
    with pytest.raises(StudioError, match="open a recording"):
        client.call("POST", "/map", {"linear": {}})


def test_upload_opens_a_recording(client):
    data = (sample_dir() / "Ges02_balancinghands.csv").read_bytes()
    info = client.call("POST", "/upload?name=Ges02_balancinghands.csv", content=data)
    assert info["frames"] > 10 and info["format"] == "kinect_v2" and "segments" in info
    assert client.call("GET", "")["recording"]["name"] == "Ges02_balancinghands.csv"


def test_an_upload_records_the_users_file_name_not_the_temporary_copy(studio):
    name = "Ges02_balancinghands.csv"
    c = StudioClient(studio["http"])
    c.call("POST", f"/upload?name={name}", content=(sample_dir() / name).read_bytes())
    tmp = str(studio["http"].app.state.studio.sessions[c.session].tmp)
    c.call("POST", "/map", {"linear": {"preset": "calibrated"}, "optimised": None})
    c.call("POST", "/edit", {"op": "trim", "start_s": 0.0, "end_s": 0.6})
    c.call("POST", "/time", {"policy": "demonstrated", "transitions": False})
    c.call("POST", "/save", {"name": "uploaded_wave"})
    entry = Library(studio["lib"]).get("uploaded_wave")
    assert entry.source_demonstration == name and entry.source_hash  # the recording is still copied
    assert entry.source().source == name and entry.motion.source == name
    stored = (studio["lib"] / "uploaded_wave.json").read_text()
    assert tmp not in stored and "retarget-studio-" not in stored and "uploads" not in stored


def test_sessions_and_jobs_are_private(studio, mapped, client):
    c, _ = mapped
    assert client.call("GET", "")["working"] is None  # another tab sees nothing of c's work
    r = client.raw("POST", f"/api/sessions/{c.session}/undo")
    job = c.raw("GET", f"/api/sessions/{c.session}/scene?view=mapping").json()
    if "job" in job:
        assert client.raw("GET", f"/api/jobs/{job['job']}?session={client.session}").status_code == 404
        c.wait(job["job"])
    assert r.status_code in (200, 400)
    assert client.raw("GET", "/api/sessions/nope").status_code == 404
    closed = StudioClient(studio["http"])
    assert closed.call("DELETE", "")["closed"] == closed.session
    assert closed.raw("GET", f"/api/sessions/{closed.session}").status_code == 404


# ---------------------------------------------------------------------- pipeline
def test_map_reports_both_methods_and_plots(mapped):
    c, state = mapped
    ev = state["evaluations"]
    assert set(ev) == {"linear", "optimised"}
    assert ev["linear"]["summary"]["collision_frames"] > 0 and ev["optimised"]["summary"]["collision_frames"] == 0
    plots = c.call("GET", "/plots?view=mapping")
    lin = plots["methods"]["linear"]
    assert len(lin["times"]) == len(lin["clearance_m"]) == len(lin["joints_deg"]["RightElbowRoll"])
    # the timeline marks are exactly the frames whose clearance is below the margin
    marked = [t for t, cl in zip(lin["times"], lin["clearance_m"]) if cl < 0]
    assert marked and all(any(a <= t <= b for a, b in lin["collision_intervals"]) for t in marked)
    scene = c.call("GET", "/scene?view=mapping")
    assert scene["performer"] and [r["label"] for r in scene["robots"]] == ["linear", "optimised"]
    assert any("/robot_0/" in p for p in scene["hit_paths"])  # linear's colliding pair can light up
    assert not any("/robot_1/" in p for p in scene["hit_paths"])  # optimised never collides


def test_author_time_save_export_play(mapped, studio):
    c, _ = mapped
    st = c.call("POST", "/edit", {"op": "use", "method": "optimised"})
    st = c.call("POST", "/edit", {"op": "segment", "cuts": [2.0]})
    assert len(st["working"]["pieces"]) == 2 and st["working"]["performer_aligned"]
    st = c.call("POST", "/edit", {"op": "piece", "index": 1})
    st = c.call("POST", "/edit", {"op": "trim", "start_s": 0.2, "end_s": 0.8})
    w = st["working"]
    assert abs(w["duration_s"] - 0.6) < 0.05 and not w["timed"]
    # untimed: the performer's own speeds are not the robot's; the one verdict says so and blocks keeping it
    assert not w["check"]["ok"] and "time it first" in w["check"]["verdict"]["line"]
    with pytest.raises(StudioError, match="UNSAFE"):
        c.call("POST", "/export", {"format": "json", "path": "untimed.json"})
    assert c.call("GET", "/scene?view=working")["performer"]
    with pytest.raises(StudioError, match="time it first"):
        c.call("POST", "/edit", {"op": "speed", "factor": 2})
    st = c.call("POST", "/undo")
    assert st["working"]["label"].startswith("piece") and st["can_redo"]
    st = c.call("POST", "/redo")
    st = c.call("POST", "/time", {"policy": "demonstrated", "transitions": False})
    w = st["working"]
    assert w["timed"] and w["check"]["limits"]["ok"] and w["check"]["binding"]["joint"]
    assert w["check"]["ok"] and w["check"]["verdict"]["line"].startswith("SAFE")
    assert w["timing"]["execution"]["tracking_error_deg_mean"] < 5
    plots = c.call("GET", "/plots?view=working")
    assert plots["executed"]["reference_deg"] and len(plots["clearance"]["times"]) > 10
    duration = w["duration_s"]
    st = c.call("POST", "/edit", {"op": "speed", "factor": 0.5})
    assert st["working"]["duration_s"] > 1.5 * duration
    st = c.call("POST", "/edit", {"op": "mirror"})
    assert st["working"]["check"]["limits"]["ok"]
    st = c.call("POST", "/undo")
    st = c.call("POST", "/undo")
    assert abs(st["working"]["duration_s"] - duration) < 1e-9
    saved = c.call("POST", "/save", {"name": "wave_part", "notes": "right hand wave"})
    entry = Library(studio["lib"]).get("wave_part")
    assert entry.parameters["notes"] == "right hand wave" and entry.motion.is_timed
    assert saved["saved"]["content_hash"] == entry.content_hash
    with pytest.raises(StudioError, match="already exists"):
        c.call("POST", "/save", {"name": "wave_part"})
    with pytest.raises(StudioError, match="invalid motion name"):
        c.call("POST", "/save", {"name": "../evil"})
    from retarget.checks.verdict import check
    from retarget.robot import stock_robot

    # a gesture file begins at home (the robot's player would otherwise make the move to the first
    # point itself, at a speed nobody checks): it holds the verdict's move from home first
    lead_in = check(stock_robot("v1"), entry.motion).lead_in
    for fmt in FORMATS:
        out = c.call("POST", "/export", {"format": fmt, "path": f"wave.{fmt}"})
        assert out["root"] == studio["cfg"].exports_root
        back = read_export(stock_robot("v1"), studio["exports"] / out["path"], fmt)
        expected = entry.motion.duration_s + (lead_in["duration_s"] if fmt == "qtrobot-gesture" and lead_in else 0.0)
        assert back.n_frames >= 2 and abs(back.duration_s - expected) < 0.05 + 1e-9, fmt
    played = c.call("POST", "/play")
    assert played["mode"] == "dry-run" and played["commands_sent"] > 10
    with pytest.raises(StudioError, match="repeats must be in 1..20"):
        c.call("POST", "/edit", {"op": "loop", "repeats": 0})
    st = c.call("POST", "/edit", {"op": "join", "library": "wave_part"})  # loop is join with itself
    assert st["working"]["duration_s"] > 2 * duration and st["working"]["check"]["limits"]["ok"]
    # the library motion opens in another tab, with the recording it stores
    other = StudioClient(studio["http"])
    summary = other.call("POST", "/open", {"library": "wave_part"})
    assert summary["timed"] and other.call("GET", "")["recording"]["frames"] > 0
    assert any(m["name"] == "wave_part" for m in other.request("GET", "/api/library")["motions"])
    # and a motion file in a root opens as the working motion
    opened = other.call("POST", "/open", {"root": studio["cfg"].exports_root, "path": "wave.json"})
    assert opened["timed"] and opened["check"]["limits"]["ok"] and other.call("GET", "")["recording"] is None


def test_concurrent_saves_keep_the_library_whole(studio, mapped):
    lib = Library(studio["lib"])
    if "wave_part" not in lib:
        pytest.skip("needs the pipeline test's library entry")
    tabs = [StudioClient(studio["http"]) for _ in range(3)]
    for t in tabs:
        t.call("POST", "/open", {"library": "wave_part"})
    results: list = [None] * len(tabs)

    def save(k: int, name: str) -> None:
        try:
            results[k] = tabs[k].call("POST", "/save", {"name": name, "notes": f"tab {k}"})
        except StudioError as exc:
            results[k] = exc

    threads = [threading.Thread(target=save, args=(k, "same" if k < 2 else f"own{k}")) for k in range(len(tabs))]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    same = results[:2]
    assert sum(isinstance(r, StudioError) for r in same) == 1  # one wins, the other is told it exists
    assert all(not isinstance(r, StudioError) for r in results[2:])
    for name in ("same", "own2"):
        assert lib.get(name).motion.is_timed  # every entry readable, hash intact
    assert not list(Path(studio["lib"]).glob(".*.tmp"))
    assert json.loads((Path(studio["lib"]) / "same.json").read_text())["parameters"]["notes"] in ("tab 0", "tab 1")


def test_cli_serves_on_loopback_by_default(tmp_path):
    import socket
    import subprocess
    import sys
    import time

    from retarget.cli.main import build_parser

    args = build_parser().parse_args(["studio"])
    assert args.host == "127.0.0.1" and args.port == 8765 and not args.no_browser
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1]),
           "XDG_STATE_HOME": str(tmp_path / "state")}  # the default autosave folder, kept out of $HOME
    proc = subprocess.Popen([sys.executable, "-m", "retarget.cli.main", "studio", "--no-browser", "--port", str(port),
                             "--library", str(tmp_path / "lib"), "--root", str(tmp_path)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env, cwd=tmp_path)
    try:
        line = proc.stdout.readline()
        assert f"http://127.0.0.1:{port}/" in line, line
        import httpx

        for _ in range(100):
            try:
                page = httpx.get(f"http://127.0.0.1:{port}/", timeout=2)
                break
            except httpx.TransportError:
                time.sleep(0.1)
        assert page.status_code == 200 and "studio-token" in page.text
        assert (tmp_path / "retarget-exports").is_dir()  # the default export folder, in the current folder
    finally:
        proc.terminate()
        proc.wait(10)


def test_studio_check_is_the_one_verdict():
    """The studio's check of a motion is :func:`retarget.checks.verdict.check`'s verdict (on a clip
    with contacts and margin violations), with the clearance curve of the same 5 ms playback."""
    from retarget.checks.playback import check_playback
    from retarget.checks.verdict import check
    from retarget.mapping import get_method
    from retarget.robot import stock_robot
    from retarget.skeleton.cleaning import clean
    from retarget.skeleton.readers import load
    from retarget.studio.checks import check_motion

    robot = stock_robot("v1")
    linear = get_method("linear")(robot, clean(load(sample_dir() / SAMPLE)), model=robot.model)
    part = linear.replace(times=linear.times[45:70], positions=linear.positions[45:70])
    ours = check_motion(robot, part)
    ref = check_playback(part, robot.collision_model)
    assert ref.margin_violation_samples > 0 and ref.collision_samples > 0  # the case that matters
    assert ours["verdict"] == check(robot, part).as_dict() and not ours["ok"]
    assert ours["verdict"]["line"].startswith("UNSAFE") and ours["playback"] == ref.summary()


def test_studio_authoring_runs_under_the_studio_robot_in_job_threads(tmp_path):
    """A studio started with slower measured limits trims and speeds up under those limits, also in
    a job thread (a ContextVar does not reach threads: the session's robot value is what counts)."""
    import threading

    from retarget.motion.path import JointPath
    from retarget.motion.timing import time_motion
    from retarget.robot import QT_JOINT_NAMES, RobotProfile, robot_for
    from retarget.studio.session import Session

    slow = tmp_path / "slow.yaml"
    slow.write_text("units: degrees\njoints:\n  HeadYaw: {velocity: 15.0, acceleration: 40.0}\n")
    robot = robot_for(RobotProfile("v1", str(slow)))
    home = np.asarray(robot.home, dtype=float)
    q = home.copy()
    q[QT_JOINT_NAMES.index("HeadYaw")] = np.radians(30.0)
    motion = time_motion(JointPath(QT_JOINT_NAMES, [0.0, 2.0, 4.0], np.vstack([home, q, home]), method="test"),
                         limits=robot.limits)
    session = Session(robot)
    session.open_motion(motion, "nod")
    done: dict = {}

    def work() -> None:
        done["trim"] = session.edit("trim", {"start_s": 0.5, "end_s": 3.0}, None, lambda *a: None)
        done["speed"] = session.edit("speed", {"factor": 1.5}, None, lambda *a: None)

    t = threading.Thread(target=work)
    t.start()
    t.join(120)
    assert set(done) == {"trim", "speed"}
    lim = robot.limits.reordered(QT_JOINT_NAMES)
    np.testing.assert_allclose(session.working.motion.reordered(QT_JOINT_NAMES).velocity_limits, lim.velocity)
