"""The ``retarget`` command. Each sub-command lives in ``cmd_<name>.py``.

A command module defines ``register(subparsers)``, which adds its parser and sets
``func`` to a callable ``(args) -> int``. Command modules import only the
standard library at top level, so ``retarget --help`` stays fast; the work is
imported inside ``func``.
"""
