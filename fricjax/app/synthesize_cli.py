"""``fricjax synthesize [PARAMS.json] --out controller.json``: the command over
:mod:`fricjax.design.synthesize`.
"""

from __future__ import annotations

import math
import sys

import numpy as np

from fricjax import formats
from fricjax.app.cliargs import input_file, number, output_file, refuse_flags
from fricjax.app.drive_cli import (
    add_drive_args,
    kind_of,
    resolve_drive,
    resolve_reference,
    short_reason,
)
from fricjax.app.user_joint import load_joint, plant_block
from fricjax.controllers import registry
from fricjax.design.sampled_model import box_sides
from fricjax.design.synthesize import (
    builtin_params,
    controller_to_json,
    load_params_file,
    synthesize_controller,
)
from fricjax.design_chain import make_rules, synthesize_file
from fricjax.drivespec import apply_drive, units
from fricjax.plant import paper_joint
from fricjax.reference import paper_reference


def register(subparsers) -> None:
    """Add the ``synthesize`` subcommand to ``subparsers``."""

    p = subparsers.add_parser("synthesize", help="H-infinity outer loop by LMIs (paper eq. 11)")
    p.add_argument(
        "params",
        nargs="?",
        type=input_file,
        help="PARAMS.json from `fricjax identify` (default: the built-in joint)",
    )
    p.add_argument("--out", type=output_file, default="controller.json", help="output file")
    p.add_argument(
        "--gamma",
        type=number(gt=0, unit="rad/(N m) or m/N", example=100),
        default=None,
        help="feasibility at this level [rad/(N m) or m/N] (default: minimize gamma)",
    )
    p.add_argument(
        "--max-pole",
        type=number(gt=0, unit="rad/s", example=3000),
        default=None,
        help="pole disk [rad/s] (default max(3000, 1.5 max|alpha_i|))",
    )
    p.add_argument(
        "--control-weight",
        type=number(ge=0, example=0.01),
        default=0.0,
        help="rho: add rho tau* to the performance output",
    )
    p.add_argument(
        "--friction",
        choices=("exogenous", "estimate"),
        default="exogenous",
        help="linear friction model (docs/lmi_model.md)",
    )
    p.add_argument(
        "--model",
        choices=("sampled", "continuous"),
        default=None,
        help="sampled (default): the loop the simulator runs at the drive's rate, with its "
        "delay, filter, lag and resonance (docs/lmi.md); continuous: the paper's frozen "
        "continuous models (its K chatters and saturates on the built-in joint)",
    )
    p.add_argument(
        "--kind",
        choices=registry.Names("lti", "preset"),
        default="proposed",
        help="controller whose (kp, kd) the sampled synthesis designs (the registry's kinds with "
        "a sampled model, fricjax.controllers.registry)",
    )
    p.add_argument(
        "--observer-ff",
        choices=("measured", "reference"),
        default=None,
        help="--kind dob: what its observer subtracts from the command, the nominal model on the "
        "measured motion or on the reference, J qdd_ref + f_v qd_ref (noise-free; "
        "docs/controllers.md); default: the reference on an identified joint, the measured "
        "motion on the built-in one",
    )
    p.add_argument(
        "--box-width",
        type=number(ge=0, lt=1, example=0.2),
        default=0.2,
        help="relative half-width of the mismatch box of the sampled synthesis (0: nominal)",
    )
    p.add_argument(
        "--certificate",
        choices=("frozen", "common"),
        default="frozen",
        help="what the sampled synthesis requires of its K: frozen (default; frozen-vertex "
        "stability, a common P written where one exists) or common (one Lyapunov matrix for "
        "every node x box corner: every blend and switching of the nodes; docs/lmi.md)",
    )
    p.add_argument(
        "--chatter-bound",
        type=number(gt=0, unit="N m", example=0.002),
        default=None,
        help="chatter bound [N m or N] (default: on an identified joint the chatter its drive's "
        "encoder step and effort noise force on a loop of its design bandwidth, with the "
        "reference's feed-forward, docs/your_joint.md; built-in joint 0.2%% of its 1 N m limit)",
    )
    p.add_argument(
        "--dsigma0",
        type=number(ge=0, unit="N m/rad or N/m", example=0.0),
        default=None,
        help="LMI box half-width of sigma0 [N m/rad or N/m] (default: the joint's "
        "uncertainty box, identified, else +-20 %% of sigma0)",
    )
    p.add_argument(
        "--dd0",
        type=number(ge=0, unit="N m s/rad or N s/m", example=0.01),
        default=None,
        help="LMI box half-width of d0 [N m s/rad or N s/m] (default: the joint's "
        "uncertainty box, identified, else +-20 %% of d0)",
    )

    add_drive_args(p)
    p.set_defaults(func=run)


def run(args) -> int:
    """Synthesize for parsed ``args``; returns 0 if the certificate verified, else 3 (the file
    is written with its status and no gains)."""

    if (getattr(args, "model", None) or "sampled") == "sampled":
        return _run_sampled(args)

    refuse_flags(
        [("--certificate", args.certificate, "frozen")],
        "--model continuous",
        "the sampled synthesis",
        "drop --certificate, or use --model sampled",
    )
    if args.params:
        fz, inertia, box = load_params_file(args.params)
    else:
        fz, inertia, box = builtin_params()
    box = (
        box[0] if args.dsigma0 is None else float(args.dsigma0),
        box[1] if args.dd0 is None else float(args.dd0),
    )

    pd_ = None
    if args.params:
        pd_ = formats.read("params", args.params, what="PARAMS")
    spec, _ = resolve_drive(args, pd_)
    u = units(kind_of(pd_, spec))
    res, V, gs = synthesize_controller(
        fz,
        inertia,
        box,
        gamma=args.gamma,
        max_pole=args.max_pole,
        control_weight=args.control_weight,
        friction=args.friction,
    )
    out = controller_to_json(
        res,
        V,
        gs,
        friction=args.friction,
        inertia=inertia,
        dsigma0=box[0],
        dd0=box[1],
        control_weight=args.control_weight,
    )
    if pd_ is not None:
        out["plant"] = plant_block(pd_, spec)
    formats.write("controller", args.out, out)
    k = np.asarray(res.K).ravel().tolist()
    print(
        f"status {res.status}, gamma {res.gamma:.4g} {u['gamma']}, K {k} -> {args.out} "
        f"(box dsigma0 {box[0]:.4g} {u['stiffness']}, dd0 {box[1]:.4g} {u['damping']})"
    )
    if not res.verified:
        why = short_reason(getattr(res, "info", ""), int(np.shape(V.A)[0]))[:400]
        print(
            f"fricjax synthesize: no verified certificate (status {res.status}): {why}; the "
            "file holds the status and no gains: try a larger --gamma or --max-pole, or a "
            "smaller uncertainty box (--dsigma0, --dd0)",
            file=sys.stderr,
        )
        return 3
    return 0


def _run_sampled(args) -> int:
    """``fricjax synthesize --model sampled``: the built-in joint, or the identified joint of
    PARAMS with its drive (``--drive``) and reference (the log's ``q_ref``, ``--reference``)."""

    refuse_flags(
        [
            ("--gamma", args.gamma, None),
            ("--max-pole", args.max_pole, None),
            ("--control-weight", args.control_weight, 0.0),
            ("--dsigma0", args.dsigma0, None),
            ("--dd0", args.dd0, None),
        ],
        "--model sampled",
        "the continuous synthesis",
        "add --model continuous, or drop the flag (--box-width sizes the sampled box)",
    )
    pd_ = formats.read("params", args.params, what="PARAMS") if args.params else None
    spec, _ = resolve_drive(args, pd_)
    u = units(kind_of(pd_, spec))
    fuzzy, name = None, "paper_joint"
    if args.params:
        joint, fuzzy = load_joint(pd_, args)
        name = str(args.params)
    else:
        joint = apply_drive(paper_joint(), spec) if args.drive else paper_joint()
    _check_observer_ff(args)
    reference, ref_src = resolve_reference(args, pd_, spec.dt)
    # the rules of fricjax design: the joint's one uncertainty box (fricjax.uncertainty), the
    # chatter bound its drive sets on the reference (docs/your_joint.md), unless stated
    ref = paper_reference() if reference is None else reference
    rules = make_rules(joint, fuzzy, pd_, spec, ref, ref_src, name,
                       width=args.box_width)  # fmt: skip
    if args.chatter_bound is not None:
        rules = rules._replace(chatter_bound=float(args.chatter_bound))
    rules = rules._replace(observer_ff=args.observer_ff)
    out, res, report = synthesize_file(args.kind, rules, common=args.certificate == "common")
    near = out.get("nearest_feasible")
    formats.write("controller", args.out, out)
    k = np.asarray(res.K).ravel().tolist()
    last = report["rounds"][report["chosen"]] if report["rounds"] else {}
    why = res.info.get("left_out", {})
    print(
        f"status {res.status} {res.binding}, K {k}, predicted chatter "
        f"{res.predicted_chatter:.3g} {u['effort']}, simulated rms "
        f"{last.get('rms', float('nan')):.3g} {u['q']} chatter "
        f"{last.get('chatter', float('nan')):.3g} {u['effort']} on {ref_src}"
        + f" (chatter bound {report['chatter_bound']:.3g} {u['effort']})"
        + (f"; {len(why)} node(s) left out of the certificate" if why else "")
        + f" -> {args.out}"
    )
    for reason in why.values():  # per node, why (docs/lmi.md)
        print(f"  left out: {reason}")
    if res.status == "optimal":
        print(_certificate_line(out["sampled"]))
    if res.status != "optimal":
        cb, bw = near["chatter_bound"], near["box_width"]
        hint = [
            f"--chatter-bound {_up(cb)} ({u['effort']}, the least a gain stable at every "
            "vertex of this box commands)"
            if cb is not None
            else "no chatter bound (no gain is stable at every vertex of this box)",
            f"--box-width {bw:g} (the largest certified at this bound)"
            if bw is not None
            else "no box width (the bound binds on the nominal models, or not even they are "
            "certified at it)",
        ]
        print(
            f"fricjax synthesize: no certified controller ({res.status}: {res.binding}); the "
            f"file holds the status, no gains and the nearest feasible request: "
            f"{'; or '.join(hint)}",
            file=sys.stderr,
        )
        for reason in near["left_out"].values():
            print(f"  left out: {reason}", file=sys.stderr)
        return 3
    return 0


def _check_observer_ff(args) -> None:
    """``--observer-ff`` is the DOB's only (one line, exit 2, for another kind)."""
    if args.observer_ff is not None and args.kind != "dob":
        refuse_flags([("--observer-ff", args.observer_ff, None)], f"--kind {args.kind}",
                     "--kind dob", "drop the flag, or add --kind dob")  # fmt: skip


def _certificate_line(smp: dict) -> str:
    """What the written certificate proves, in one line (never a silent downgrade)."""
    P = smp["P"]
    if P.get("common") is not None:
        return (
            f"certificate: common P (margin {P['margin']:g}, condition {P.get('kappa', 0):.3g}) "
            f"over {len(smp['vertices'])} vertices: stable for every blend and switching of the "
            "nodes and every plant in the box's corner hull (not quantization, saturation)"
        )
    nb = smp.get("common_next_best") or {}
    frac = nb.get("box_fraction")
    widths = [max(box_sides(w)) for w in (nb.get("box") or {}).values()]
    where = f"on {frac:.3g} of the box (+-{100 * max(widths):.3g} %)" if widths else "without a box"
    dropped = f" (dropped {nb['dropped_nodes']})" if nb.get("dropped_nodes") else ""
    best = (
        f"; next best: a common P for nodes {nb['nodes']}{dropped} {where}"
        if frac is not None
        else ("; none even for a single node's nominal model" if nb else "")
    )
    return (
        f"certificate: NO common P ({P.get('common_status')}): frozen-vertex stability only "
        f"(each frozen node x corner stable, not the blend or switching){best}"
    )


def _up(x: float, digits: int = 3) -> str:
    """``x`` to ``digits`` significant digits, rounded up (a suggested bound that rounds down
    would not hold)."""
    if not (math.isfinite(x) and x > 0):
        return f"{x:g}"
    e = math.floor(math.log10(x)) - digits + 1
    return f"{math.ceil(x / 10**e - 1e-9) * 10**e:.{digits}g}"
