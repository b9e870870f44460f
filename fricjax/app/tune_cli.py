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

import argparse
import math
import os
import sys
import time
from pathlib import Path

from fricjax import formats
from fricjax.app.cliargs import input_file, number, output_file, refuse_flags
from fricjax.app.drive_cli import add_drive_args, resolve_drive, resolve_reference, short_reason
from fricjax.app.user_joint import design_template, identified_nodes, load_joint, plant_block
from fricjax.controllers import registry
from fricjax.design.sampled_certificate import add_certificate_flag
from fricjax.design.sampled_model import box_entry, box_sides
from fricjax.design.synthesize import controller_from_json, sampled_template
from fricjax.drivespec import apply_drive, units
from fricjax.errors import NoAnswerError, ParameterError, SolverError, message
from fricjax.io import check_input_file, reading
from fricjax.metrics import drive_chatter_bound
from fricjax.params import load_params
from fricjax.plainjson import tuned_digest
from fricjax.plant import paper_joint
from fricjax.reference import paper_reference
from fricjax.sweep.specs import identified_spec
from fricjax.tune.api import METHODS, tune
from fricjax.tune.tuner import (
    Certificate,
    TuneSettings,
    build_problem,
    leave_out_nodes,
    run_batch,
    tuned_to_json,
)
from fricjax.uncertainty import joint_box

#: ``--plants`` on an identified joint: the nominal plant and 7 draws of its identified spec.
IDENTIFIED_PLANTS = 8


def register(subparsers) -> None:
    """Add the ``fricjax tune`` subcommand to the CLI's ``subparsers``."""

    p = subparsers.add_parser(
        "tune",
        help="tune a controller's gains through the closed loop (certified trust region, "
        "Nelder-Mead or CMA-ES; every accepted candidate certified)",
    )
    _add_problem_args(p)
    _add_search_args(p)
    _add_start_args(p)
    _add_certificate_args(p)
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

    add_drive_args(p)

    add_certificate_flag(p)
    p.set_defaults(func=run)


def _add_problem_args(p) -> None:
    """The joints, the output and the training plants."""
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
        default=None,
        help="plants per joint: the nominal one + N-1 drawn as the sweep draws them (on an "
        "identified joint from what was identified, docs/your_joint.md; else every "
        f"parameter +-20%%); default {IDENTIFIED_PLANTS} on an identified joint, 1 on the "
        "built-in one",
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


def _add_search_args(p) -> None:
    """The search: its method, its budget and the trust region's settings."""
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
        "--restarts",
        type=number(ge=0, integer=True, example=2),
        default=0,
        help="restart a converged search at the initial radius up to N times, each time it "
        "moved since its last start (default 0)",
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
        "--method",
        choices=METHODS,
        default="best",
        help="search (fricjax.tune.tune, the same cost, plants and certificate): best "
        "(default: the trust region, CMA-ES and Nelder-Mead race from the same certified start "
        "in --seconds, the time going to the one projected to end lowest, the lowest certified "
        "cost wins; docs/tune.md; --steps, --radius, --candidates bound its trust region), "
        "trust-region (the certified Gauss-Newton trust "
        "region alone, every accepted iterate certified, with --checkpoint / --resume), "
        "nelder-mead or cma (derivative-free alone, the result certified)",
    )
    p.add_argument(
        "--seconds",
        type=number(gt=0, example=120),
        default=None,
        help="wall-time budget of --method best [s] (default 120)",
    )
    p.add_argument(
        "--budget",
        type=number(ge=1, integer=True, example=300),
        default=None,
        help="evaluations per joint of nelder-mead / cma (default 150; the trust region "
        "counts --steps instead)",
    )


def _add_start_args(p) -> None:
    """The controller kind, its tuned fields and its start."""
    p.add_argument(
        "--kind",
        choices=registry.Names("tuned", "preset"),
        default="proposed",
        help="controller to tune (default proposed: l_i, k_p, k_d, k_z, kappa'_i; pd: kp, kd; "
        "dob: kp, kd, cutoff; fuzzy_ff: k_p, k_d, cutoff, ff_inertia, and theta, gamma when it "
        "adapts; more with --fields), each from Table II's gains on the joint (PD "
        "and DOB with the feed-forward J qdd_ref + f_v qd_ref of the identified inertia and "
        "viscous term, as the fair comparison; fuzzy_ff with the fuzzy model's feed-forward)",
    )
    p.add_argument(
        "--fields",
        type=_field_list,
        default=None,
        help="gain fields to tune, comma-separated (default per kind as --kind says); "
        + "; ".join(f"{k.name}: {', '.join(k.tunable)}" for k in registry.kinds() if k.tuned)
        + " (a field 0 in the start stays 0)",
    )
    p.add_argument(
        "--start",
        metavar="CONTROLLER.json",
        type=input_file,
        help="start from these gains (a `fricjax synthesize` or `fricjax tune` result; its kind "
        "is tuned) instead of Table II's scaled to the joint",
    )


def _add_certificate_args(p) -> None:
    """The certificate every accepted iterate passes, and its box."""
    p.add_argument(
        "--certificate",
        choices=("sampled", "common", "continuous", "none"),
        default="sampled",
        help="the check every accepted iterate passes: sampled (default; frozen-vertex "
        "stability of the 1 kHz loop the simulator runs, every node x every corner of a "
        "+-BOX_WIDTH box, docs/tune.md), common (one Lyapunov matrix for all those vertices: "
        "every blend and switching of the nodes; docs/lmi.md), "
        "continuous (the paper's LMI: --gamma, --dsigma0, --dd0, --friction; proposed only) or "
        "none",
    )
    p.add_argument(
        "--box-width",
        type=number(ge=0, lt=1, example=0.2),
        default=0.2,
        help="relative half-width of the sampled certificate's mismatch box (default 0.2)",
    )
    p.add_argument(
        "--gamma",
        type=number(gt=0, unit="rad/(N m)", example=100),
        default=None,
        help="continuous LMI level [rad/(N m) or m/N] (default 100)",
    )
    p.add_argument(
        "--dsigma0",
        type=number(ge=0, unit="N m/rad or N/m", example=0.0),
        default=None,
        help="continuous LMI box half-width of sigma0 [N m/rad, or N/m for a prismatic joint] "
        "(default 0)",
    )
    p.add_argument(
        "--dd0",
        type=number(ge=0, unit="N m s/rad or N s/m", example=0.01),
        default=None,
        help="continuous LMI box half-width of d0 [N m s/rad or N s/m] (default 0.5 d0)",
    )
    p.add_argument(
        "--friction",
        choices=("estimate", "exogenous"),
        default=None,
        help="loop model of the continuous certificate (default estimate; docs/lmi_model.md)",
    )


def _tunable(kind: str) -> tuple:
    """The fields ``--fields`` accepts for ``kind``: its ``tunable`` in the registry."""

    return registry.get(kind).tunable


def _field_list(text: str):
    """``--fields kp,kd,ff_viscous`` -> a tuple of names (checked against the kind in
    :func:`_check_fields`)."""

    names = tuple(f.strip() for f in str(text).split(",") if f.strip())
    if not names:
        raise argparse.ArgumentTypeError("expected field names, e.g. kp,kd,ff_viscous")
    return names


def _check_fields(args) -> None:
    """One-line refusal of a ``--fields`` name the kind cannot tune."""

    if args.fields is None:
        return
    bad = [f for f in args.fields if f not in _tunable(args.kind)]
    if bad:
        raise ParameterError(
            message(
                "--fields",
                f"fields of {args.kind} from {list(_tunable(args.kind))}",
                ",".join(bad),
                "drop them or change --kind",
            )
        )


def _out_paths(out, params):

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
    _check_method(args)
    if args.resume:
        check_input_file(args.checkpoint or f"{args.out}.ckpt.json", "--checkpoint")
    joints, start, pdicts = _joints(args)
    pdict = pdicts[0]
    _check_fields(args)
    spec, _ = resolve_drive(args, pdict)
    _check_rate(spec)
    # one reference for the batch: the first joint's (its log's q_ref, or --reference)
    reference, ref_src = resolve_reference(args, pdict, spec.dt, args.duration)
    if reference is None:
        reference = paper_reference(duration=args.duration)
    u = units(spec.kind)
    cert, box = _certificate(args, pdicts)
    prob = _problem(args, joints, start, pdicts, reference, spec.dt, cert, box)
    leave_out_nodes(prob, getattr(args, "start_left_out", set()))
    _check_start(prob, u)
    ck = args.checkpoint or f"{args.out}.ckpt.json"
    results = _search(args, prob, ck, len(joints))
    what = _certificate_words(args, cert, box, u)
    for res, out_path, pd_ in zip(results, _out_paths(args.out, args.params), pdicts):
        out = tuned_to_json(res, prob)
        if pd_ is not None:
            out["plant"] = plant_block(pd_, resolve_drive(args, pd_)[0])
            if isinstance(out.get("certificate"), dict):  # the digest binds the plant too
                out["certificate"]["digest"] = tuned_digest(out)
        formats.write("tuned", out_path, out)
        print(_summary(args, res, out, cert, what, u, ref_src, out_path))
    if args.checkpoint is None and os.path.exists(ck):
        os.unlink(ck)
    return 0


def _joints(args):
    """``(joints, start, pdicts)``: the identified joints of the PARAMS files with their drives
    (each its fuzzy model's gains carried onto its scale, with the acceleration feed-forward
    of its inertia: the same structure for every kind), or the built-in joint (``pdicts =
    [None]``); ``--start`` replaces the starts."""
    if args.params:
        pdicts = [load_params(p, "PARAMS") for p in args.params]  # each file read once
        joints, fuzzies = zip(*(load_joint(d, args) for d in pdicts))
        joints = list(joints)
        start = [design_template(args.kind, j, f) for j, f in zip(joints, fuzzies)]
    else:
        joints, pdicts = [paper_joint()], [None]
        # Table II's PD / DOB with the feed-forward of J; the proposed: Table II's (None)
        start = None if args.kind == "proposed" else sampled_template(args.kind, joints[0])
        if args.drive:
            joints = [apply_drive(joints[0], resolve_drive(args, None)[0])]
    if args.start:
        start = [_start_file(args.start, args)] * len(joints)
    return joints, start, pdicts


def _problem(args, joints, start, pdicts, reference, dt, cert, box):
    """The tuning problem of the flags: on identified joints robust over what was identified
    (their spec, :data:`IDENTIFIED_PLANTS` plants) under the chatter bound each drive sets."""
    plant_spec, bounds = None, None
    if args.params:
        plant_spec = [identified_spec(d) for d in pdicts]
        bounds = [drive_chatter_bound(j, reference, dt=dt) for j in joints]
    settings = TuneSettings(
        steps=args.steps, radius=args.radius, candidates=args.candidates, restarts=args.restarts
    )
    return build_problem(
        joints,
        start=start,
        params=None if args.fields is None else list(args.fields),
        reference=reference,
        plants=args.plants or (IDENTIFIED_PLANTS if args.params else 1),
        plant_spec=plant_spec,
        chatter_bound=bounds,
        seeds=args.seeds,
        starts=args.starts,
        robust=args.robust,
        certificate=cert,
        box=box,
        settings=settings,
        nodes=[identified_nodes(d) for d in pdicts] if args.params else None,
    )


def _search(args, prob, ck: str, n_joints: int) -> list:
    """One :class:`fricjax.tune.TuneResult` per joint, by ``--method`` (the trust region with
    its checkpoint ``ck``); a solver failure is a request without an answer (exit 3)."""
    from tqdm import tqdm

    region = args.method == "trust-region"
    best = args.method == "best"
    total = args.steps if region else None if best else (args.budget or 150) * n_joints
    bar = tqdm(total=total, desc="fricjax tune", file=sys.stderr, disable=args.no_progress)
    try:
        if region:
            return run_batch(prob, checkpoint=ck, resume=args.resume, progress=bar)
        if best:
            results = tune(prob, "best", seconds=args.seconds, progress=bar)
        else:
            results = tune(prob, args.method, budget=args.budget, progress=bar)
        return results if isinstance(results, list) else [results]
    except SolverError as err:
        if isinstance(err, NoAnswerError):
            raise
        raise NoAnswerError(str(err)) from err
    finally:
        bar.close()


def _certificate_words(args, cert, box, u) -> str:
    """What the certificate of ``--certificate`` covers, for the summary line."""
    if args.certificate == "continuous":
        return f"LMI gamma {cert.gamma:g} {u['gamma']}"
    if cert is None:
        return "no certificate"
    widest = 100 * max((max(box_sides(w)) for w in box.values()), default=0.0)
    box_words = f"the joint's uncertainty box (+-{widest:.3g}% widest)"
    return f"{_CERT_NAMES[cert]}, sampled loop, {box_words}"


def _summary(args, res, out: dict, cert, what: str, u, ref_src, out_path) -> str:
    """The one line ``fricjax tune`` prints per joint."""
    region = args.method == "trust-region"
    if "certificate" in out:
        c = out["certificate"]
        what += (
            f"; common P {c['status']}, {c['checks']['fast_checks']} fast checks, "
            f"{c['checks']['sdp_solves']} SDP solves"
        )
    ok = _all_certified(res, cert, region)
    steps = (
        f"{len(res.history)} accepted iterates, {'all' if ok else 'NOT all'} certified"
        if region
        else f"{res.method}, {len(res.history)} evaluations, the result "
        f"{'certified' if ok else 'NOT certified'}"
    )
    return (
        f"RMS {res.rms_initial:.4g} -> {res.rms_final:.4g} {u['q']} "
        f"({_change(res.rms_initial, res.rms_final)}), cost {res.cost_initial:.4g} -> "
        f"{res.cost_final:.4g} ({_change(res.cost_initial, res.cost_final)}), {steps} "
        f"({what}); reference: {ref_src}; "
        f"{res.n_sims} runs + {res.n_model_runs} with tangents, {res.n_lmi} certificate "
        f"checks, {res.seconds:.0f} s; {res.stopped} -> {out_path}"
    )


def _change(before: float, after: float) -> str:
    """``"12.3% lower"`` or ``"4.5% higher"``: the cost the search lowers is the RMS with the
    chatter penalty and effort, so the RMS alone may rise."""
    d = 100 * (after / before - 1)
    return f"{abs(d):.1f}% {'higher' if d > 0 else 'lower'}"


def _check_method(args) -> None:
    """The flags of one search method only: ``--budget`` belongs to the derivative-free ones,
    ``--seconds`` to best, ``--resume`` and ``--checkpoint`` to the trust region (one line,
    exit 2)."""
    if args.method != "best":
        refuse_flags([("--seconds", args.seconds, None)], f"--method {args.method}",
                     "--method best", "pass --budget or --steps instead")  # fmt: skip
    if args.method in ("trust-region", "best"):
        refuse_flags([("--budget", args.budget, None)], f"--method {args.method}",
                     "nelder-mead and cma", "pass --steps or --seconds")  # fmt: skip
    if args.method != "trust-region":
        refuse_flags(
            [("--resume", args.resume, False), ("--checkpoint", args.checkpoint, None)],
            f"--method {args.method}",
            "the trust region (a derivative-free run has no checkpoint)",
            "drop the flag, or use --method trust-region",
        )


def _all_certified(res, cert, region: bool) -> bool:
    """Every accepted iterate of a trust-region result passed its certificate; a
    derivative-free result (its history holds every evaluation) is its best certified
    candidate (or the certified start), so certified whenever there is a certificate."""
    if region:
        return all(h["feasible"] and h["verified"] for h in res.history)
    return cert is not None


#: What each ``--certificate`` proves, in the summary line.
_CERT_NAMES = {"sampled": "frozen-vertex stability", "common": "common P (every blend)"}


def _start_file(path, args):
    """The gains of ``--start`` (a controller or tuned file); sets ``args.kind`` to their kind."""

    d = formats.read(("controller", "tuned"), path, what="--start")
    with reading("--start", d):
        g = controller_from_json(d)
    args.kind = (d.get("controller") or {}).get("kind", "proposed")
    info = (d.get("sampled") or {}).get("info") or {}
    args.start_left_out = {float(v) for v in info.get("unstabilizable_nodes") or {}}
    return g


def _certificate(args, pdicts):
    """``(certificate, box)`` for :func:`fricjax.tune.tuner.build_problem` from the flags; a
    continuous-LMI flag without ``--certificate continuous`` is refused in one line. The sampled
    box is the joints' uncertainty box (:mod:`fricjax.uncertainty`: identified where identify
    bounded a parameter, else ``--box-width``; over several PARAMS files, the widest of each)."""

    if args.certificate != "continuous":
        refuse_flags(
            [
                ("--gamma", args.gamma, None),
                ("--dsigma0", args.dsigma0, None),
                ("--dd0", args.dd0, None),
                ("--friction", args.friction, None),
            ],
            f"--certificate {args.certificate}",
            "the continuous LMI",
            "add --certificate continuous, or drop the flag",
        )
        if args.certificate == "none":
            return None, None
        boxes = [joint_box(d, args.box_width) for d in pdicts]
        sides = {k: [box_sides(b[k]) for b in boxes if k in b] for k in boxes[0]}
        return args.certificate, {
            k: box_entry(max(d for d, _ in s), max(u for _, u in s)) for k, s in sides.items()
        }
    cert = Certificate(
        args.friction or "estimate",
        float(args.dsigma0 or 0.0),
        float(args.dd0) if args.dd0 is not None else math.nan,
        float(100.0 if args.gamma is None else args.gamma),
    )
    return cert, None


def _check_rate(spec) -> None:
    """The tuner simulates at 1 kHz: refuse another control rate in one line."""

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

        raise NoAnswerError(
            f"joint {i}: the start gains are not LMI-certified (status {st.status}, largest "
            f"closed-loop real part {st.max_real:.4g} 1/s): {short_reason(st.info)[:400]}; "
            f"every iterate must be certified: try a larger --gamma [{u['gamma']}], a smaller "
            "--dsigma0/--dd0, or fewer fuzzy nodes (`fricjax identify --nodes`)"
        )
