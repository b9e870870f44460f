"""``fricjax tune [PARAMS.json] --out tuned.json``: gradient tuning of the proposed controller.

Every accepted iterate is LMI-certified (:mod:`fricjax.tune.tuner`, docs/tune.md). The state is
checkpointed after every iteration (``--checkpoint``, default ``OUT.ckpt.json``); ``--resume``
continues an interrupted run to the same result and refuses a checkpoint of another problem.
"""

from __future__ import annotations

import math
import sys


def register(subparsers) -> None:
    """Add the ``fricjax tune`` subcommand to the CLI's ``subparsers``."""
    p = subparsers.add_parser(
        "tune", help="gradient-tune the observer gains l_i (every step LMI-certified)"
    )
    p.add_argument(
        "params",
        nargs="*",
        help="PARAMS.json files from `fricjax identify`, one per joint, tuned together in one "
        "vmapped run, each its own gains (default: the built-in joint); the identified "
        "mechanics and friction run with the built-in joint's drive and sensor",
    )
    p.add_argument(
        "--out",
        default="tuned.json",
        help="output file (default tuned.json); with several PARAMS one file per joint, "
        "OUT's stem + '-' + the PARAMS file's stem",
    )
    p.add_argument(
        "--plants", type=int, default=1, help="plants per joint: nominal + N-1 at +-20%%"
    )
    p.add_argument("--seeds", type=int, default=1, help="torque-noise seeds per plant")
    p.add_argument("--starts", type=int, default=1, help="starts (Table II + N-1 perturbed)")
    p.add_argument("--steps", type=int, default=40, help="iterations (default 40)")
    p.add_argument("--radius", type=float, default=0.5, help="initial trust radius (default 0.5)")
    p.add_argument(
        "--candidates", type=int, default=8, help="steps measured per iteration (default 8)"
    )
    p.add_argument(
        "--robust", choices=("mean", "cvar"), default="mean", help="batch cost over the plants"
    )
    p.add_argument("--gamma", type=float, default=100.0, help="LMI level [rad/(N m)]")
    p.add_argument(
        "--dsigma0", type=float, default=0.0, help="LMI box half-width of sigma0 [N m/rad]"
    )
    p.add_argument(
        "--dd0", type=float, default=None, help="LMI box half-width of d0 (default 0.5 d0)"
    )
    p.add_argument(
        "--friction",
        choices=("estimate", "exogenous"),
        default="estimate",
        help="loop model of the certificate (docs/lmi_model.md)",
    )
    p.add_argument("--duration", type=float, default=10.0, help="trajectory length [s]")
    p.add_argument("--checkpoint", default=None, help="checkpoint file (default OUT.ckpt.json)")
    p.add_argument("--resume", action="store_true", help="continue from the checkpoint")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def _joint(path):
    from fricjax.identify.params import load_params, params_to_joint

    from fricjax.plant import paper_joint

    drive = paper_joint()
    return params_to_joint(
        load_params(path),
        torque_limit=drive.torque_limit,
        torque_noise=drive.torque_noise,
        delay=drive.delay,
        current_lag=drive.current_lag,
        sensor=drive.sensor,
    )


def _out_paths(out, params):
    from pathlib import Path

    if len(params) <= 1:
        return [out]
    o = Path(out)
    names = [Path(p).stem for p in params]
    if len(set(names)) < len(names):
        names = [f"{i}-{n}" for i, n in enumerate(names)]
    return [str(o.with_name(f"{o.stem}-{n}{o.suffix or '.json'}")) for n in names]


def run(args) -> int:
    """Run ``fricjax tune``: build, tune (or resume), write ``tuned.json`` (one per joint);
    the exit code."""
    from fricjax.tune.tuner import (
        Certificate,
        TuneSettings,
        build_problem,
        run_batch,
        tuned_to_json,
    )
    from tqdm import tqdm

    from fricjax.io import write_json_atomic
    from fricjax.plant import paper_joint
    from fricjax.reference import paper_reference

    joints = [_joint(p) for p in args.params] if args.params else [paper_joint()]
    cert = Certificate(
        args.friction,
        float(args.dsigma0),
        float(args.dd0) if args.dd0 is not None else math.nan,
        float(args.gamma),
    )
    prob = build_problem(
        joints,
        reference=paper_reference(duration=args.duration),
        plants=args.plants,
        seeds=args.seeds,
        starts=args.starts,
        robust=args.robust,
        certificate=cert,
        settings=TuneSettings(steps=args.steps, radius=args.radius, candidates=args.candidates),
    )
    ck = args.checkpoint or f"{args.out}.ckpt.json"
    bar = tqdm(total=args.steps, desc="fricjax tune", file=sys.stderr, disable=args.no_progress)
    results = run_batch(prob, checkpoint=ck, resume=args.resume, progress=bar)
    bar.close()
    for res, out in zip(results, _out_paths(args.out, args.params)):
        write_json_atomic(out, tuned_to_json(res, prob))
        ok = all(h["feasible"] and h["verified"] for h in res.history)
        print(
            f"RMS {res.rms_initial:.4g} -> {res.rms_final:.4g} rad "
            f"({100 * (1 - res.rms_final / res.rms_initial):.1f}% lower), "
            f"{len(res.history)} accepted iterates, {'all' if ok else 'NOT all'} certified "
            f"(LMI gamma {args.gamma:g}); {res.n_sims} runs + {res.n_model_runs} with "
            f"tangents, {res.n_lmi} certificate checks, {res.seconds:.0f} s; {res.stopped} "
            f"-> {out}"
        )
    return 0
