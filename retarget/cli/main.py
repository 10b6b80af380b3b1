"""Entry point of the ``retarget`` command.

Global options choose the robot profile every command works with (one mechanism for all of
them): ``retarget [--robot-variant v1|v2] [--limits FILE] [--calibration FILE] COMMAND ...``,
also settable through ``RETARGET_ROBOT_VARIANT``, ``RETARGET_LIMITS``, ``RETARGET_CALIBRATION``
(an option wins over its variable). They build a :class:`retarget.robot.RobotProfile` and from
it the one :class:`retarget.robot.Robot` of the command, handed to it as ``args.chosen_robot``
and passed on as an argument to everything that needs robot facts; motions written record its
profile. Nothing in an input file changes it (docs/safety.md). A sub-command option with ``dest="alias_robot_<key>"``
(e.g. ``retarget run --calibration``) is an alias of the global one.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from pathlib import Path

import retarget
from retarget.cli._io import OUTPUTS, add_mkdir_options, check_outputs

#: Sub-commands in the order ``--help`` lists them.
COMMANDS: tuple[str, ...] = (
    "demo",
    "inspect",
    "run",
    "execute",
    "compare",
    "batch",
    "time",
    "check",
    "library",
    "author",
    "view",
    "play",
    "live",
    "record",
    "gestures",
    "convert",
    "studio",
    "robot",
)


def build_parser() -> argparse.ArgumentParser:
    from retarget.cli._numbers import OneLineParser

    parser = OneLineParser(  # usage errors in one line naming the flag (sub-commands inherit it)
        prog="retarget",
        description="Turn recorded human skeletons into safe QTrobot motions.",
    )
    parser.add_argument("--version", action="version", version=f"retarget {retarget.__version__}")
    from retarget.robot import ENV_CALIBRATION, ENV_LIMITS, ENV_VARIANT, VARIANTS

    g = parser.add_argument_group(
        "robot profile (for every command; default QTrobot V1 with its stock limits)")
    g.add_argument("--robot-variant", dest="robot_variant", choices=VARIANTS, default=None,
                   help=f"QTrobot variant whose limits apply (env {ENV_VARIANT}; default v1)")
    g.add_argument("--limits", dest="robot_limits", metavar="FILE", default=None,
                   help="partial limits YAML merged over the variant's (format of "
                        f"robots/qtrobot_urdf/limits_v1.yaml; env {ENV_LIMITS})")
    g.add_argument("--calibration", dest="robot_calibration", metavar="FILE", default=None,
                   help="per-robot calibration YAML (robots/qtrobot_urdf/calibration.example.yaml): "
                        f"zero offsets and measured stops (env {ENV_CALIBRATION})")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        module_name = f"retarget.cli.cmd_{name}"
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name == module_name:
                continue  # command not built yet
            raise
        module.register(sub)
        if name in sub.choices:
            add_mkdir_options(sub.choices[name], {d for d, kind in OUTPUTS.get(name, {}).items() if kind == "file"})
    return parser


#: Robot profile field -> its global option.
PROFILE_OPTIONS: dict[str, str] = {"variant": "--robot-variant", "limits": "--limits", "calibration": "--calibration"}


def robot_profile(args: argparse.Namespace):  # noqa: ANN201 - retarget.robot.RobotProfile | None
    """The profile the command line and environment configure, or None if neither does.

    Raises:
        retarget.errors.InputError: a sub-command alias contradicts the global option.
        retarget.errors.UnknownNameError: a bad variant in the environment (lists the valid ones).
        solvers.errors.DescriptionError: an unreadable or bad limits/calibration file.
    """
    from retarget.errors import InputError
    from retarget.robot import RobotProfile

    env = RobotProfile.from_env()
    chosen: dict[str, str] = {}
    for key, option in PROFILE_OPTIONS.items():
        value, alias = getattr(args, f"robot_{key}", None), getattr(args, f"alias_robot_{key}", None)
        same = (value == alias) if key == "variant" else (value and alias and Path(value).resolve() == Path(alias).resolve())
        if value is not None and alias is not None and not same:
            raise InputError(f"{option} given twice with different values ({value!r} before the command, "
                             f"{alias!r} after it)")
        if (alias or value) is not None:
            chosen[key] = alias or value
    if env is None and not chosen:
        return None
    base = env or RobotProfile()
    profile = RobotProfile(**{k: chosen.get(k, getattr(base, k)) for k in PROFILE_OPTIONS})
    profile.check_files()
    return profile


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 0
    from retarget.errors import RetargetError
    from retarget.robot import robot_for
    from solvers.errors import SolverError

    try:
        check_outputs(args)  # before any work: a bad --out must not cost the results
        # the one robot value of the command, handed to it as ``args.chosen_robot`` (the stock V1 if nothing is configured)
        args.chosen_robot = robot_for(robot_profile(args))
        code = int(args.func(args) or 0)
        sys.stdout.flush()  # inside the try: a reader that left (``| head``) surfaces here
        return code
    except BrokenPipeError:
        # Python's documented recipe: point stdout at devnull so the exit-time flush is quiet.
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141  # 128 + SIGPIPE, as other command-line tools report it
    except (RetargetError, SolverError) as exc:
        from retarget.errors import one_line

        print(f"retarget {args.command}: error: {one_line(exc, 1000)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"retarget {args.command}: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:  # a file system refusal: read-only, full disk, wrong type of path
        where = f": {exc.filename}" if getattr(exc, "filename", None) else ""
        print(f"retarget {args.command}: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return 2
    except (RecursionError, MemoryError) as exc:
        what = "input nested too deeply" if isinstance(exc, RecursionError) else "out of memory"
        print(f"retarget {args.command}: error: {what}; see docs/safety.md for the input bounds", file=sys.stderr)
        return 2
    except Exception as exc:  # noqa: BLE001 - last resort: one line, not a traceback (RETARGET_DEBUG=1 shows it)
        import os

        if os.environ.get("RETARGET_DEBUG"):
            raise
        print(f"retarget {args.command}: internal error ({type(exc).__name__}: {str(exc)[:200]}); "
              "set RETARGET_DEBUG=1 for the traceback and please report it", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
