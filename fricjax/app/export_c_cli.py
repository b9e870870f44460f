"""``fricjax export-c``: the controller's step as dependency-free C99 (:mod:`fricjax.export_c`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from fricjax.app.replay_cli import common_args
from fricjax.errors import FricjaxError
from fricjax.export_c import export_c
from fricjax.io import check_output_dir
from fricjax.runner import load_gains


def _out_dir(text: str) -> str:
    """``argparse`` type of ``--out``: a folder that is or can be made writable
    (:func:`fricjax.io.check_output_dir`), checked while parsing."""

    try:
        check_output_dir(text, "--out")
    except FricjaxError as err:
        raise argparse.ArgumentTypeError(str(err).split(": ", 1)[-1]) from None
    return text


def register(subparsers) -> None:
    """Add the ``export-c`` subcommand."""
    p = subparsers.add_parser(
        "export-c",
        help="write the controller's step as dependency-free C99 (fricjax_controller.h/.c) and "
        "a replay.c reading rows t,dt,q,qd,q_ref,qd_ref,qdd_ref from stdin",
    )
    common_args(p)
    p.add_argument(
        "--out", type=_out_dir, default="fricjax_c", help="output directory (default fricjax_c)"
    )
    p.set_defaults(func=run)


def run(args) -> int:
    """``fricjax export-c``: write the files, print what was written."""
    g = load_gains(args.file, args.controller, delay=args.delay, dt=args.dt)
    paths = export_c(
        g, args.out, dob_order=args.dob_order, reading=args.reading, source=Path(args.file).name
    )
    print(f"{type(g).__name__} -> " + ", ".join(str(p) for p in paths))
    return 0
