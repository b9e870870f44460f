"""The ``fricjax`` command line: ``demo``, ``identify``, ``synthesize``, ``tune``, ``sweep``.

Every subcommand module provides ``register(subparsers)``; errors that a user can cause are
:class:`fricjax.errors.FricjaxError` and end in one line on stderr and exit code 2, never a
traceback. Outputs are written atomically (``fricjax.io``).
"""

from __future__ import annotations

import argparse
import importlib
import sys

from fricjax.errors import FricjaxError

#: Modules that register a subcommand, in the order ``--help`` lists them.
SUBCOMMANDS = (
    "fricjax.demo",
    "fricjax.identify.cli",
    "fricjax.identify.experiment",
    "fricjax.synthesize",
    "fricjax.tune.cli",
    "fricjax.sweep_cli",
)


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser (also used to generate and test docs/cli.md)."""
    parser = argparse.ArgumentParser(
        prog="fricjax",
        description="Friction identification and fuzzy friction compensation for robot joints.",
    )
    parser.add_argument("--version", action="version", version=_version())
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in SUBCOMMANDS:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as err:  # a subcommand whose module is not there yet
            if err.name and name.startswith(err.name):
                continue
            raise
        module.register(sub)
    return parser


def _version() -> str:
    from fricjax import __version__

    return f"fricjax {__version__}"


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the exit code (0 ok, 2 bad input)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except FricjaxError as err:
        print(f"fricjax {args.command}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"fricjax {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
