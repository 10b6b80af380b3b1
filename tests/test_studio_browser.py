"""``retarget studio`` in Debian's real Chromium (Playwright, launched with executable_path):
open a recording, map it, scrub and check the scene shows the robot there, trim, time, save,
export, check the files with the library's own readers, and no console error or network use."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from retarget.viz.browser import find_chromium
from retarget.robot import stock_robot

CHROMIUM = find_chromium()
pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(CHROMIUM is None, reason="needs Debian chromium"),
    pytest.mark.filterwarnings("ignore::DeprecationWarning"),
]
playwright_api = pytest.importorskip("playwright.sync_api")

SAMPLE = "Ges01_wavehand.csv"
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
        "--disable-sync", "--no-first-run", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    from retarget.studio.server import ServerThread, build_config, sample_dir

    base = tmp_path_factory.mktemp("studio_browser")
    root = base / "recordings"
    root.mkdir()
    shutil.copy(sample_dir() / SAMPLE, root / SAMPLE)
    cfg = build_config(roots=[str(root)], library=str(base / "lib"), exports=str(base / "exports"),
                       sessions=str(base / "sessions"))
    with ServerThread(cfg) as srv:
        srv.exports = base / "exports"  # type: ignore[attr-defined]
        yield srv, root, base / "lib"


@pytest.fixture(scope="module")
def page(served):
    srv, _, _ = served
    with playwright_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        context = browser.new_context(viewport={"width": 1400, "height": 1000})
        outside: list[str] = []

        def only_local(route):  # the page must work offline: nothing but this server
            if route.request.url.startswith(srv.url):
                route.continue_()
            else:
                outside.append(route.request.url)
                route.abort()

        context.route("**/*", only_local)
        pg = context.new_page()
        errors: list[str] = []
        pg.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        pg.on("pageerror", lambda e: errors.append(str(e)))
        pg.goto(srv.url)
        pg.wait_for_selector("body[data-ready='1']", timeout=30000)
        pg.errors, pg.outside = errors, outside  # type: ignore[attr-defined]
        yield pg
        browser.close()


def _revision(pg) -> int:  # noqa: ANN001
    return int(pg.evaluate("document.body.dataset.revision || '0'"))


def _click_and_wait_revision(pg, selector: str, timeout_ms: int = 120000) -> None:  # noqa: ANN001
    before = _revision(pg)
    pg.click(selector)
    pg.wait_for_function(f"() => parseInt(document.body.dataset.revision || '0') > {before} || "
                         "!document.getElementById('message').hidden && "
                         "document.getElementById('message').className !== 'ok'", timeout=timeout_ms)
    message = pg.evaluate("document.getElementById('message').hidden ? '' : document.getElementById('message').className + ':' + document.getElementById('message').textContent")
    assert not message or message.startswith("ok:"), message


def _scrub(pg, t: float) -> None:  # noqa: ANN001
    pg.locator("#scrubber").evaluate(f"(e) => {{ e.value = '{t}'; e.dispatchEvent(new Event('input')); }}")


def test_author_a_motion_in_the_browser(page, served):
    from retarget.formats.exports import read_export
    from retarget.library import Library
    from retarget.robot import stock_robot
    from retarget.viz.animation import resample_rows

    srv, root, lib = served
    pg = page
    # open: the recording from the allowed root
    pg.click(f"#file-list li[data-path='{SAMPLE}']")
    pg.wait_for_selector(f"body[data-opened='{SAMPLE}']", timeout=30000)
    assert "154 frames" in pg.inner_text("#recording-info") and "repairs" in pg.inner_text("#recording-info")

    # map: linear + optimised side by side with the performer
    _click_and_wait_revision(pg, "#map-btn")
    assert pg.get_attribute("#scene", "data-view") == "mapping"
    assert "linear" in pg.inner_text("#pose-summary") and "optimised" in pg.inner_text("#pose-summary")

    # scrub to t = 2 s: the linear robot's forearm is where the model puts it at that time
    session = next(iter(srv.app.state.studio.sessions.values()))
    linear = session.mapped["linear"]
    model = stock_robot("v1").model
    _scrub(pg, 2.0)
    assert pg.get_attribute("#scene", "data-time") == "2.0000"
    q = resample_rows(linear.times - linear.times[0], linear.reordered(model.joint_names).positions, np.array([2.0]))[0]
    for link in ("RightElbowRoll_link", "LeftElbowRoll_link", "HeadPitch_link"):
        shown = np.array(pg.evaluate(f"studio.linkPosition(0, '{link}')"))
        np.testing.assert_allclose(shown, model.frame_pose(q, link)[1], atol=1e-4)
    # a frame where linear drives a pair inside its margin: that pair is lit red, and not elsewhere
    plots = session.evaluations["linear"]
    a, b = max(plots["collision_intervals"], key=lambda ab: ab[1] - ab[0])
    hit_paths = session.mapping_scene["hit_paths"]
    _scrub(pg, (a + b) / 2)
    lit = [p for p in hit_paths if pg.evaluate(f"studio.hitVisible('{p}')")]
    assert lit and all("/robot_0/" in p for p in lit)
    _scrub(pg, 0.0)
    assert not any(pg.evaluate(f"studio.hitVisible('{p}')") for p in hit_paths)

    # trim: drag a range across the timeline (about 1.2-2.2 s of 5.17 s), on the optimised motion
    box = pg.locator("#timeline").bounding_box()
    y = box["y"] + box["height"] / 2
    pg.mouse.move(box["x"] + box["width"] * 1.2 / 5.167, y)
    pg.mouse.down()
    pg.mouse.move(box["x"] + box["width"] * 1.7 / 5.167, y, steps=4)
    pg.mouse.move(box["x"] + box["width"] * 2.2 / 5.167, y, steps=4)
    pg.mouse.up()
    start, end = float(pg.input_value("#sel-start")), float(pg.input_value("#sel-end"))
    assert 1.1 < start < 1.3 and 2.1 < end < 2.3
    _click_and_wait_revision(pg, "#trim-btn")
    assert pg.inner_text("#working-label").startswith("trim") and pg.get_attribute("#scene", "data-view") == "working"
    # untimed, the performer's own speeds: the one verdict fails it, and the page blocks keeping it
    check = pg.inner_text("#check")
    assert "checks FAIL" in check and "UNSAFE for qtrobot-v1" in check and "time it first" in check
    assert "Time button" in pg.inner_text("#verdict-line")  # the page's words, not the command line's
    assert pg.is_disabled("#save-btn") and pg.is_disabled("#export-btn") and pg.is_disabled("#play-btn")
    assert "blocked" in pg.inner_text("#verdict-gate")
    pg.check("#force")  # forced: save and export allowed (marked failing), play still blocked
    assert pg.is_enabled("#save-btn") and pg.is_enabled("#export-btn") and pg.is_disabled("#play-btn")
    pg.uncheck("#force")
    assert pg.is_disabled("#save-btn")

    # time: optimal, transitions from and to home; duration, binding joint, executed vs target shown
    pg.select_option("#policy", "optimal")
    _click_and_wait_revision(pg, "#time-btn", timeout_ms=240000)
    timing = pg.inner_text("#timing-info")
    assert "binding:" in timing and "E_t" in timing and "transitions" in timing
    duration = float(pg.inner_text("#timed-duration"))
    assert "checks pass" in pg.inner_text("#check") and "SAFE for qtrobot-v1" in pg.inner_text("#verdict-line")
    assert pg.is_enabled("#save-btn") and pg.is_enabled("#export-btn") and pg.is_enabled("#play-btn")

    # save to the library and export, then read both back with the library's readers
    pg.fill("#save-name", "studio_wave")
    pg.fill("#save-notes", "authored in the browser test")
    pg.click("#save-btn")
    pg.wait_for_selector("body[data-saved='studio_wave']", timeout=60000)
    entry = Library(lib).get("studio_wave")
    assert entry.motion.is_timed and abs(entry.motion.duration_s - duration) < 0.01
    assert entry.parameters["notes"] == "authored in the browser test"
    assert (entry.motion.diagnostics.get("playback") or {}).get("collision_samples") == 0
    assert pg.input_value("#export-path") == "studio_wave.json"  # into the export folder
    pg.click("#export-btn")
    pg.wait_for_selector("body[data-exported='studio_wave.json']", timeout=60000)
    out = srv.exports
    back = read_export(stock_robot("v1"), out / "studio_wave.json", "json")
    np.testing.assert_allclose(back.positions, entry.motion.positions)
    pg.select_option("#export-format", "qtrobot-gesture")  # QTrobot's own gesture file
    assert pg.input_value("#export-path") == "studio_wave.xml"
    pg.click("#export-btn")
    pg.wait_for_selector("body[data-exported='studio_wave.xml']", timeout=60000)
    gesture = read_export(stock_robot("v1"), out / "studio_wave.xml", "qtrobot-gesture")
    assert abs(gesture.duration_s - entry.motion.duration_s) < 0.1

    # exporting onto an existing file asks first: declined, the file stays as it was
    pg.select_option("#export-format", "csv")
    pg.fill("#export-path", "studio_wave.xml")
    kept = (out / "studio_wave.xml").read_bytes()
    asked: list[str] = []
    pg.once("dialog", lambda d: (asked.append(d.message), d.dismiss()))
    pg.click("#export-btn")
    pg.wait_for_selector("body[data-export-kept='studio_wave.xml']", timeout=60000)
    assert asked and "already exists" in asked[0] and (out / "studio_wave.xml").read_bytes() == kept
    assert "left as it was" in pg.inner_text("#message")
    pg.once("dialog", lambda d: d.accept())  # accepted: replaced
    pg.click("#export-btn")
    pg.wait_for_function("() => document.getElementById('save-info').textContent.includes('exported csv')",
                         timeout=60000)
    assert (out / "studio_wave.xml").read_bytes() != kept
    assert not list(root.rglob("studio_wave*"))  # nothing written into the recordings folder

    assert pg.errors == [], pg.errors  # type: ignore[attr-defined]
    # a refused path gets one clear line in the page, not a stack trace
    pg.fill("#export-path", "../outside.json")
    pg.click("#export-btn")
    pg.wait_for_function("() => !document.getElementById('message').hidden && "
                         "document.getElementById('message').className !== 'ok'", timeout=30000)
    msg = pg.inner_text("#message")
    assert "'..' is not allowed" in msg and "Traceback" not in msg
    assert not (root.parent / "outside.json").exists()
    # the only console lines since: Chromium's own notes of the 400 answers (refused path, existing file)
    assert all("400" in e for e in pg.errors), pg.errors  # type: ignore[attr-defined]
    pg.errors.clear()  # type: ignore[attr-defined]
    assert pg.outside == [], pg.outside  # type: ignore[attr-defined]

    # reload: the tab's session comes back (working motion, history, verdict), unsaved work is kept
    label = pg.inner_text("#working-label")
    history = pg.inner_text("#history")
    def leave(d) -> None:  # noqa: ANN001 - a beforeunload prompt, if Chromium shows one
        d.accept()

    pg.on("dialog", leave)
    pg.reload()
    pg.wait_for_selector("body[data-ready='1']", timeout=60000)
    pg.wait_for_selector("body[data-restored]", timeout=60000)
    pg.remove_listener("dialog", leave)
    assert pg.inner_text("#working-label") == label and pg.inner_text("#history") == history
    assert "checks pass" in pg.inner_text("#check") and pg.get_attribute("#scene", "data-view") == "working"
    assert pg.errors == [], pg.errors  # type: ignore[attr-defined]


def test_server_listens_on_loopback_only(served):
    srv, _, _ = served
    assert srv.bound[0] == "127.0.0.1"


def _shot(pg, name: str) -> None:  # noqa: ANN001
    """Screenshots for docs/studio.md when STUDIO_SCREENSHOTS names a folder (docs/ in the repo)."""
    import os

    folder = os.environ.get("STUDIO_SCREENSHOTS")
    if folder:
        Path(folder).mkdir(parents=True, exist_ok=True)
        pg.screenshot(path=str(Path(folder) / f"{name}.png"))


def _time(pg) -> float:  # noqa: ANN001
    return float(pg.get_attribute("#scene", "data-time"))


def test_keyboard_playback_curve_edit_and_fix(page, served):
    """After the authoring test (a timed motion that passes): play it with the keyboard, drag a key
    on a joint curve and see the verdict fail, then fix the linear mapping's collisions with the
    suggested re-solve (previewed, accepted), undo and redo it with Ctrl+Z / Ctrl+Y."""
    pg = page
    assert pg.get_attribute("#scene", "data-view") == "working" and "checks pass" in pg.inner_text("#check")
    duration = float(pg.evaluate("studio.duration"))
    pg.click("#legend")  # focus on the page, not in a field
    pg.keyboard.press("End")
    assert _time(pg) == pytest.approx(duration, abs=1e-3)
    pg.keyboard.press("Home")
    assert _time(pg) == 0.0
    pg.keyboard.press("ArrowRight")
    assert _time(pg) == pytest.approx(1 / 30, abs=1e-4)
    pg.keyboard.press("Space")
    pg.wait_for_function("() => document.body.dataset.playing === '1' && "
                         "parseFloat(document.getElementById('scene').dataset.time) > 0.3", timeout=30000)
    pg.keyboard.press("Space")
    assert pg.evaluate("document.body.dataset.playing") == "0"
    stopped = _time(pg)
    pg.wait_for_timeout(300)
    assert _time(pg) == stopped  # paused: the clock no longer moves

    # every joint's lane between its limits: clicking the elbow's lane picks it for editing
    lanes = pg.locator("#plot-all").bounding_box()
    order = ["RightShoulderPitch", "RightShoulderRoll", "RightElbowRoll", "LeftShoulderPitch", "LeftShoulderRoll",
             "LeftElbowRoll", "HeadPitch", "HeadYaw"]
    names = pg.evaluate("Object.keys(studio.plots.joints_deg)")
    k = names.index("RightElbowRoll")
    pg.mouse.click(lanes["x"] + lanes["width"] / 2, lanes["y"] + (k + 0.5) * lanes["height"] / len(names))
    assert pg.input_value("#plot-joint") == "RightElbowRoll" and set(names) == set(order)
    # drag the elbow's curve down to its limit in the middle of the motion: folded into the head
    mid = duration / 2
    pg.fill("#sel-start", f"{mid - 0.5:.2f}")
    pg.fill("#sel-end", f"{mid + 0.5:.2f}")
    pg.locator("#sel-end").dispatch_event("change")
    box = pg.locator("#plot-joints").bounding_box()
    x, y_curve, y_low = pg.evaluate(f"""() => {{
        const cv = document.getElementById('plot-joints'), m = cv._map, p = studio.plots;
        const ts = p.times, vs = p.joints_deg['RightElbowRoll'];
        let k = 0; while (k < ts.length - 1 && ts[k] < {mid}) k++;
        const lo = p.limits_deg['RightElbowRoll'][0];
        return [m.X({mid}), m.Y(vs[k]), m.Y(lo) + 30];
    }}""")
    before = _revision(pg)
    pg.mouse.move(box["x"] + x, box["y"] + y_curve)
    pg.mouse.down()
    pg.mouse.move(box["x"] + x, box["y"] + (y_curve + y_low) / 2, steps=3)
    pg.mouse.move(box["x"] + x, box["y"] + min(y_low, box["height"] - 2), steps=3)
    pg.mouse.up()
    pg.wait_for_function(f"() => parseInt(document.body.dataset.revision || '0') > {before}", timeout=120000)
    assert pg.inner_text("#working-label").startswith("keys RightElbowRoll")
    assert "checks FAIL" in pg.inner_text("#check") and "clearance" in pg.inner_text("#verdict-line")
    assert pg.evaluate("studio.plots.collision_intervals.length") > 0  # red on the timeline
    assert pg.is_disabled("#save-btn") and pg.is_disabled("#play-btn")
    _shot(pg, "studio-curve-edit")

    # the linear mapping collides: Fix it offers the re-solve, previewed against it, then accepted
    _click_and_wait_revision(pg, "[data-use='linear']")
    assert "checks FAIL" in pg.inner_text("#check")
    fails_before = pg.evaluate("studio.plots.collision_intervals")
    first = pg.locator("#fix-panel button[data-repair='resolve']").first
    first.click()
    pg.wait_for_selector("body[data-preview='resolve']", timeout=120000)
    assert pg.is_visible("#fix-accept") and "re-solve" in pg.inner_text("#fix-preview")
    _shot(pg, "studio-fix-preview")
    _click_and_wait_revision(pg, "#fix-accept")
    label = pg.inner_text("#working-label")
    assert label.startswith("fix: re-solve")
    fails_after = pg.evaluate("studio.plots.collision_intervals")
    assert len(fails_after) < len(fails_before)
    # Ctrl+Z / Ctrl+Y walk the history
    pg.click("#legend")
    before = _revision(pg)
    pg.keyboard.press("Control+z")
    pg.wait_for_function(f"() => parseInt(document.body.dataset.revision || '0') > {before}", timeout=60000)
    assert pg.inner_text("#working-label").startswith("use linear")
    before = _revision(pg)
    pg.keyboard.press("Control+y")
    pg.wait_for_function(f"() => parseInt(document.body.dataset.revision || '0') > {before}", timeout=60000)
    assert pg.inner_text("#working-label") == label
    # opening another file over this unsaved work asks first; declined, nothing changes
    asked: list[str] = []
    pg.once("dialog", lambda d: (asked.append(d.message), d.dismiss()))
    pg.click(f"#file-list li[data-path='{SAMPLE}']")
    pg.wait_for_timeout(300)
    assert asked and "not saved" in asked[0] and pg.inner_text("#working-label") == label
    assert pg.errors == [], pg.errors  # type: ignore[attr-defined]


def test_library_manager_rename_tag_search_delete(page, served):
    """The entry the authoring test saved: renamed, tagged and noted, found by a tag, deleted."""
    from retarget.library import Library

    _, _, lib_dir = served
    pg, lib = page, Library(lib_dir)
    assert "studio_wave" in lib
    pg.click("#library-list li[data-name='studio_wave']")
    assert pg.is_visible("#lib-details") and "SAFE" in pg.inner_text("#lib-meta")
    assert "authored in the browser test" == pg.input_value("#lib-notes")
    pg.fill("#lib-new-name", "wave_renamed")
    pg.click("#lib-rename")
    pg.wait_for_function("() => (document.body.dataset.library || '').split(',').includes('wave_renamed')", timeout=30000)
    assert "studio_wave" not in lib and "wave_renamed" in lib
    # another tab's list follows when it gets the focus (and every 10 s)
    other = pg.context.new_page()
    other_errors: list[str] = []
    other.on("pageerror", lambda e: other_errors.append(str(e)))
    other.goto(pg.url)
    other.wait_for_selector("body[data-ready='1']", timeout=60000)
    assert "wave_renamed" in other.evaluate("document.body.dataset.library").split(",")
    assert not other.evaluate("document.body.dataset.restored")  # a new tab: its own new session
    pg.fill("#lib-tags", "greeting, right-arm")
    pg.fill("#lib-notes", "hello wave, right hand")
    pg.click("#lib-annotate")
    pg.wait_for_selector("#library-list li[data-name='wave_renamed'] .tag", timeout=30000)
    other.evaluate("window.dispatchEvent(new Event('focus'))")
    other.wait_for_selector("#library-list li[data-name='wave_renamed'] .tag", timeout=30000)
    other.close()
    assert other_errors == []
    pg.bring_to_front()
    _shot(pg, "studio-library")
    entry = lib.get("wave_renamed")
    assert entry.parameters["tags"] == ["greeting", "right-arm"] and entry.parameters["notes"] == "hello wave, right hand"
    pg.fill("#lib-search", "nothing-like-this")
    pg.wait_for_function("() => document.body.dataset.library === ''", timeout=30000)
    pg.fill("#lib-search", "greeting")
    pg.wait_for_function("() => document.body.dataset.library === 'wave_renamed'", timeout=30000)
    pg.click("#library-list li[data-name='wave_renamed']")
    asked: list[str] = []
    pg.once("dialog", lambda d: (asked.append(d.message), d.accept()))
    pg.click("#lib-delete")
    pg.wait_for_function("() => document.body.dataset.library === ''", timeout=30000)
    assert asked and "Delete wave_renamed" in asked[0] and "wave_renamed" not in lib
    pg.fill("#lib-search", "")
    pg.locator("#lib-search").dispatch_event("input")
    assert pg.errors == [], pg.errors  # type: ignore[attr-defined]
