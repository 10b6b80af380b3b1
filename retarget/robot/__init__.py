"""QTrobot as this project uses it: joint order, parts, where its description lives, and the robot value.

The robot is one explicit, immutable value, :class:`Robot` (its profile, limits, kinematic and
collision models, clearance engine, home, calibration), built once at the edge -- the CLI
(``args.chosen_robot``), the studio server, each batch worker, an example -- with
:func:`stock_robot` or :func:`robot_for`, and passed as an argument to whatever needs robot facts.
"""

from __future__ import annotations

import dataclasses
import functools
import os
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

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


# --------------------------------------------------------------------------- robot profile
#: Environment variables that configure the robot profile (the command-line options win).
ENV_VARIANT = "RETARGET_ROBOT_VARIANT"
ENV_LIMITS = "RETARGET_LIMITS"
ENV_CALIBRATION = "RETARGET_CALIBRATION"


@dataclass(frozen=True)
class RobotProfile:
    """Which QTrobot the motions are for: variant, a user limits-override file, a calibration file.

    A :class:`Robot` is built from one (:func:`robot_for`); every motion written for that robot
    records it (``JointPath.robot`` = :attr:`name`, ``diagnostics["robot_profile"]`` =
    :meth:`describe`).

    Attributes:
        variant: one of :data:`VARIANTS`.
        limits: partial limits YAML merged over the variant's (same format as ``limits_v1.yaml``), or None.
        calibration: per-robot calibration YAML (see ``calibration.example.yaml``), or None.
    """

    variant: str = "v1"
    limits: str | None = None
    calibration: str | None = None

    def __post_init__(self) -> None:
        _check_variant(self.variant)
        for key in ("limits", "calibration"):
            value = getattr(self, key)
            if value is not None:  # absolute, so the record in a motion stays meaningful elsewhere
                object.__setattr__(self, key, str(Path(value).expanduser().resolve()))

    @property
    def name(self) -> str:
        """Robot name written into motions, e.g. ``"qtrobot-v2"``."""
        return f"qtrobot-{self.variant}"

    def describe(self) -> dict[str, Any]:
        """JSON-ready record of this profile (what a motion's diagnostics keep)."""
        return {"robot": self.name, "variant": self.variant, "limits_file": self.limits,
                "calibration_file": self.calibration}

    def label(self) -> str:
        """One line for messages: ``qtrobot-v2 (limits FILE, calibration FILE)``."""
        files = [f"{k} {v}" for k, v in (("limits", self.limits), ("calibration", self.calibration)) if v]
        return self.name + (f" ({', '.join(files)})" if files else "")

    def check_files(self) -> None:
        """Load the files once so a bad one fails now, naming the file (DescriptionError)."""
        if self.limits is not None or self.calibration is not None:
            variant_limits(self.variant, self.limits, self.calibration)

    def stamp(self, path: Any, *, timed: bool = False) -> Any:
        """``path`` (a JointPath) recorded as made under this profile, or with ``timed`` as timed
        under it (``diagnostics["timing"]["robot_profile"]``); ``robot`` becomes :attr:`name`."""
        diag = dict(path.diagnostics)
        if timed:
            diag["timing"] = {**dict(diag.get("timing", {})), "robot_profile": self.describe()}
        else:
            diag["robot_profile"] = self.describe()
        return path.replace(robot=self.name, diagnostics=diag)

    @classmethod
    def from_description(cls, d: Mapping[str, Any] | None, robot: str = "qtrobot-v1") -> "RobotProfile":
        """The profile a motion records (``diagnostics["robot_profile"]``, else its ``robot`` name)."""
        if isinstance(d, Mapping) and d.get("variant"):
            return cls(str(d["variant"]), d.get("limits_file"), d.get("calibration_file"))
        return cls(robot.split("-")[-1] if "-" in robot else robot)

    @classmethod
    def from_env(cls, environ: Mapping[str, str] | None = None) -> "RobotProfile | None":
        """The profile set by :data:`ENV_VARIANT`, :data:`ENV_LIMITS`, :data:`ENV_CALIBRATION`, or None."""
        env = os.environ if environ is None else environ
        values = {k: env.get(v) or None for k, v in (("variant", ENV_VARIANT), ("limits", ENV_LIMITS),
                                                     ("calibration", ENV_CALIBRATION))}
        if not any(values.values()):
            return None
        if values["variant"] is not None and values["variant"] not in VARIANTS:
            from retarget.errors import UnknownNameError

            raise UnknownNameError(f"robot variant (from {ENV_VARIANT})", values["variant"], VARIANTS)
        return cls(values["variant"] or "v1", values["limits"], values["calibration"])


# --------------------------------------------------------------------------- the robot value
@dataclass(frozen=True)
class Robot:
    """The robot one command works with: one explicit, immutable value built from one profile.

    Built once at the edge (the CLI from its options and the environment, the studio app,
    each batch worker process, an example or benchmark) and passed as an argument to every
    function that needs robot facts. It owns the kinematic model, the collision model, one
    clearance engine per joint order (:meth:`batch_clearance`), limits, home and calibration.
    Parts are loaded on first use (so ``retarget library list`` does not pay for Pinocchio)
    and then fixed; equality and hashing are the profile's. Nothing inside a motion or library
    entry contributes to it: a motion's recorded profile is provenance (:func:`motion_profile`),
    compared with this one and reported. Pickles as its profile (a worker rebuilds the parts).
    """

    profile: RobotProfile = dataclasses.field(default_factory=lambda: RobotProfile())
    def __reduce__(self):  # noqa: ANN204 - the profile is the value; models are rebuilt
        return (type(self), (self.profile,))

    @functools.cached_property
    def limits(self):  # noqa: ANN201 - solvers.robot_model.JointLimits (QT_JOINT_NAMES order)
        return variant_limits(self.profile.variant, self.profile.limits, self.profile.calibration)

    @functools.cached_property
    def model(self):  # noqa: ANN201 - solvers.robot_model.RobotModel (QT_JOINT_NAMES order)
        return _build_model(self.limits)

    @functools.cached_property
    def collision_model(self):  # noqa: ANN201 - solvers.collision.CollisionModel on :attr:`model`
        return collision_model_for(self.model)

    def batch_clearance(self, joint_names: tuple[str, ...] = QT_JOINT_NAMES):  # noqa: ANN201
        """The one :class:`solvers.clearance.BatchClearance` of :attr:`collision_model` for
        configurations in ``joint_names`` order, built on first use and then shared by playback,
        transitions, pose metrics and the ROS send checks (the collision model owns it)."""
        return self.collision_model.batch_clearance(tuple(joint_names))

    def limits_under(self, calibration: Any):  # noqa: ANN201 - solvers.robot_model.JointLimits
        """This robot's variant and limits file under another ``calibration`` (a YAML path or
        ``solvers.robot_model.Calibration``): its measured stops replace the position limits."""
        return variant_limits(self.profile.variant, self.profile.limits, calibration)

    @functools.cached_property
    def calibration(self):  # noqa: ANN201 - solvers.robot_model.Calibration | None
        return None if self.profile.calibration is None else load_calibration(self.profile.calibration)

    @functools.cached_property
    def home(self):  # noqa: ANN201 - (8,) np.ndarray, QT_JOINT_NAMES order, radians (read-only)
        q = named_pose("home")
        q.setflags(write=False)
        return q

    def home_in(self, joint_names: tuple[str, ...]):  # noqa: ANN201
        """:attr:`home` (radians) in ``joint_names`` order, a fresh writable array."""
        import numpy as np

        return np.array([self.home[QT_JOINT_NAMES.index(n)] for n in joint_names], dtype=float)

    def stamp(self, path: Any, *, timed: bool = False) -> Any:
        """:meth:`RobotProfile.stamp` of this robot's profile."""
        return self.profile.stamp(path, timed=timed)

    def label(self) -> str:
        """:meth:`RobotProfile.label` of this robot's profile."""
        return self.profile.label()


def stock_robot(variant: str = "v1") -> Robot:
    """The stock QTrobot of ``variant`` (no limits or calibration file), one shared value per variant
    (a Robot is immutable, so sharing it only shares the loading of its parts)."""
    robot = _STOCK.get(variant)
    if robot is None:
        robot = _STOCK.setdefault(_check_variant(variant), Robot(RobotProfile(variant)))
    return robot


_STOCK: dict[str, Robot] = {}


def robot_for(profile: RobotProfile | None) -> Robot:
    """The :class:`Robot` of ``profile``: the shared :func:`stock_robot` for a stock profile
    (None: stock V1), else a new value whose files are read now (a bad one fails here, and an
    edit of them later does not change this robot)."""
    profile = profile or RobotProfile()
    if profile.limits is None and profile.calibration is None:
        return stock_robot(profile.variant)
    robot = Robot(profile)
    robot.limits, robot.calibration  # noqa: B018 - read the files once, at the edge
    return robot


def motion_profile(path: Any) -> RobotProfile | None:
    """The profile a motion *records* it was made (and, once timed, timed) under: provenance only.

    Never used to load limits (a motion file cannot choose its own safety limits); None if the
    record is missing or malformed.
    """
    diag = getattr(path, "diagnostics", {}) or {}
    if not isinstance(diag, Mapping):
        return None
    timing = diag.get("timing") if isinstance(diag.get("timing"), Mapping) else {}
    record = timing.get("robot_profile") or diag.get("robot_profile")
    try:
        return RobotProfile.from_description(record if isinstance(record, Mapping) else None,
                                             str(getattr(path, "robot", "qtrobot-v1")))
    except Exception:  # noqa: BLE001 - a malformed record is only missing provenance
        return None


def profile_change_note(path: Any, robot: Robot, limits=None) -> str | None:  # noqa: ANN001
    """A sentence if the timed motion ``path`` is re-verified under other limits than it was timed under.

    Compares the recorded profile and the stored velocity/acceleration limits with ``robot``'s
    (its limits, or ``limits`` if given). None when they agree or the motion is not timed.
    """
    import numpy as np

    profile = robot.profile
    if getattr(path, "velocity_limits", None) is None or getattr(path, "acceleration_limits", None) is None:
        return None
    lim = (limits if limits is not None else robot.limits).reordered(path.joint_names)
    recorded = motion_profile(path)
    differs = [n for n, v, a, v2, a2 in zip(path.joint_names, path.velocity_limits, path.acceleration_limits,
                                            lim.velocity, lim.acceleration)
               if not (np.isclose(v, v2, rtol=1e-9, atol=1e-12) and np.isclose(a, a2, rtol=1e-9, atol=1e-12))]
    if recorded == profile and not differs:
        return None
    what = f"; speed limits differ for {', '.join(differs)}" if differs else ""
    made = recorded.label() if recorded is not None else "an unrecorded profile"
    return (f"timed under {made}, re-verified under {profile.label()}{what}: "
            "re-time it (retarget time) for this robot")


# --------------------------------------------------------------------------- building the parts
def variant_limits(variant: str, overrides=None, calibration=None):  # noqa: ANN001, ANN201
    """Joint limits of a QTrobot variant, in QT_JOINT_NAMES order (rad, rad/s, rad/s^2).

    ``overrides``: a partial limits YAML path, a parsed mapping, or a list of them, merged over
    the variant's defaults in order (same format as ``limits_v1.yaml``); ``calibration``: a
    calibration YAML path (or ``solvers.robot_model.Calibration``) whose measured stops replace
    the position limits (converted to model angles). Raises UnknownNameError (variant) or
    solvers.errors.DescriptionError (a bad file, naming the file and key).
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


def _build_model(limits):  # noqa: ANN001, ANN202 - JointLimits -> solvers.robot_model.RobotModel
    """The QTrobot kinematic model (joint vectors in QT_JOINT_NAMES order, radians) with ``limits``."""
    from solvers.robot_model import RobotModel

    return RobotModel(urdf_path(), joint_names=QT_JOINT_NAMES, limits=limits)


def collision_model_for(model):  # noqa: ANN001, ANN201 - solvers.collision.CollisionModel
    """python-fcl self-collision model of ``model`` (a RobotModel) from the URDF collision
    geometry and ``collision.yaml``. A :class:`Robot` owns its own (:attr:`Robot.collision_model`);
    this builds one for another model (a test's variant of the kinematics)."""
    from solvers.collision import CollisionModel

    return CollisionModel(model, urdf_path(), description_dir() / COLLISION_FILE)


def clearance_engine(collision_model: Any, joint_names: tuple[str, ...] | None = None):  # noqa: ANN201
    """``collision_model``'s own shared :class:`solvers.clearance.BatchClearance` for joints in
    ``joint_names`` order (default: the collision model's order; see
    ``solvers.collision.CollisionModel.batch_clearance``), or None for stand-ins that are not a
    ``solvers.collision.CollisionModel`` (they are queried one configuration at a time)."""
    kinematics = getattr(collision_model, "model", None)
    engine = getattr(collision_model, "batch_clearance", None)
    if engine is None or not (hasattr(collision_model, "geometries") and hasattr(kinematics, "pinocchio_model")):
        return None
    return engine(tuple(joint_names or kinematics.joint_names))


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
