"""The ``--drive DRIVE.json`` and ``--reference REF.csv`` flags shared by ``synthesize``, ``tune``,
``sweep`` and ``demo``, and how a command picks its drive and reference (application layer).

Drive, in order: ``--drive``; the ``"drive"`` block a params file got from ``fricjax identify``;
the built-in joint's drive (today's behaviour). Reference: ``--reference``; the log's ``q_ref``
stored by ``identify``; the paper reference scaled to the speeds and travel the log covers
(``"motion"`` block); the paper reference.
"""

from __future__ import annotations

import math
import re

from fricjax.app.cliargs import input_file
from fricjax.drivespec import (
    DriveSpec,
    drive_from_json,
    load_drive,
    read_reference_csv,
    reference_from_params,
    scaled_paper_reference,
)
from fricjax.plant import paper_joint


def add_drive_args(p, *, reference: bool = True) -> None:
    """Add ``--drive`` (and ``--reference``) to the parser ``p``."""

    p.add_argument(
        "--drive",
        metavar="DRIVE.json",
        type=input_file,
        help="the drive (effort limit, control rate, delay, encoder, filter, noise, lag, kind; "
        "docs/formats.md); default: the params file's drive, else the built-in joint's",
    )
    if reference:
        p.add_argument(
            "--reference",
            metavar="REF.csv",
            type=input_file,
            help="reference trajectory, CSV columns t, q_ref[, qd_ref, qdd_ref] [rad or m]; "
            "default: the log's q_ref stored by identify, else the paper reference",
        )


def builtin_spec():
    """The :class:`fricjax.drivespec.DriveSpec` of :func:`fricjax.plant.paper_joint`."""

    j = paper_joint()
    s = j.sensor
    step = 0.0 if math.isinf(s.counts_per_rev) else 2 * math.pi / s.counts_per_rev
    return DriveSpec(
        "revolute",
        float(j.torque_limit),
        1e-3,
        float(j.delay),
        step,
        float(s.velocity_cutoff),
        float(j.torque_noise),
        float(j.current_lag),
        j.transmission is not None,
    )


def resolve_drive(args, params: dict | None):
    """``(DriveSpec, source)`` for a command's parsed ``args`` and params dict (or None)."""

    path = getattr(args, "drive", None)
    if path:
        return load_drive(path), path
    if isinstance(params, dict) and isinstance(params.get("drive"), dict):
        return drive_from_json(params["drive"], "PARAMS.drive"), "the params file"
    spec = builtin_spec()
    if isinstance(params, dict) and params.get("kind") == "prismatic":
        spec = spec._replace(kind="prismatic")
    return spec, "the built-in joint"


def resolve_reference(args, params: dict | None, dt: float, duration=None):
    """``(Reference, source)``: ``--reference``, the params file's reference, or None (the
    caller's paper reference)."""

    path = getattr(args, "reference", None)
    if path:
        return read_reference_csv(path, dt, duration=duration), path
    if isinstance(params, dict):
        r = reference_from_params(params, dt, duration=duration)
        if r is not None:
            return r, "the log's q_ref"
        if isinstance(params.get("motion"), dict):
            r = scaled_paper_reference(params["motion"], dt, duration=duration)
            if r is not None:
                return r, "the paper reference scaled to the log's travel and speed"
    return None, "the paper reference"


def kind_of(params: dict | None, spec=None) -> str:
    """The joint kind: the drive's, else the params file's, else revolute."""
    if spec is not None:
        return spec.kind
    if isinstance(params, dict) and params.get("kind") in ("revolute", "prismatic"):
        return params["kind"]
    return "revolute"


def short_reason(info: str, n_vertices: int | None = None) -> str:
    """A certificate's failure reason with vertex lists shortened to counts
    (``"... at vertices [0, 1, ..., 107]"`` -> ``"... at 108 vertices"``)."""

    def count(m):
        k = len([x for x in m.group(1).split(",") if x.strip()])
        of = f" of {n_vertices}" if n_vertices else ""
        return f"at {k}{of} vertices"

    text = re.sub(r"at vertices \[([0-9, ]*)\]", count, str(info))
    text = re.sub(
        r"Solver 'CLARABEL' failed\. Try another solver, or solve with verbose=True "
        r"for more information\.",
        "failed",
        text,
    )
    return " ".join(text.split())
