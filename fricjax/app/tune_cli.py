"""``fricjax tune [PARAMS.json] --out tuned.json``: gradient tuning of the proposed controller.

Every accepted iterate is LMI-certified (:mod:`fricjax.tune.tuner`, docs/tune.md). The state is
checkpointed after every iteration (``--checkpoint``, default ``OUT.ckpt.json``); ``--resume``
continues an interrupted run to the same result and refuses a checkpoint of another problem.
After a successful run the default checkpoint is removed; one named with ``--checkpoint`` is
kept. With a PARAMS file the proposed controller runs the identified fuzzy model (its nodes and
``alpha_i``, ``sigma0``, ``d0``) with Table II's observer gains carried onto those nodes, on a
plant with the identified mechanics and LuGre friction.
"""

from __future__ import annotations

import math
import sys
import time


def register(subparsers) -> None:
    """Add the ``fricjax tune`` subcommand to the CLI's ``subparsers``."""
    from fricjax.app.cliargs import input_file, number, output_file

    p = subparsers.add_parser(
        "tune", help="gradient-tune the observer gains l_i (every step LMI-certified)"
    )
    p.add_argument(
        "params",
        nargs="*",
        type=input_file,
        help="PARAMS.json files from `fricjax identify`, one per joint, tuned together in one "
        "vmapped run, each its own gains (default: the built-in joint); the identified "
        "mechanics and friction run with the drive identify read from each log (or --drive)",
    )
    p.add_argument(
        "--out",
        type=output_file,
        default="tuned.json",
        help="output file (default tuned.json); with several PARAMS one file per joint, "
        "OUT's stem + '-' + the PARAMS file's stem",
    )
    p.add_argument(
        "--plants",
        type=number(ge=1, integer=True, example=4),
        default=1,
        help="plants per joint: nominal + N-1 at +-20%%",
    )
    p.add_argument(
        "--seeds",
        type=number(ge=1, integer=True, example=2),
        default=1,
        help="torque-noise seeds per plant",
    )
    p.add_argument(
        "--starts",
        type=number(ge=1, integer=True, example=2),
        default=1,
        help="starts (Table II + N-1 perturbed)",
    )
    p.add_argument(
        "--steps",
        type=number(ge=0, integer=True, example=40),
        default=40,
        help="iterations (default 40)",
    )
    p.add_argument(
        "--radius",
        type=number(gt=0, example=0.5),
        default=0.5,
        help="initial trust radius (default 0.5)",
    )
    p.add_argument(
        "--candidates",
        type=number(ge=1, integer=True, example=8),
        default=8,
        help="steps measured per iteration (default 8)",
    )
    p.add_argument(
        "--robust", choices=("mean", "cvar"), default="mean", help="batch cost over the plants"
    )
    p.add_argument(
        "--gamma",
        type=number(gt=0, unit="rad/(N m)", example=100),
        default=100.0,
        help="LMI level [rad/(N m) or m/N]",
    )
    p.add_argument(
        "--dsigma0",
        type=number(ge=0, unit="N m/rad or N/m", example=0.0),
        default=0.0,
        help="LMI box half-width of sigma0 [N m/rad, or N/m for a prismatic joint]",
    )
    p.add_argument(
        "--dd0",
        type=number(ge=0, unit="N m s/rad or N s/m", example=0.01),
        default=None,
        help="LMI box half-width of d0 [N m s/rad or N s/m] (default 0.5 d0)",
    )
    p.add_argument(
        "--friction",
        choices=("estimate", "exogenous"),
        default="estimate",
        help="loop model of the certificate (docs/lmi_model.md)",
    )
    p.add_argument(
        "--duration",
        type=number(gt=0, le=3600, unit="s", example=10),
        default=10.0,
        help="trajectory length [s]",
    )
    p.add_argument(
        "--checkpoint",
        type=output_file,
        default=None,
        help="checkpoint file, kept (default OUT.ckpt.json, removed after a successful run)",
    )
    p.add_argument("--resume", action="store_true", help="continue from the checkpoint")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    from fricjax.app.drive_cli import add_drive_args

    add_drive_args(p)
    p.set_defaults(func=run)


def _joint(path, args=None):
    """``(joint, fuzzy)`` from a PARAMS file: the plant (identified mechanics and LuGre friction
    with the built-in joint's drive and sensor) and the identified fuzzy model the controller
    runs (its nodes and ``alpha_i``; a fuzzy block without them is refused)."""
    from fricjax.identify.params import load_params, params_to_joint
    from fricjax.io import reading
    from fricjax.plant import paper_joint
    from fricjax.synthesize import params_from_json

    d = load_params(path, "PARAMS")  # the params schema: every defect one line
    drive = paper_joint()
    if args is not None:
        from fricjax.app.drive_cli import resolve_drive

        spec, _ = resolve_drive(args, d)
        from fricjax.drivespec import apply_drive

        drive = apply_drive(drive, spec)
    with reading("PARAMS", d):
        fuzzy, _, _ = params_from_json(d)
        joint = params_to_joint(
            d,
            torque_limit=drive.torque_limit,
            torque_noise=drive.torque_noise,
            delay=drive.delay,
            current_lag=drive.current_lag,
            sensor=drive.sensor,
        )
    return joint, fuzzy


def _start_for(fuzzy, ratio):
    """Table II's gains on the identified fuzzy model, carried to the joint's scale
    (:func:`fricjax.app.user_joint.scaled_proposed`) only when its inertia is far from the
    built-in joint's: near it (within 2x) Table II's own gains are the start the certificate and
    its restoration are known to handle, on a far one they saturate."""
    from fricjax.app.user_joint import scaled_proposed
    from fricjax.controllers import table2_proposed

    return table2_proposed(fuzzy) if 0.5 <= ratio <= 2.0 else scaled_proposed(fuzzy, ratio)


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
    from tqdm import tqdm

    from fricjax import formats
    from fricjax.errors import NoAnswerError, SolverError
    from fricjax.plant import paper_joint
    from fricjax.reference import paper_reference
    from fricjax.tune.tuner import (
        Certificate,
        TuneSettings,
        build_problem,
        run_batch,
        tuned_to_json,
    )

    if args.resume:
        from fricjax.io import check_input_file

        check_input_file(args.checkpoint or f"{args.out}.ckpt.json", "--checkpoint")
    from fricjax.app.drive_cli import resolve_drive, resolve_reference

    pdict = None
    if args.params:
        joints, fuzzies = zip(*(_joint(p, args) for p in args.params))
        joints = list(joints)
        from fricjax.app.user_joint import inertia_ratio
        from fricjax.plant import total_inertia

        # the identified fuzzy models, Table II's gains carried onto each joint's scale
        start = [_start_for(f, inertia_ratio(total_inertia(j))) for j, f in zip(joints, fuzzies)]
        from fricjax.identify.params import load_params

        pdicts = [load_params(p, "PARAMS") for p in args.params]
        pdict = pdicts[0]
    else:
        joints = [paper_joint()]
        start = None
        pdicts = [None]
        if args.drive:
            from fricjax.drivespec import apply_drive

            joints = [apply_drive(joints[0], resolve_drive(args, None)[0])]
    spec, _ = resolve_drive(args, pdict)
    _check_rate(spec)
    # one reference for the batch: the first joint's (its log's q_ref, or --reference)
    reference, ref_src = resolve_reference(args, pdict, spec.dt, args.duration)
    if reference is None:
        reference = paper_reference(duration=args.duration)
    from fricjax.drivespec import units

    u = units(spec.kind)
    cert = Certificate(
        args.friction,
        float(args.dsigma0),
        float(args.dd0) if args.dd0 is not None else math.nan,
        float(args.gamma),
    )
    prob = build_problem(
        joints,
        start=start,
        reference=reference,
        plants=args.plants,
        seeds=args.seeds,
        starts=args.starts,
        robust=args.robust,
        certificate=cert,
        settings=TuneSettings(steps=args.steps, radius=args.radius, candidates=args.candidates),
    )
    _check_start(prob, u)
    ck = args.checkpoint or f"{args.out}.ckpt.json"
    bar = tqdm(total=args.steps, desc="fricjax tune", file=sys.stderr, disable=args.no_progress)
    try:
        results = run_batch(prob, checkpoint=ck, resume=args.resume, progress=bar)
    except SolverError as err:
        if isinstance(err, NoAnswerError):
            raise
        raise NoAnswerError(str(err)) from err
    finally:
        bar.close()
    for res, out_path, pd_ in zip(results, _out_paths(args.out, args.params), pdicts):
        out = tuned_to_json(res, prob)
        if pd_ is not None:
            from fricjax.app.user_joint import plant_block

            out["plant"] = plant_block(pd_, resolve_drive(args, pd_)[0])
        formats.write("tuned", out_path, out)
        ok = all(h["feasible"] and h["verified"] for h in res.history)
        print(
            f"RMS {res.rms_initial:.4g} -> {res.rms_final:.4g} {u['q']} "
            f"({100 * (1 - res.rms_final / res.rms_initial):.1f}% lower), "
            f"{len(res.history)} accepted iterates, {'all' if ok else 'NOT all'} certified "
            f"(LMI gamma {args.gamma:g} {u['gamma']}); reference: {ref_src}; "
            f"{res.n_sims} runs + {res.n_model_runs} with tangents, {res.n_lmi} certificate "
            f"checks, {res.seconds:.0f} s; {res.stopped} -> {out_path}"
        )
    if args.checkpoint is None:
        import os

        if os.path.exists(ck):
            os.unlink(ck)
    return 0


def _check_rate(spec) -> None:
    """The tuner simulates at 1 kHz: refuse another control rate in one line."""
    from fricjax.errors import ParameterError, message

    if abs(spec.dt - 1e-3) > 1e-9:
        raise ParameterError(
            message(
                "drive.dt",
                "a 1 kHz control rate (0.001 s) for fricjax tune",
                spec.dt,
                "state dt 0.001 in --drive (other rates: not yet in the tuner)",
            )
        )


#: A start with a closed-loop vertex pole right of this [1/s] is refused before the search: the
#: restoration that moves a start into the certified set (one LMI check per step) hardly ever
#: reaches it from there.
RESTORABLE_MAX_REAL = 1.0
#: Restoration steps at most (:func:`fricjax.tune.tuner.restore`) and the wall time [s] they may
#: cost, estimated from the start's own check: on a large polytope one check takes tens of
#: seconds, so a restoration would run for hours; such a start is refused at once.
RESTORE_STEPS = 300
RESTORE_BUDGET_S = 120.0


def _check_start(prob, u) -> None:
    """Certify each joint's start before the first iteration (one check each). A start just
    outside the certified set is left to the search's restoration; one far outside (a vertex pole
    right of :data:`RESTORABLE_MAX_REAL`) ends the run at once, naming the constraint that fails,
    instead of a restoration that cannot succeed."""
    if prob.certifier is None:
        return
    from fricjax.errors import NoAnswerError

    certs = prob.certifier if isinstance(prob.certifier, list | tuple) else [prob.certifier]
    templates = prob.templates or (prob.start,)
    for i, (cert, start) in enumerate(zip(certs, templates)):
        if cert is None or not hasattr(cert, "certifier"):  # only the LMI check says why
            continue
        t0 = time.perf_counter()
        st = cert.certifier.check_many([start])[0]
        one_check = time.perf_counter() - t0
        if st.feasible and st.verified:
            continue
        if st.max_real <= RESTORABLE_MAX_REAL and one_check * RESTORE_STEPS <= RESTORE_BUDGET_S:
            continue  # the search's restoration moves it into the certified set
        from fricjax.app.drive_cli import short_reason

        raise NoAnswerError(
            f"joint {i}: the start gains are not LMI-certified (status {st.status}, largest "
            f"closed-loop real part {st.max_real:.4g} 1/s): {short_reason(st.info)[:400]}; "
            f"every iterate must be certified: try a larger --gamma [{u['gamma']}], a smaller "
            "--dsigma0/--dd0, or fewer fuzzy nodes (`fricjax identify --nodes`)"
        )
