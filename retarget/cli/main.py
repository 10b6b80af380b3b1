"""Entry point of the ``retarget`` command."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

import retarget

#: Sub-commands in the order ``--help`` lists them.
COMMANDS: tuple[str, ...] = (
    "demo",
    "inspect",
    "run",
    "execute",
    "compare",
    "time",
    "library",
    "author",
    "view",
    "play",
    "live",
    "record",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="retarget",
        description="Turn recorded human skeletons into safe QTrobot motions.",
    )
    parser.add_argument("--version", action="version", version=f"retarget {retarget.__version__}")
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
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 0
    from retarget.errors import RetargetError
    from solvers.errors import SolverError

    try:
        code = int(args.func(args) or 0)
        sys.stdout.flush()  # inside the try: a reader that left (``| head``) surfaces here
        return code
    except BrokenPipeError:
        # Python's documented recipe: point stdout at devnull so the exit-time flush is quiet.
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141  # 128 + SIGPIPE, as other command-line tools report it
    except (RetargetError, SolverError) as exc:
        print(f"retarget {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"retarget {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
