"""``fricjax sweep CONTROLLER.json --samples N --out sweep/``: a Monte Carlo robustness sweep.

Runs PD, DOB and the proposed controller on ``N`` joints drawn from a spec (default: every plant
parameter of the built-in joint uniform within +-20 %) and writes ``samples.csv``,
``summary.json`` and ``sweep.png`` into ``--out`` (``docs/sweep.md``).

CONTROLLER.json is the file written by ``fricjax synthesize`` or ``fricjax tune``; its proposed
gains are rebuilt by ``fricjax.design.synthesize.controller_from_json``. ``"pd"`` / ``"dob"``
entries (gain fields by name), when present, replace the baselines' defaults (Table II's PD; the DOB
on Table II's PD with the joint's nominal inertia and viscous coefficient, a 20 Hz Q-filter and the
joint's delay). The file's own controller may be of any kind the formats allow
(``fricjax.controllers.gains_from_dict``): it runs under its kind's name (``proposed``, ``pd``,
``dob``, ...), replacing that baseline.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fricjax import formats
from fricjax import sweep as sw
from fricjax.app.cliargs import input_file, number, output_dir
from fricjax.app.drive_cli import add_drive_args, resolve_drive, resolve_reference
from fricjax.app.user_joint import (
    design_template,
    scaled_baselines,
    scaled_proposed,
)
from fricjax.controllers.dob_control import dob
from fricjax.controllers.fuzzy_observer import proposed
from fricjax.controllers.load_ff import with_load
from fricjax.controllers.pd_control import pd
from fricjax.controllers.presets import TABLE2_PD, table2_dob
from fricjax.controllers.serialize import controller_for, controller_from_dict, gains_from_dict
from fricjax.design.sampled_certificate import add_certificate_flag
from fricjax.design.synthesize import controller_from_json, params_from_json
from fricjax.drivespec import apply_drive, units
from fricjax.errors import SpecError, message
from fricjax.formats import kind_of, read_json
from fricjax.io import check_outputs, reading
from fricjax.metrics import drive_chatter_bound
from fricjax.params import joint_from_params, load_params
from fricjax.plant import paper_joint
from fricjax.sweep.specs import Spec, identified_spec


def register(subparsers) -> None:
    """Add the ``sweep`` subcommand to ``subparsers``."""

    p = subparsers.add_parser(
        "sweep",
        help="Monte Carlo robustness sweep of the controllers",
        description=__doc__.splitlines()[0],
    )
    p.add_argument(
        "controller",
        metavar="CONTROLLER.json",
        type=input_file,
        help="gains written by `fricjax synthesize` or `fricjax tune` (their joint and drive "
        "come with them), or a PARAMS.json from `fricjax identify` (Table II's gains scaled "
        "to its inertia, uncertified)",
    )
    p.add_argument(
        "--params",
        metavar="PARAMS.json",
        type=input_file,
        help="the identified joint to sweep (default: the one in CONTROLLER.json, else the "
        "built-in joint); perturbs only what was identified",
    )
    p.add_argument(
        "--duration",
        type=number(gt=0, le=3600, unit="s", example=10),
        default=10.0,
        help="trajectory length [s] (default 10)",
    )
    p.add_argument(
        "--samples",
        type=number(ge=1, le=10_000_000, integer=True, example=1000),
        required=True,
        help="number of sampled joints N",
    )
    p.add_argument("--out", type=output_dir, default="sweep", help="output folder (default sweep/)")
    p.add_argument(
        "--spec",
        metavar="SPEC.json",
        type=input_file,
        help="distributions (default: +-20%% on every plant parameter)",
    )
    p.add_argument(
        "--baseline",
        metavar="TUNED.json",
        type=input_file,
        action="append",
        default=[],
        help="a tuned or synthesized PD or DOB (`fricjax tune --kind pd`, ...) that replaces "
        "that baseline, so every controller runs as tuned under the same rules (repeatable)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the samples (default 0)")
    p.add_argument(
        "--chunk",
        type=number(ge=1, integer=True, example=64),
        help="samples per compiled batch (default: ~64 runs per device)",
    )
    p.add_argument(
        "--layout",
        choices=("vmap", "trailing"),
        default="vmap",
        help="the runs' layout in the simulation's scan (default vmap; trailing: the batch as "
        "the last axis of every per-period array, as fast at the default chunk, results equal "
        "to ~5e-13 relative; docs/performance.md)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")

    add_certificate_flag(p)

    add_drive_args(p)
    p.set_defaults(func=run)


def _read_json(path: str, what: str):

    return read_json(path, what)


#: The files a sweep writes into ``--out``.
OUTPUTS = ("samples.csv", "summary.json", "sweep.png")
#: The kinds of file CONTROLLER.json may be (:mod:`fricjax.formats`).
CONTROLLER_KINDS = ("controller", "tuned", "controllers", "gains", "params")


def _baseline(kind: str, d):
    """PD / DOB gains from a CONTROLLER.json entry (``fricjax.controllers.gains_from_dict``)."""

    if not isinstance(d, dict):
        raise SpecError(
            message(
                f"CONTROLLER.json: {kind}",
                "an object of gain fields",
                d,
                'write e.g. {"kp": 3.6, "kd": 0.21}',
            )
        )
    return gains_from_dict({"kind": kind, **d})


def controllers_from_json(d: dict, joint=None) -> dict:
    """The sweep's controller set ``{"pd", "dob", own kind} -> (Controller, gains)``, or, for
    a file with a ``"controllers"`` block (``fricjax demo``'s ``controllers.json``), ``{name:
    (Controller, gains)}`` of every gains block in it (any kind, with its ``"order"``)."""

    if isinstance(d, dict) and isinstance(d.get("controllers"), dict):
        if not d["controllers"]:
            raise SpecError(
                message(
                    "CONTROLLER.json: controllers",
                    "at least one gains block",
                    "{}",
                    'write e.g. {"pd": {"kind": "pd", "kp": 3.6, "kd": 0.21}}',
                )
            )
        return {str(k): controller_from_dict(g) for k, g in d["controllers"].items()}

    joint = paper_joint() if joint is None else joint
    if not isinstance(d, dict):
        raise SpecError(
            message(
                "CONTROLLER.json",
                "a JSON object",
                type(d).__name__,
                "pass the file written by `fricjax synthesize`",
            )
        )
    out = {"pd": (pd(), _baseline("pd", d["pd"]) if "pd" in d else TABLE2_PD)}
    if "dob" in d:
        out["dob"] = (
            controller_from_dict({"kind": "dob", **d["dob"]})
            if isinstance(d["dob"], dict)
            else (dob(), _baseline("dob", d["dob"]))
        )
    else:
        out["dob"] = (dob(), table2_dob(joint))

    got = controller_from_json(d)
    kind = d.get("controller", d).get("kind", "proposed") if isinstance(d, dict) else None
    name = kind if isinstance(kind, str) else "proposed"
    out[name] = (controller_for(got), got)
    return out


def run(args) -> int:
    """Run the sweep for parsed ``args`` and write its outputs; returns 0."""

    if args.samples is None or args.samples < 1:
        raise SpecError(
            message("--samples", "an integer >= 1", args.samples, "pass e.g. --samples 1000")
        )

    check_outputs(args.out, OUTPUTS)  # before any work: every output can be written
    d = formats.read(CONTROLLER_KINDS, args.controller, what="CONTROLLER.json")
    plant = _plant(args, d)
    extra = {}
    unit = {"q": "rad"}
    if plant is not None:
        controllers, spec, extra, unit = _user_joint(args, d, plant)
    else:
        joint, extra, unit = _builtin_joint(args)
        with reading("CONTROLLER.json", d):
            controllers = controllers_from_json(d, joint)
    for path in args.baseline:
        controllers.update(_baseline_file(path))
    if plant is not None:
        pass
    elif args.spec:
        sd = _read_json(args.spec, "--spec")
        with reading("--spec", sd):
            spec = sw.spec_from_json(sd)
    else:
        spec = _default_spec(joint)
    result = sw.run_sweep(
        controllers,
        args.samples,
        spec,
        seed=args.seed,
        chunk=args.chunk,
        progress=not args.no_progress,
        layout=args.layout,
        **extra,
    )
    bound = None
    if "joint" in extra:  # the user's joint: the bound its drive sets, as tune and synthesize
        bound = drive_chatter_bound(extra["joint"], extra.get("reference"))
    summary = sw.write_outputs(
        result,
        args.out,
        chatter_bound=bound,
        amend=lambda s: _add_saturated_periods(result, s),
    )
    out = Path(args.out)
    for name, c in summary["controllers"].items():
        print(
            f"{name:>10}: RMS median {c['rms_median']:.4g} {unit['q']}, p95 {c['rms_p95']:.4g} "
            f"{unit['q']}, diverged {c['diverged_fraction']:.1%}, saturated "
            f"{c['saturated_fraction']:.1%} of runs ({c['saturated_periods_median']:.2%} of "
            f"periods, median; p95 {c['saturated_periods_p95']:.2%})"
        )
    for name, p in summary.get("p_beats_dob", {}).items():
        lo, hi = summary["p_beats_dob_ci95"][name]
        print(f"P({name} beats dob) = {p:.3f} (95% CI {lo:.3f}..{hi:.3f})")
    if summary["p_proposed_beats_dob"] is not None and "proposed" not in summary.get(
        "p_beats_dob", {}
    ):
        lo, hi = summary["p_proposed_beats_dob_ci95"]
        print(
            f"P(proposed beats DOB) = {summary['p_proposed_beats_dob']:.3f} "
            f"(95% CI {lo:.3f}..{hi:.3f}) over {summary['n_samples']} samples"
        )
    print(f"wrote {out / 'samples.csv'}, {out / 'summary.json'}, {out / 'sweep.png'}")
    return 0


def _plant(args, d):
    """The params dict of the joint to sweep: ``--params``, CONTROLLER.json itself if it is a
    params file, its ``"plant"`` block, or None (the built-in joint)."""
    if args.params:
        return load_params(args.params, "--params")

    if kind_of(d) == "params":
        return d
    if isinstance(d, dict) and isinstance(d.get("plant"), dict):
        return d["plant"]
    return None


def _baseline_file(path) -> dict:
    """``{kind: (controller, gains)}`` of a ``--baseline`` file (its own controller's kind)."""

    d = _read_json(path, "--baseline")
    with reading("--baseline", d):
        g = controller_from_json(d)
    kind = (d.get("controller") or {}).get("kind") if isinstance(d, dict) else None
    if kind not in ("pd", "dob"):
        raise SpecError(
            message(
                "--baseline",
                "a PD or DOB controller file (`fricjax tune --kind pd`)",
                f"{path} holding {kind!r}",
                "pass the proposed controller as CONTROLLER.json",
            )
        )
    return {kind: (controller_for(g), g)}


def _user_joint(args, d, plant):
    """``(controllers, spec, run_sweep kwargs, units)`` for the identified joint ``plant``."""

    with reading("PARAMS", plant):
        dspec, _ = resolve_drive(args, plant)
        joint = joint_from_params(plant, dspec)
        base, r = scaled_baselines(joint)
        if d is plant:  # a params file: Table II's gains scaled to its inertia
            fuzzy = params_from_json(plant)[0]
            ff = design_template("fuzzy_ff", joint, fuzzy)  # the identified model fed forward
            controllers = {
                **base,
                "proposed": (proposed(), with_load(scaled_proposed(fuzzy, r), joint.load)),
                "fuzzy_ff": (controller_for(ff), ff),
            }
        else:
            with reading("CONTROLLER.json", d):
                controllers = controllers_from_json(d, joint)
            own = (d.get("controller") or {}).get("kind")  # the file's own controller stays
            for k in ("pd", "dob"):
                if k not in d and k != own:
                    controllers[k] = base[k]  # the baselines scaled to the identified joint
    if args.spec:
        sd = _read_json(args.spec, "--spec")
        with reading("--spec", sd):
            spec = sw.spec_from_json(sd)
    else:
        spec = identified_spec(plant)
    ref, _ = resolve_reference(args, plant, dspec.dt, args.duration)
    extra = {"joint": joint, "dt": dspec.dt}
    if ref is not None:
        extra["reference"] = ref
    else:
        extra["duration"] = args.duration
    return controllers, spec, extra, units(dspec.kind)


#: Parameters of a compliant transmission: not perturbed on a joint a rigid ``--drive`` made rigid.
TRANSMISSION_PARAMETERS = ("link_inertia", "stiffness", "gear_damping")


def _default_spec(joint):
    """:func:`fricjax.sweep.default_spec` over what ``joint`` has (no transmission parameters
    on a rigid joint)."""

    spec = sw.default_spec()
    if joint.transmission is not None:
        return spec
    return Spec({k: v for k, v in spec.parameters.items() if k not in TRANSMISSION_PARAMETERS})


def _builtin_joint(args):
    """``(joint, run_sweep kwargs, units)`` for the built-in joint: ``--drive`` applied to it and
    ``--reference`` read on its rate, as ``tune`` does (without them: today's joint and the
    paper reference over ``--duration``)."""

    dspec, _ = resolve_drive(args, None)
    joint = apply_drive(paper_joint(), dspec) if args.drive else paper_joint()
    extra = {"dt": dspec.dt}
    if args.drive or args.reference:
        extra["joint"] = joint
    ref, _ = resolve_reference(args, None, dspec.dt, args.duration)
    if ref is not None:
        extra["reference"] = ref
    else:
        extra["duration"] = args.duration
    return joint, extra, units(dspec.kind)


def _add_saturated_periods(result, summary: dict) -> None:
    """Add per controller the median and 95th percentile over the runs of the fraction of
    periods with ``|tau_cmd|`` above the limit (``saturated_fraction`` counts runs with any) to
    ``summary``."""

    sat = np.asarray(result.metrics.saturated_fraction, float)
    for k, name in enumerate(result.controllers):
        col = sat[:, k]
        summary["controllers"][name]["saturated_periods_median"] = float(np.median(col))
        summary["controllers"][name]["saturated_periods_p95"] = float(np.percentile(col, 95))
