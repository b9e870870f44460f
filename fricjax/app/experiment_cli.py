"""``fricjax experiment``: write the identification reference a user plays on a joint
(:func:`fricjax.identify.experiment.identification_experiment`, docs/identify.md)."""

from __future__ import annotations

import numpy as np

from fricjax.errors import require_positive
from fricjax.identify.experiment import identification_experiment, write_reference
from fricjax.io import check_output_file


def register(subparsers) -> None:
    """Add the ``experiment`` subcommand."""
    p = subparsers.add_parser(
        "experiment",
        help="write the identification reference to play on a joint (columns to fill: q, tau)",
        description="Write the excitation fricjax identify handles best: velocity pulses "
        "(inertia), the paper's trajectory, constant-velocity holds both ways (Stribeck "
        "data), small reversals (sigma0). Columns t, q_ref, qd_ref, qdd_ref, and q, tau "
        "empty: play q_ref on the joint, log the measured position into q and the commanded "
        "effort into tau, then run fricjax identify on the file (docs/identify.md).",
    )
    p.add_argument("--out", required=True, help="reference file to write (.csv or .npz)")
    p.add_argument("--v-min", type=float, default=0.002, help="slowest hold speed (rad/s)")
    p.add_argument("--v-max", type=float, default=0.5, help="fastest hold and pulse speed (rad/s)")
    p.add_argument("--speeds", type=int, default=9, help="number of hold speeds (log-spaced)")
    p.add_argument("--hold", type=float, default=2.0, help="hold duration (s)")
    p.add_argument(
        "--travel", type=float, default=2.0, help="largest excursion from the start (rad)"
    )
    p.add_argument(
        "--accel-time", type=float, default=0.1, help="ramp time of the inertia pulses (s)"
    )
    p.add_argument(
        "--reversal-amplitude", type=float, default=2e-4, help="small reversals' amplitude (rad)"
    )
    p.add_argument("--rate", type=float, default=1000.0, help="sampling rate (Hz)")
    p.add_argument("--no-paper", action="store_true", help="leave out the paper's trajectory")
    p.set_defaults(func=run)


def run(args) -> int:
    """Write the reference; one summary line on stdout; returns 0."""
    check_output_file(args.out)
    require_positive("rate", args.rate, "pass the sampling rate in Hz, e.g. 1000")
    exp = identification_experiment(
        v_min=args.v_min,
        v_max=args.v_max,
        speeds=args.speeds,
        hold=args.hold,
        travel=args.travel,
        accel_time=args.accel_time,
        reversal_amplitude=args.reversal_amplitude,
        paper=not args.no_paper,
        dt=1.0 / args.rate,
    )
    write_reference(args.out, exp)
    print(
        f"fricjax experiment: {args.out}: {len(exp.t)} samples, {exp.t[-1]:.1f} s, travel "
        f"{np.min(exp.q):.3g}..{np.max(exp.q):.3g} rad, holds at {len(exp.speeds)} speeds "
        f"{exp.speeds[0]:.3g}..{exp.speeds[-1]:.3g} rad/s both ways"
    )
    return 0
