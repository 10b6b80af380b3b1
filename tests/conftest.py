"""Shared test helpers: where the shared datasets live, and the bundled sample.

``SHARED`` is ``$RETARGET_SHARED`` if set, else ``<repo>/../shared``. Tests that
need it use the ``requires_shared`` marker (skipped when the folder is absent).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from pathlib import Path

import pytest

SHARED: Path = Path(os.environ.get("RETARGET_SHARED") or Path(__file__).resolve().parents[2] / "shared")
DATA: Path = SHARED / "data"
PAPER_DATA: Path = SHARED / "reference" / "paper_data"

#: Bundled Kinect v2 sample (MIT, LabanotationSuite): right hand raised and waved.
SAMPLE: Path = Path(__file__).resolve().parents[1] / "retarget" / "data" / "samples" / "Ges01_wavehand.csv"

requires_shared = pytest.mark.skipif(not DATA.exists(), reason=f"shared data not found at {SHARED}")


def wait_for(cond: Callable[[], bool], timeout: float = 10.0, step: float = 0.02) -> bool:
    """Poll ``cond`` every ``step`` s until it holds (True) or ``timeout`` s have passed (False):
    tests of live processes wait for what they observe, never for a fixed time."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(step)
    return False


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    """The shared folder (tests using it must also carry ``requires_shared``)."""
    if not SHARED.exists():
        pytest.skip(f"shared data not found at {SHARED}")
    return SHARED


@pytest.fixture(scope="session")
def sample_path() -> Path:
    """Path of the bundled Kinect v2 sample recording (Ges01_wavehand.csv)."""
    return SAMPLE


@pytest.fixture(scope="session")
def robot():
    """The stock QTrobot V1 (``retarget.robot.stock_robot("v1")``): the explicit robot of the tests."""
    from retarget.robot import stock_robot

    return stock_robot("v1")


@pytest.fixture(scope="module")
def model(robot):
    """The stock V1 robot's kinematic model."""
    return robot.model


@pytest.fixture(scope="module")
def collision(robot):
    """The stock V1 robot's collision model (on :func:`model`)."""
    return robot.collision_model


@pytest.fixture(scope="module")
def linear_motion_file(tmp_path_factory) -> Path:
    """``motion.json`` written by ``retarget run SAMPLE --method linear`` (the CLI entry point)."""
    from retarget.cli.main import main

    out = tmp_path_factory.mktemp("linear_motion") / "motion.json"
    assert main(["run", str(SAMPLE), "--method", "linear", "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="session", autouse=True)
def compiled_code_built(tmp_path_factory) -> None:
    """Build the generated C the suite runs on before its first test (a warm cache: ~1 s).

    A library is compiled in the background on first use and a process switches from the
    NumPy path to it when it is there: the same numbers to rounding, but a switch in the
    middle of a test made results depend on the compiler's timing (the batch tests compare
    a worker's JSON with this process's byte for byte). So every code path the tests share
    runs once here -- both optimised modes, a live step, the comparison of one recording with
    its checks and playback -- and the builds are waited for. Tests of the fallback switch code
    generation off themselves (``RETARGET_CODEGEN=0``, their own cache folders)."""
    from solvers import codegen

    if not codegen.enabled():
        return
    from retarget.evaluation.compare import compare_files
    from retarget.mapping.optimised import live_retargeter, retarget_optimised
    from retarget.robot import stock_robot
    from retarget.skeleton.cleaning import clean
    from retarget.skeleton.readers import load

    robot = stock_robot("v1")
    demo = clean(load(SAMPLE)).select_frames(slice(0, 20))
    folder = tmp_path_factory.mktemp("codegen_warm")
    (folder / "in").mkdir()
    (folder / "in" / SAMPLE.name).write_text("\n".join(SAMPLE.read_text().splitlines()[:20]) + "\n")
    # twice: some kernels are asked for only once the functions they call are compiled (the
    # segment certificate calls the generated distances)
    for round_ in range(2):
        for mode in ("trajectory", "streaming"):
            retarget_optimised(robot, demo, mode=mode)
        live = live_retargeter(robot)
        for k in range(3):
            live.step(demo.positions[k], demo.joint_names, float(demo.times[k]))
        compare_files(robot, [folder / "in"], ("linear", "optimised"), workers=1, out_dir=folder / f"out{round_}")
        codegen.wait_all()
    # and the values derived on the way (some computed while the compiler ran, remembered per
    # configuration) dropped: the tests start from what a fresh process would compute
    robot.model.forget_derived()
    robot.collision_model.forget_derived()


def pytest_sessionfinish(session, exitstatus) -> None:  # noqa: ARG001 - pytest hook signature
    """Shut rospy down while the session's streams are still open, and drop its exit hook.

    ``rospy.core`` registers an ``atexit`` hook that logs "signal_shutdown [atexit]"; by the time
    it runs, pytest has closed the capture streams the test-time log handlers write to, so a
    green run ended in a "--- Logging error ---" traceback. Running the same shutdown here (the
    hooks rospy would run, once) and unregistering the exit hook leaves nothing to log later.
    """
    import atexit
    import sys

    core = sys.modules.get("rospy.core")
    if core is None:
        return
    import logging

    # its log handlers may write to streams pytest has closed: no "--- Logging error ---" dump
    raising, logging.raiseExceptions = logging.raiseExceptions, False
    try:
        core.signal_shutdown("pytest session finished")
    finally:
        logging.raiseExceptions = raising
        atexit.unregister(core._ros_atexit)
