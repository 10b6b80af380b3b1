"""One clearance engine per (collision model, joint order), owned by the collision model.

``Robot.batch_clearance`` is its collision model's, built once and shared by whoever is handed
the robot or its collision model (the ROS send checks, playback, transitions); there is no
registry that finds a robot from a model, and the Robot stays an immutable value (it pickles as
its profile).
"""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

from retarget.robot import QT_JOINT_NAMES, Robot, RobotProfile, clearance_engine, collision_model_for, stock_robot

#: right arm raised in front, head turned a little (tests/test_ros_safety.py): sweeping
#: RightShoulderPitch to 130.6 deg passes the forearm through the head
BEFORE_HEAD = np.radians([-4.1, 0.0, 50.6, -46.6, -73.1, 90.0, -55.0, -35.0])
RSP = QT_JOINT_NAMES.index("RightShoulderPitch")


@pytest.fixture(scope="module")
def robot() -> Robot:
    return stock_robot("v1")


@pytest.fixture(scope="module")
def configurations(robot) -> np.ndarray:
    rng = np.random.default_rng(7)
    lim = robot.limits
    return rng.uniform(lim.lower, lim.upper, size=(40, len(QT_JOINT_NAMES)))


@pytest.fixture
def constructions(monkeypatch) -> list:
    """Every BatchClearance built while the test runs."""
    import solvers.clearance as clearance

    built: list = []
    original = clearance.BatchClearance.__init__

    def counting(self, *args, **kwargs):
        built.append(self)
        original(self, *args, **kwargs)

    monkeypatch.setattr(clearance.BatchClearance, "__init__", counting)
    return built


def test_the_robot_returns_the_same_batch_twice(robot) -> None:
    one = robot.batch_clearance()
    assert robot.batch_clearance() is one
    assert robot.batch_clearance(tuple(QT_JOINT_NAMES)) is one
    assert one.collision is robot.collision_model
    other_order = tuple(reversed(QT_JOINT_NAMES))
    assert robot.batch_clearance(other_order) is not one
    assert robot.batch_clearance(other_order).kin is not one.kin
    assert clearance_engine(robot.collision_model) is one  # whoever holds the model shares it
    assert robot.collision_model.batch_clearance() is one
    assert not hasattr(robot.collision_model, "_robot_context")  # no way back from a model to a robot


def test_the_robot_is_a_value(robot) -> None:
    robot.batch_clearance()  # a filled cache is no part of the value
    assert robot == Robot(RobotProfile("v1")) and hash(robot) == hash(Robot(RobotProfile("v1")))
    again = pickle.loads(pickle.dumps(robot))
    assert again == robot and again.profile == robot.profile
    assert "model" not in vars(again)  # a worker rebuilds the parts from the profile
    with pytest.raises(Exception):
        robot.profile = RobotProfile("v2")


def test_whoever_is_handed_the_robot_shares_its_batch(robot, constructions) -> None:
    from retarget.backends.ros.safety import SendChecker

    shared = robot.batch_clearance()
    constructions.clear()
    assert SendChecker.for_robot(robot)._batch is shared
    assert constructions == []


def test_another_collision_model_gets_its_own_engine(robot) -> None:
    other = collision_model_for(robot.model)
    mine = clearance_engine(other)
    assert mine is not robot.batch_clearance() and mine.collision is other
    assert clearance_engine(other) is mine


def test_shared_results_equal_a_fresh_batch_and_fcl(robot, configurations) -> None:
    from solvers.clearance import BatchClearance

    from retarget.backends.ros.safety import SendChecker
    from retarget.metrics.pose import frame_clearance

    collision = robot.collision_model
    fresh_c, fresh_i = BatchClearance(collision, QT_JOINT_NAMES, collision.model.pinocchio_model).clearances(
        configurations)
    np.testing.assert_array_equal(frame_clearance(configurations, collision), fresh_c)
    c, pairs = SendChecker.for_robot(robot).clearances(configurations)
    np.testing.assert_array_equal(c, fresh_c)
    assert pairs == [robot.batch_clearance().pair_name(int(k)) for k in fresh_i]
    fcl = np.array([collision.min_clearance(q)[0] for q in configurations[:8]])
    np.testing.assert_allclose(fresh_c[:8], fcl, atol=1e-9)


def test_a_transition_through_the_head_is_routed_around_it(robot) -> None:
    from retarget.motion.transitions import plan_transition

    behind = BEFORE_HEAD.copy()
    behind[RSP] = math.radians(130.6)
    move, _report = plan_transition(BEFORE_HEAD, behind, collision_model=robot.collision_model,
                                    limits=robot.limits)
    assert move.diagnostics["transition"]["via"] is not None  # the straight move collides: routes searched


def test_stand_in_models_get_no_batch() -> None:
    class StandIn:
        def min_clearance(self, q):  # noqa: ANN001, ANN201
            return 1.0, "a|b"

    assert clearance_engine(StandIn()) is None
