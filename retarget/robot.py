"""QTrobot as this project uses it: joint order, parts, and where its description lives."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

#: The project's canonical joint order for every JointPath of QTrobot.
QT_JOINT_NAMES: tuple[str, ...] = (
    "HeadYaw",
    "HeadPitch",
    "RightShoulderPitch",
    "RightShoulderRoll",
    "RightElbowRoll",
    "LeftShoulderPitch",
    "LeftShoulderRoll",
    "LeftElbowRoll",
)

#: Joint order of each command part, as QTrobot's controllers take them.
QT_PARTS: dict[str, tuple[str, ...]] = {
    "head": ("HeadYaw", "HeadPitch"),
    "right_arm": ("RightShoulderPitch", "RightShoulderRoll", "RightElbowRoll"),
    "left_arm": ("LeftShoulderPitch", "LeftShoulderRoll", "LeftElbowRoll"),
}


def description_dir() -> Path:
    """Folder of the installed robot description (URDF, limits, collision data)."""
    return Path(str(resources.files("robots.qtrobot_urdf")))


# --------------------------------------------------------------------------- loaders
# Heavy imports (pinocchio, fcl) stay inside the functions: `retarget --help` must not pay for them.

#: Robot variants with a limits file ``limits_<variant>.yaml`` in :func:`description_dir`.
VARIANTS: tuple[str, ...] = ("v1", "v2")

URDF_FILE = "qtrobot.urdf"
COLLISION_FILE = "collision.yaml"
POSES_FILE = "poses.yaml"


def _check_variant(variant: str) -> str:
    from retarget.errors import UnknownNameError

    if variant not in VARIANTS:
        raise UnknownNameError("robot variant", variant, VARIANTS)
    return variant


def urdf_path() -> Path:
    """Our QTrobot URDF (kinematics of the public description + our body geometry)."""
    return description_dir() / URDF_FILE


def load_limits(variant: str = "v1", overrides=None, calibration=None):
    """Joint limits of a QTrobot variant, in QT_JOINT_NAMES order (rad, rad/s, rad/s^2).

    Args:
        variant: one of :data:`VARIANTS`.
        overrides: a partial limits YAML path, a parsed mapping, or a list of them, merged over
            the variant's defaults in order (same format as ``limits_v1.yaml``).
        calibration: a calibration YAML path (or ``solvers.robot_model.Calibration``); its measured
            stops replace the position limits (converted to model angles).

    Returns:
        solvers.robot_model.JointLimits

    Raises:
        retarget.errors.UnknownNameError: unknown variant.
        solvers.errors.DescriptionError: a bad file, naming the file and key.
    """
    from solvers.robot_model import JointLimits

    _check_variant(variant)
    limits = JointLimits.from_yaml(
        description_dir() / f"limits_{variant}.yaml", overrides=overrides, names=QT_JOINT_NAMES
    )
    if calibration is not None:
        limits = load_calibration(calibration).apply_to_limits(limits)
    return limits


def load_calibration(path):
    """A per-robot calibration file (see ``calibration.example.yaml``) in QT_JOINT_NAMES order."""
    from solvers.robot_model import Calibration

    if isinstance(path, Calibration):
        return path
    return Calibration.from_yaml(path, QT_JOINT_NAMES)


_MODEL_CACHE: dict = {}


def load_model(variant: str = "v1", calibration=None):
    """The QTrobot kinematic model with the variant's (and calibration's) limits.

    Joint vectors are in :data:`QT_JOINT_NAMES` order, radians. Cached per
    (variant, calibration path): treat the returned model as read-only.
    """
    from solvers.robot_model import RobotModel

    _check_variant(variant)
    key = (variant, None if calibration is None else str(Path(calibration).resolve()))
    model = _MODEL_CACHE.get(key)
    if model is None:
        limits = load_limits(variant, calibration=calibration)
        model = RobotModel(urdf_path(), joint_names=QT_JOINT_NAMES, limits=limits)
        _MODEL_CACHE[key] = model
    return model


def load_collision_model(model=None):
    """python-fcl self-collision model from the URDF collision geometry and ``collision.yaml``.

    Args:
        model: the RobotModel to use for kinematics (default: ``load_model()``).

    Returns:
        solvers.collision.CollisionModel
    """
    from solvers.collision import CollisionModel

    model = load_model() if model is None else model
    return CollisionModel(model, urdf_path(), description_dir() / COLLISION_FILE)


def named_pose(name: str):
    """A named configuration from ``poses.yaml`` as a (8,) array, QT_JOINT_NAMES order, radians."""
    import numpy as np

    from retarget.errors import UnknownNameError

    poses = _read_poses()
    if name not in poses:
        raise UnknownNameError("pose", name, poses)
    return np.array(poses[name], dtype=float)


def pose_names() -> tuple[str, ...]:
    """Names of the configurations in ``poses.yaml``."""
    return tuple(_read_poses())


def home_pose():
    """Arms-down home configuration (SRDF right/left_arm_home), (8,) QT_JOINT_NAMES order, radians."""
    return named_pose("home")


def _read_poses() -> dict[str, tuple[float, ...]]:
    import math

    import yaml

    from solvers.errors import DescriptionError

    path = description_dir() / POSES_FILE
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as exc:
        raise DescriptionError(f"{path}: cannot read ({exc})") from exc
    if not isinstance(data, dict) or not isinstance(data.get("poses"), dict):
        raise DescriptionError(f"{path}: key 'poses' must be a mapping of pose name -> joints")
    units = data.get("units", "degrees")
    if units not in ("degrees", "radians"):
        raise DescriptionError(f"{path}: key 'units' must be degrees or radians, got {units!r}")
    factor = math.pi / 180.0 if units == "degrees" else 1.0
    poses: dict[str, tuple[float, ...]] = {}
    for name, joints in data["poses"].items():
        if not isinstance(joints, dict):
            raise DescriptionError(f"{path}: poses.{name} must be a mapping of joint -> angle")
        for joint, value in joints.items():
            if joint not in QT_JOINT_NAMES:
                raise DescriptionError(
                    f"{path}: poses.{name}.{joint}: unknown joint; valid: {', '.join(QT_JOINT_NAMES)}"
                )
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise DescriptionError(f"{path}: poses.{name}.{joint} must be a finite number")
        poses[str(name)] = tuple(float(joints.get(j, 0.0)) * factor for j in QT_JOINT_NAMES)
    return poses
