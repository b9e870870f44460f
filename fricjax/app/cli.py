"""The ``fricjax`` command line: ``demo``, ``identify``, ``synthesize``, ``tune``, ``sweep``.

One mechanism for every subcommand (present and future): a module listed in
:data:`SUBCOMMANDS` provides ``register(subparsers)`` (adding its parser, with
``set_defaults(func=run)``) and ``run(args) -> int``; :func:`main` parses and dispatches, and is
the only place that turns failures into exit codes and messages:

* **Before any work**: flag values are checked while parsing, by the ``type=`` callables of
  :mod:`fricjax.app.cliargs` (numbers finite, in range, not absurd; input files readable; ``--out``
  writable). A usage error is one line on stderr, exit code 2.
* **Exit codes** (:data:`EXIT_CODES`, documented in docs/cli.md): 0 success; 2 bad input (a
  :class:`fricjax.errors.FricjaxError`, an ``OSError`` on a user's path, a usage error); 3 a
  valid request with no answer (:class:`fricjax.errors.NoAnswerError`: no verified
  certificate, an infeasible LMI, a target the search could not reach); 130 interrupted
  (Ctrl-C; within :data:`INTERRUPT_GRACE` s even inside a compiled computation); 1 anything else,
  which is a bug in fricjax.
* **Messages**: every failure is one line ``fricjax COMMAND: error: ...`` naming the field, the
  value and the fix; ``--debug`` (before or after the subcommand) adds the traceback.
* Outputs are written atomically (:mod:`fricjax.io`): a failing command leaves no partial file.
"""

from __future__ import annotations

import argparse
import errno
import importlib
import os
import re
import signal
import sys
import threading
import time
import traceback

from fricjax import __version__
from fricjax.design.sampled_certificate import unchecked
from fricjax.errors import FricjaxError

#: Modules that register a subcommand, in the order ``--help`` lists them.
SUBCOMMANDS = (
    "fricjax.app.demo",
    "fricjax.app.identify_cli",
    "fricjax.app.experiment_cli",
    "fricjax.app.synthesize_cli",
    "fricjax.app.tune_cli",
    "fricjax.app.sweep_cli",
    "fricjax.app.design_cli",
    "fricjax.app.replay_cli",
    "fricjax.app.export_c_cli",
    "fricjax.app.reproduce",
)

EXIT_OK = 0
EXIT_BUG = 1
EXIT_BAD_INPUT = 2
EXIT_NO_ANSWER = 3
EXIT_INTERRUPTED = 130

#: Exit codes of every subcommand (docs/cli.md is generated from this table).
EXIT_CODES = (
    (str(EXIT_OK), "success"),
    (
        str(EXIT_BAD_INPUT),
        "bad input: a usage error, an impossible flag value, an unreadable input or unwritable "
        "`--out` (all checked before any work), or a file whose content cannot be used; one "
        "line on stderr naming the field, the value and the fix; no partial output file",
    ),
    (
        str(EXIT_NO_ANSWER),
        "a valid request with no answer: no verified certificate, an infeasible LMI, a target "
        "the search could not reach (one line on stderr; what was computed may be written)",
    ),
    (str(EXIT_INTERRUPTED), "interrupted (Ctrl-C)"),
    (
        str(EXIT_BUG),
        "anything else: a bug in fricjax (one line on stderr; rerun with `--debug` for the "
        "traceback and report it)",
    ),
)

#: Seconds a Ctrl-C may wait for Python to regain control before the process exits anyway.
INTERRUPT_GRACE = 2.0


class _Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose usage errors are one line (exit code 2)."""

    def error(self, message):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}; see `{self.prog} --help`\n")


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser (also used to generate and test docs/cli.md)."""
    parser = _Parser(
        prog="fricjax",
        description="Friction identification and fuzzy friction compensation for robot joints.",
    )
    parser.add_argument("--version", action="version", version=_version())
    parser.add_argument("--debug", action="store_true", help="show the traceback of a failure")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in SUBCOMMANDS:
        module = importlib.import_module(name)
        module.register(sub)
    for p in sub.choices.values():  # `fricjax CMD ... --debug` works as well
        if "--debug" not in p._option_string_actions:
            p.add_argument(
                "--debug",
                action="store_true",
                default=argparse.SUPPRESS,
                help="show the traceback of a failure",
            )
    return parser


def _version() -> str:

    return f"fricjax {__version__}"


_OS_FIX = {
    errno.ENOENT: "check the path",
    errno.EISDIR: "pass a file, not a folder",
    errno.ENOTDIR: "a part of the path is a file, not a folder; check the path",
    errno.EACCES: "check the permissions, or pass a path you can read/write",
    errno.EPERM: "check the permissions, or pass a path you can read/write",
    errno.EROFS: "pass a path on a writable file system",
    errno.ENOSPC: "free disk space or pass a path on another disk",
    errno.EEXIST: "remove it or pass another path",
}


def describe(err: BaseException) -> tuple[int, str]:
    """``(exit code, one-line message)`` for an exception that ended a command."""
    if isinstance(err, FricjaxError):
        text = str(err)
        return int(getattr(err, "exit_code", EXIT_BAD_INPUT)), " ".join(text.split())
    if isinstance(err, OSError):
        where = err.filename if err.filename is not None else "a file"
        fix = _OS_FIX.get(err.errno, "check the path and the disk")
        reason = err.strerror or type(err).__name__
        return EXIT_BAD_INPUT, f"{where}: {reason}; {fix}"
    if isinstance(err, MemoryError):
        return EXIT_BAD_INPUT, (
            "out of memory; use smaller settings (fewer samples, a shorter log or trajectory)"
        )
    text = " ".join(str(err).split())[:300]
    return EXIT_BUG, (
        f"internal error ({type(err).__name__}: {text}); this is a bug in fricjax: rerun with "
        "--debug and report the traceback"
    )


#: Set by the interrupt watcher when Ctrl-C arrives: a library that catches SIGINT itself (a
#: conic solver returning "interrupted") must not turn it into another exit code.
_INTERRUPTED = __import__("threading").Event()


def _watch_interrupts():
    """Exit with code 130 within :data:`INTERRUPT_GRACE` s of Ctrl-C, even while a compiled
    computation keeps Python from raising ``KeyboardInterrupt`` (the C-level signal handler
    writes to a wake-up pipe that a thread watches). Only for the console script."""

    global _WATCHING
    try:
        r, w = os.pipe()
        os.set_blocking(w, False)
        signal.set_wakeup_fd(w, warn_on_full_buffer=False)
    except (ValueError, OSError):  # not the main thread, or no pipes
        return
    _WATCHING = True

    def watch():
        count = 0
        while True:
            try:
                data = os.read(r, 64)
            except OSError:
                return
            if signal.SIGINT not in data:
                continue
            count += 1
            _INTERRUPTED.set()
            deadline = time.monotonic() + (0.0 if count > 1 else INTERRUPT_GRACE)
            while time.monotonic() < deadline:
                time.sleep(0.05)
            sys.stderr.write("fricjax: interrupted\n")
            sys.stderr.flush()
            os._exit(EXIT_INTERRUPTED)

    threading.Thread(target=watch, name="fricjax-interrupt", daemon=True).start()


def _interrupted() -> bool:
    """Whether Ctrl-C arrived (the watcher thread gets a few ms to see the wake-up byte)."""
    return _INTERRUPTED.wait(0.05) if _WATCHING else False


_WATCHING = False


def _join_negative_lists(argv: list[str]) -> list[str]:
    """``--nodes -0.12,0,0.12`` -> ``--nodes=-0.12,0,0.12``: argparse reads a value starting
    with ``-`` that is not a plain number as an option; a comma-separated list of numbers
    after a ``--flag`` is its value."""

    pat = re.compile(r"^-[0-9.][0-9.eE+-]*(,[-+0-9.eE]*)+$")
    out: list[str] = []
    i = 0
    while i < len(argv):
        a = argv[i]
        if a.startswith("--") and "=" not in a and i + 1 < len(argv) and pat.match(argv[i + 1]):
            out.append(f"{a}={argv[i + 1]}")
            i += 2
            continue
        out.append(a)
        i += 1
    return out


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the exit code (:data:`EXIT_CODES`).

    Interrupted as the console script (``argv`` None), it flushes its output and ends the
    process at once with :data:`EXIT_INTERRUPTED` (``os._exit``): a normal interpreter exit
    would tear the JAX/XLA runtime down while its threads may still run a computation the
    interrupt left behind, which can crash (a segmentation fault instead of 130)."""
    console = argv is None
    if console:
        argv = sys.argv[1:]
        try:  # the start-up handler (fricjax._xla) gives way to KeyboardInterrupt
            signal.signal(signal.SIGINT, signal.default_int_handler)
        except ValueError:  # not the main thread
            pass
        _watch_interrupts()
    code = _main(argv)
    if console and code == EXIT_INTERRUPTED:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(EXIT_INTERRUPTED)
    return code


def _main(argv: list[str]) -> int:
    argv = _join_negative_lists(list(argv))
    debug = "--debug" in argv
    command = next((a for a in argv if not a.startswith("-")), None)
    prog = f"fricjax {command}" if command else "fricjax"
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        if not getattr(args, "func", None):
            parser.print_help(sys.stderr)
            return EXIT_BAD_INPUT
        prog = f"fricjax {args.command}"
        if getattr(args, "no_certificate_check", False):
            print(
                f"{prog}: --no-certificate-check: the controller file's certificate is NOT "
                "checked; it runs uncertified",
                file=sys.stderr,
            )
            with unchecked():
                code = int(args.func(args) or 0)
        else:
            code = int(args.func(args) or 0)
        if _interrupted():
            print(f"{prog}: interrupted", file=sys.stderr)
            return EXIT_INTERRUPTED
        return code
    except SystemExit as err:  # argparse: --help, --version (0) or a usage error (2)
        return err.code if isinstance(err.code, int) else EXIT_BAD_INPUT
    except KeyboardInterrupt:
        if debug:
            traceback.print_exc()
        print(f"{prog}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BaseException as err:  # noqa: BLE001 - the one place that ends every command
        if _interrupted():
            print(f"{prog}: interrupted", file=sys.stderr)
            return EXIT_INTERRUPTED
        code, text = describe(err)
        if debug:
            traceback.print_exc()
        print(f"{prog}: error: {text}", file=sys.stderr)
        return code


if __name__ == "__main__":
    sys.exit(main())
