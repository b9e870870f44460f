"""``fricjax identify LOG --out params.json [--plots DIR] ...``: the identification subcommand.

``register(subparsers)`` adds it to the lead's parser (``fricjax/app/cli.py``); ``run(args)``
returns
the exit code. Bad input raises :class:`fricjax.errors.FricjaxError` (one line, exit code 2 from
the main entry point); outputs are written atomically, so a failure leaves no partial file.
"""

from __future__ import annotations

import json
import math
import sys

import numpy as np

from fricjax import formats
from fricjax.app.cliargs import (
    checked,
    input_file,
    number,
    number_list,
    output_dir,
    output_file,
)
from fricjax.drivespec import drive_from_log, drive_to_json, motion_of
from fricjax.errors import DataError, SpecError, message
from fricjax.identify.coulomb_viscous import apply_coulomb_viscous
from fricjax.identify.inertia import parse_load
from fricjax.identify.log import _parse_columns, load_log
from fricjax.identify.pipeline import identify
from fricjax.identify.plots import save_plots
from fricjax.identify.report import summary_lines, warning_lines
from fricjax.io import read_csv, to_jsonable


def _inertia_arg(text: str):
    """``--inertia``: ``cv``, ``joint`` or a known inertia (a positive number)."""

    t = text.strip()
    if t in ("cv", "joint"):
        return t
    return number(gt=0, unit="kg m^2 or kg", example="cv")(t)


def register(subparsers) -> None:
    """Add the ``identify`` subcommand to an ``argparse`` subparsers object."""

    p = subparsers.add_parser(
        "identify",
        help="identify inertia, bias, friction (Stribeck, sigma0, fuzzy model) from a log",
        description="Identify J, bias, the static Stribeck map, sigma0 and the fuzzy friction "
        "model (paper eq. 9) from a joint log (CSV with header or NPZ; columns t, q, tau "
        "[, qd]). Writes a params JSON (format fricjax.params/1, see docs/identify.md).",
    )
    p.add_argument("log", type=input_file, help="the log file (.csv with a header row, or .npz)")
    p.add_argument(
        "--out", type=output_file, help="params JSON to write (default: print it to stdout)"
    )
    p.add_argument(
        "--plots", metavar="DIR", type=output_dir, help="folder for the diagnostic plots (PNG)"
    )
    p.add_argument(
        "--position-unit",
        choices=["rad", "deg", "m"],
        default="rad",
        help="unit of q (m: a prismatic drive; deg is converted to rad)",
    )
    p.add_argument(
        "--effort-unit",
        choices=["Nm", "N"],
        default="Nm",
        help="unit of tau (N m for a revolute joint, N for a prismatic one)",
    )
    p.add_argument("--columns", help="map fields to log columns, e.g. t=time,q=pos,tau=torque")
    p.add_argument(
        "--drop-bad-rows",
        action="store_true",
        help="drop rows with NaN/inf or bad timestamps (the count is reported)",
    )
    p.add_argument(
        "--no-unit-check",
        action="store_true",
        help="accept a radian column that looks like degrees",
    )
    p.add_argument(
        "--gaps",
        choices=["refuse", "longest"],
        default="refuse",
        help="a time gap (a step over 1.75 median periods) is never filled: refuse the log, or "
        "identify on its longest gap-free part (the segments are reported)",
    )
    p.add_argument(
        "--cutoff",
        type=number(gt=0, unit="Hz", example=20),
        help="low-pass cutoff in Hz (default: automatic)",
    )
    p.add_argument(
        "--resonance",
        type=number(gt=0, unit="Hz", example=40),
        help="first resonance of the joint in Hz: caps the cutoff at a quarter of it",
    )
    p.add_argument(
        "--bias",
        type=number(unit="N m or N", example=0.0),
        help="known constant bias effort (default: fitted, symmetric Coulomb level)",
    )
    p.add_argument(
        "--sigma0",
        type=number(gt=0, unit="N m/rad or N/m", example=1e4),
        help="fix sigma0 instead of fitting it",
    )
    p.add_argument(
        "--segments",
        type=checked(_segments),
        help="explicit constant-velocity segments t0:t1,t0:t1 (s)",
    )
    p.add_argument(
        "--nodes",
        type=number_list(increasing=True, min_len=2, example="-0.1,0,0.1"),
        help="fuzzy node velocities, comma separated, increasing (default: automatic)",
    )
    p.add_argument(
        "--method", choices=["lm", "lbfgs"], default="lm", help="optimizer of the dynamic fit"
    )
    p.add_argument(
        "--inertia",
        type=_inertia_arg,
        default="cv",
        help="cv (default: cross-validated robust inverse dynamics over the whole log), "
        "joint (fitted with the static map), or a known value",
    )
    p.add_argument(
        "--steady-source",
        choices=["map", "segments"],
        default="map",
        help="anchor the fuzzy steady state on the static map (default) or put a node at "
        "every hold speed, anchored on its mean friction",
    )
    p.add_argument(
        "--model",
        choices=["stribeck", "coulomb-viscous"],
        default="stribeck",
        help="static map: Stribeck (default) or plain Coulomb + viscous fitted on the steady "
        "segments (the fuzzy levels follow it)",
    )
    p.add_argument(
        "--load",
        type=checked(_load),
        default="auto",
        help="position-dependent load identified with J, bias and friction: auto (default: "
        "none, gravity or a Fourier series in q of order 2..3, by held-out torque error; "
        "revolute joints), none, gravity (m g l sin(q + q0)) or fourier:N (harmonics 1..N "
        "of one revolution)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def _load(text):
    """``--load``: auto, none, gravity or fourier:N (checked by ``parse_load``)."""

    try:
        parse_load(text)
    except ValueError as e:
        raise SpecError(str(e).replace("load:", "--load:", 1)) from None
    return text


def _segments(text):
    """``[(t0, t1), ...]`` [s] from ``"t0:t1,t0:t1"`` (each finite, ``t0 < t1``)."""

    out = []
    for part in text.split(","):
        try:
            a, b = (float(x) for x in part.split(":"))
        except ValueError:
            a = b = math.nan
        if not (math.isfinite(a) and math.isfinite(b) and a < b):
            raise SpecError(
                message(
                    "--segments",
                    "t0:t1 pairs in s with t0 < t1",
                    part,
                    "pass e.g. 1.0:3.0,4.5:6.5",
                )
            )
        out.append((a, b))
    return out


def run(args) -> int:
    """Run the identification described by parsed ``args``; returns 0."""

    segments = args.segments
    log = load_log(
        args.log,
        position_unit=args.position_unit,
        effort_unit=args.effort_unit,
        columns=args.columns,
        drop_bad_rows=args.drop_bad_rows,
        check_units=not args.no_unit_check,
        gaps=args.gaps,
    )
    for note in log.info["notes"]:
        print(f"fricjax identify: {note}", file=sys.stderr)
    if segments is not None:
        for a, b in segments:
            if a < log.t[0] or b > log.t[-1]:
                raise SpecError(
                    message(
                        "--segments",
                        f"pairs inside the log's time range {log.t[0]:g}..{log.t[-1]:g} s",
                        f"{a:g}:{b:g}",
                        "pass segments within the log",
                    )
                )
    nodes = args.nodes
    res = identify(
        log,
        cutoff=args.cutoff,
        resonance=args.resonance,
        bias=args.bias,
        segments=segments,
        nodes=nodes,
        sigma0=args.sigma0,
        method=args.method,
        inertia=args.inertia,
        steady_source=args.steady_source,
        load=args.load,
        progress=not args.no_progress,
    )
    if args.model == "coulomb-viscous":
        apply_coulomb_viscous(res.params)
    _add_drive_and_reference(
        res.params,
        log,
        args.log,
        args.position_unit == "deg",
        columns=args.columns,
        resonance=args.resonance,
    )
    if args.plots:
        save_plots(res, args.plots)
    if args.out:
        formats.write("params", args.out, res.params)
    else:
        print(json.dumps(to_jsonable(res.params), indent=2))

    for line in summary_lines(res.params):
        print(f"fricjax identify: {line}", file=sys.stderr)
    for line in res.params["drive"].get("assumed", []):
        print(f"fricjax identify: drive: {line}", file=sys.stderr)
    for line in [*res.params.get("warnings", []), *warning_lines(res.params)]:
        print(f"fricjax identify: warning: {line}", file=sys.stderr)
    return 0


def _add_drive_and_reference(
    params: dict, log, path, deg: bool = False, columns=None, resonance=None
) -> None:
    """Put what the log shows of its drive (``"drive"``, :func:`fricjax.drivespec.drive_from_log`,
    with the compliance identify found or the ``resonance`` given) and its ``q_ref`` column, if
    any (``"reference"``: ``{"dt", "q"}`` on the log's grid), into ``params``."""

    comp = (params.get("inertia_fit") or {}).get("compliance")
    spec, notes = drive_from_log(
        log.t, log.q, log.tau, log.kind, compliance=comp, resonance=resonance
    )
    params["drive"] = drive_to_json(spec, notes)

    params["motion"] = motion_of(log.q, log.dt)

    tcol = log.info.get("columns", {}).get("t", "t")
    rcol = _parse_columns(columns).get("q_ref", "q_ref")
    try:  # the log's own reader (fricjax.io.read_csv), for the column the log reader skips
        cols = read_csv(path, usecols=[tcol, rcol]) if str(path).lower().endswith(".csv") else {}
    except DataError:  # the log was read already; no q_ref then
        cols = {}
    t, qr = cols.get(tcol), cols.get(rcol)
    if isinstance(t, np.ndarray) and isinstance(qr, np.ndarray):
        inside = np.isfinite(t) & (t >= log.t[0]) & (t <= log.t[-1])
        empty = inside & ~np.isfinite(qr)
        ok = inside & np.isfinite(qr)
        if empty.any():  # never filled: a gap in the reference is not a reference
            first = int(np.argmax(empty)) + 1
            params.setdefault("warnings", []).append(
                f"column {rcol!r} has {int(empty.sum())} empty or non-finite cells (first at "
                f"row {first}); not stored as the reference (tune and sweep use the paper "
                "reference scaled to the log); fill them or pass --reference REF.csv"
            )
        elif ok.sum() > 10:
            scale = np.pi / 180 if deg else 1.0
            q = np.interp(log.t, t[ok], qr[ok] * scale)
            params["reference"] = {"dt": float(spec.dt), "q": q.tolist(), "source": "q_ref"}
