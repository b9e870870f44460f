"""``fricjax replay``: a controller over stdin/stdout, through :class:`fricjax.runner.Runner`.

Rows ``t,dt,q,qd,q_ref,qd_ref,qdd_ref`` in (CSV, one per period, no header), one commanded effort
per line out (``repr``: exact round trip), the format of the exported C ``replay``
(:mod:`fricjax.export_c`). ``--backend c`` runs the exported C step: on real streams (a pipe,
a file) the compiled ``replay`` program reads the rows itself (:func:`_replay_in_c`, about
1.2 to 1.9 us a row on this machine), otherwise through ``ctypes``
(:class:`fricjax.export_c.CRunner`); ``jax`` (the default) the jitted JAX step. All compute the
same efforts to rounding (tests/test_export_c.py).
"""

from __future__ import annotations

import argparse
import math
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from fricjax.design.sampled_certificate import add_certificate_flag
from fricjax.errors import DataError, message, plain
from fricjax.export_c import build_replay
from fricjax.runner import NAMES, ROW, Runner, load_gains


def register(subparsers) -> None:
    """Add the ``replay`` subcommand."""
    p = subparsers.add_parser(
        "replay",
        help="run a controller over stdin/stdout: rows t,dt,q,qd,q_ref,qd_ref,qdd_ref in, "
        "one commanded effort per line out",
        description="Run a controller over stdin/stdout: rows t,dt,q,qd,q_ref,qd_ref,qdd_ref "
        "in (CSV, one per period, no header), one commanded effort per line out. A bad row "
        "(not 7 numbers, NaN/inf, dt <= 0, or values too large for the controller's "
        "arithmetic) is a fault: replay stops with exit 2 naming the line, or, with "
        "--on-bad-row hold, writes the last effort again (0 before the first), leaves the "
        "state as it was and warns on stderr; it never writes NaN or inf.",
    )
    common_args(p)
    p.add_argument(
        "--backend",
        choices=("jax", "c"),
        default="jax",
        help="jax: the jitted JAX step (default); c: the exported C step, compiled with the "
        "system C compiler (cc) and run on the rows directly (about 2 us a row)",
    )
    p.add_argument(
        "--on-bad-row",
        choices=ON_BAD_ROW,
        default="stop",
        help="stop: exit 2 naming the line (default); hold: repeat the last effort, keep the "
        "state, warn on stderr and go on",
    )
    p.set_defaults(func=run_replay)


def _period(text: str) -> float:
    """``argparse`` type of ``--dt``: a control period in (0, 1] s."""

    try:
        x = float(text)
    except ValueError:
        x = text
    if not (isinstance(x, float) and math.isfinite(x) and 0 < x <= 1.0):
        raise argparse.ArgumentTypeError(
            f"expected a number > 0 and <= 1 [s], got {plain(x)}; pass e.g. 1e-3"
        )
    return x


def common_args(p) -> None:
    """The arguments ``replay`` and ``export-c`` share: the file, the controller, the DOB's delay
    and order, the reading and ``--dt``."""
    p.add_argument(
        "file",
        metavar="CONTROLLER_OR_TUNED.json",
        help="a tuned, controller, tuned-gains or params file (or a gains block)",
    )
    p.add_argument(
        "--controller",
        choices=NAMES,
        default=None,
        help="which controller of the file (default: the file's own; proposed for presets)",
    )
    p.add_argument(
        "--delay",
        type=float,
        choices=(0.0, 1.0),
        default=None,
        help="the loop's computation delay [samples] for the observer of a DOB or fuzzy_ff "
        "(default: the file's; 1 for params presets)",
    )
    p.add_argument(
        "--dob-order", type=int, default=2, help="Q-filter order of a DOB or fuzzy_ff (default 2)"
    )
    p.add_argument(
        "--reading",
        default="consistent",
        help="sign reading of the proposed controller (docs/controllers.md; default consistent)",
    )
    p.add_argument(
        "--dt",
        type=_period,
        default=1e-3,
        help="control period [s] the DOB cut-off is checked against (default 1e-3)",
    )

    add_certificate_flag(p)


#: What ``fricjax replay`` does with a bad row (``--on-bad-row``).
ON_BAD_ROW = ("stop", "hold")
#: What a row must be (the messages say it).
ROW_TEXT = "7 finite numbers t,dt,q,qd,q_ref,qd_ref,qdd_ref with dt > 0"


def parse_row(line: str, row: np.ndarray) -> str | None:
    """Fill ``row`` (float64 ``(7,)``, order :data:`ROW`) from one CSV line; returns None, or
    why the line is not a usable row (not 7 numbers, a NaN/inf, ``dt <= 0``)."""
    parts = line.split(",")
    if len(parts) != 7:
        return f"{len(parts)} fields"
    try:
        row[:] = [float(p) for p in parts]
    except ValueError:
        return "a field that is not a number"
    if not np.all(np.isfinite(row)):
        bad = ROW[int(np.argmin(np.isfinite(row)))]
        return f"{bad} is {float(row[ROW.index(bad)])!r}"
    if not row[1] > 0:
        return f"dt is {float(row[1])!r} (a period is > 0 s)"
    return None


def run_replay(args) -> int:
    """``fricjax replay``: one line out per row in, flushed at once (usable in a pipe). A bad
    row (:func:`parse_row`, or a non-finite effort) stops with exit 2 or, with ``--on-bad-row
    hold``, repeats the last effort with the state kept (a warning per row on stderr)."""
    g = load_gains(args.file, args.controller, delay=args.delay, dt=args.dt)
    hold = getattr(args, "on_bad_row", "stop") == "hold"
    if args.backend == "c" and _is_file(sys.stdin) and _is_file(sys.stdout):
        return _replay_in_c(g, args, hold)
    r = Runner(g, dt=args.dt, dob_order=args.dob_order, reading=args.reading,
               backend=args.backend)  # fmt: skip
    out = sys.stdout
    row = np.zeros(7)
    last = 0.0
    for n, line in enumerate(sys.stdin, start=1):
        line = line.strip()
        if not line:
            continue
        why = parse_row(line, row)
        tau = None
        if why is None:
            tau = r.step_row_checked(row)
            if tau is None:
                why = "the controller's effort or state would not be finite: values too large"
        if tau is None:
            text = message(
                f"stdin line {n}",
                ROW_TEXT,
                line[:60],
                f"write one row per period in the joint's units, no header ({why})",
            )
            if not hold:
                raise DataError(text)
            print(
                f"fricjax replay: warning: {text}; held the last effort {last!r}", file=sys.stderr
            )
            tau = last
        last = tau
        out.write(repr(tau) + "\n")
        out.flush()
    return 0


def _is_file(stream) -> bool:
    """Whether ``stream`` has an OS file descriptor (a pipe, a file, a terminal)."""
    try:
        stream.fileno()
    except (AttributeError, OSError, ValueError):
        return False
    return True


def _replay_in_c(gains, args, hold: bool) -> int:
    """``--backend c`` on real streams: the exported ``replay`` program
    (:func:`fricjax.export_c.build_replay`, compiled once per run) reads the rows itself, so a
    row costs the C step and C's parsing, not Python's; its exit code is replay's (2 at a bad
    row, which it names on stderr in one line)."""
    with tempfile.TemporaryDirectory(prefix="fricjax_replay_") as tmp:
        exe = build_replay(gains, Path(tmp) / "replay", dob_order=args.dob_order,
                           reading=args.reading)  # fmt: skip
        sys.stdout.flush()
        mode = "hold" if hold else "stop"
        return subprocess.run([str(exe), "--on-bad-row", mode], stdin=sys.stdin,
                              stdout=sys.stdout).returncode  # fmt: skip
