"""``fricjax design [PARAMS.json] --out DIR``: the answer in one command (``design_chain``).

For every kind of ``--kinds`` under the same rules (the joint's uncertainty box, the chatter
bound its drive sets, one reference, the same training plants and time): the sampled synthesis,
robust tuning from it, the tuned gains' certificate; then one held-out sweep of every certified
controller together, the ranking, and what limits the error on this joint. Writes into DIR
``design.json`` (rewritten after every stage: Ctrl-C keeps what is done), ``report.md``,
``ecdf.png`` and per kind ``controller-KIND.json`` (as ``fricjax synthesize`` writes it),
``tuned-KIND.json`` (as ``fricjax tune``) and ``certified-KIND.json`` (the tuned gains with their
certificate, for ``replay``, ``export-c`` and ``sweep``).
"""

from __future__ import annotations

import argparse
import sys

from fricjax import design_chain as dc
from fricjax.app.cliargs import input_file, number, output_dir
from fricjax.app.drive_cli import add_drive_args, resolve_drive, resolve_reference
from fricjax.app.tune_cli import _check_rate
from fricjax.app.user_joint import load_joint
from fricjax.controllers import registry
from fricjax.design_report import write_report
from fricjax.drivespec import apply_drive, units
from fricjax.errors import ParameterError, message
from fricjax.formats import read_json
from fricjax.io import check_outputs
from fricjax.params import load_params
from fricjax.plant import paper_joint
from fricjax.reference import paper_reference
from fricjax.tune.api import METHODS


def _kinds(text: str) -> tuple:
    """``--kinds pd,dob`` -> ``("pd", "dob")``; a kind the chain cannot synthesize and tune is
    a usage error (exit 2)."""
    names = tuple(dict.fromkeys(k.strip() for k in str(text).split(",") if k.strip()))
    ok = [k for k in registry.Names("lti", "preset") if k in registry.Names("tuned", "preset")]
    bad = [k for k in names if k not in ok]
    if not names or bad:
        raise argparse.ArgumentTypeError(
            f"expected kinds from {','.join(ok)}, comma-separated, got {text!r}"
            + (f" ({', '.join(bad)} unknown)" if bad else "")
        )
    return names


def register(subparsers) -> None:
    """Add the ``design`` subcommand to ``subparsers``."""
    p = subparsers.add_parser(
        "design",
        help="every controller kind synthesized, tuned robustly and certified under the same "
        "rules, ranked on one held-out sweep: design.json and report.md",
        description=__doc__.splitlines()[0],
    )
    p.add_argument(
        "params",
        nargs="?",
        type=input_file,
        help="PARAMS.json from `fricjax identify` (default: the built-in joint)",
    )
    p.add_argument("--out", type=output_dir, default="design", help="output folder")
    p.add_argument(
        "--kinds",
        type=_kinds,
        default=dc.DEFAULT_KINDS,
        help=f"controller kinds, comma-separated (default {','.join(dc.DEFAULT_KINDS)})",
    )
    p.add_argument(
        "--budget",
        type=number(gt=0, le=86400, unit="s", example=360),
        default=dc.Settings().budget,
        help="wall seconds of tuning, split evenly over the kinds: each kind's tuning stops "
        f"after the iteration that spends its share (default {dc.Settings().budget:g}; the "
        "syntheses, the held-out sweep and the report come on top)",
    )
    p.add_argument(
        "--method",
        choices=METHODS,
        default=dc.Settings().method,
        help="tuning method of fricjax.tune.tune (default best: the trust region, CMA-ES and "
        "Nelder-Mead race in each kind's share of --budget, the lowest certified cost wins; "
        "trust-region stops at that share too; nelder-mead and cma run 150 evaluations per "
        "kind instead of the budget)",
    )
    p.add_argument(
        "--plants",
        type=number(ge=1, integer=True, example=8),
        default=8,
        help="training plants per kind: the nominal one and N-1 drawn from what was "
        "identified (default 8)",
    )
    p.add_argument(
        "--samples",
        type=number(ge=1, le=100000, integer=True, example=200),
        default=200,
        help="held-out joints of the sweep (default 200)",
    )
    p.add_argument(
        "--seed",
        type=number(ge=1, integer=True, example=7),
        default=7,
        help="held-out sweep seed (default 7; the training plants use seed 0)",
    )
    p.add_argument(
        "--duration",
        type=number(gt=0, le=3600, unit="s", example=10),
        default=10.0,
        help="reference length of synthesis, tuning and sweep [s] (default 10)",
    )
    p.add_argument(
        "--box-width",
        type=number(ge=0, lt=1, example=0.2),
        default=0.2,
        help="half-width of the uncertainty box where identify bounded nothing",
    )
    add_drive_args(p)
    p.set_defaults(func=run)


def _check_fuzzy(path, kinds) -> None:
    """``--kinds fuzzy_ff`` needs the params file's identified fuzzy model: one line naming
    the field before any work."""
    if path is None or "fuzzy_ff" not in kinds:
        return
    d = read_json(path, "PARAMS")
    if not isinstance(d, dict) or not isinstance(d.get("fuzzy"), dict):
        raise ParameterError(
            message(
                "PARAMS.fuzzy",
                "the identified fuzzy model (nodes, alpha, sigma0, d0) that fuzzy_ff feeds forward",
                "missing",
                "re-run fricjax identify, or drop fuzzy_ff from --kinds",
            )
        )


def _rules(args):
    """The joint, drive and reference of the flags as :class:`fricjax.design_chain.Rules`."""
    pd_ = load_params(args.params, "PARAMS") if args.params else None
    spec, _ = resolve_drive(args, pd_)
    _check_rate(spec)
    if pd_ is not None:
        joint, fuzzy = load_joint(pd_, args)
        name = str(args.params)
    else:
        joint = apply_drive(paper_joint(), spec) if args.drive else paper_joint()
        fuzzy, name = None, "paper_joint"
    ref, src = resolve_reference(args, pd_, spec.dt, args.duration)
    if ref is None:
        ref = paper_reference(duration=args.duration)
    return dc.make_rules(joint, fuzzy, pd_, spec, ref, src, name, width=args.box_width)


def run(args) -> int:
    """Run the chain and write its files; 0 when at least one controller is ranked, else 3."""
    kinds = tuple(args.kinds)
    _check_fuzzy(args.params, kinds)
    names = ["design.json", "report.md", "ecdf.png"]
    names += [f"{s}-{k}.json" for k in kinds for s in ("controller", "tuned", "certified")]
    check_outputs(args.out, names)
    rules = _rules(args)
    u = units(rules.drive.kind)
    settings = dc.Settings(
        budget=float(args.budget),
        plants=args.plants,
        method=args.method,
        samples=args.samples,
        seed=args.seed,
        box_width=args.box_width,
    )

    def log(text: str) -> None:
        print(f"fricjax design: {text}", file=sys.stderr, flush=True)

    log(
        f"{len(kinds)} kinds ({', '.join(kinds)}), chatter bound {rules.chatter_bound:.3g} "
        f"{u['effort']}, reference {rules.reference_source}, "
        f"{settings.budget / len(kinds):.0f} s each"
    )
    d = dc.run_chain(rules, kinds, args.out, settings, log=log)
    report = write_report(d, args.out)
    for i, k in enumerate(d.get("ranking", []), 1):
        h = d["kinds"][k]["heldout"]
        print(
            f"{i}. {k:>9}: held-out RMS median {h['rms_median']:.4g} {u['q']}, p95 "
            f"{h['rms_p95']:.4g} {u['q']}, chatter margin {h['chatter_margin']:.3g}, "
            f"{d['kinds'][k]['certificate']['kind']}"
        )
    for k, e in d["kinds"].items():
        if k not in d.get("ranking", []):
            print(f"   {k:>9}: not ranked ({e['status']}: {e.get('reason', '')})")
    if d.get("p_best_beats_dob") is not None:
        lo, hi = d["p_best_beats_dob_ci95"]
        print(
            f"P({d['ranking'][0]} beats dob) = {d['p_best_beats_dob']:.3f} "
            f"(95% CI {lo:.3f}..{hi:.3f})"
        )
    if d.get("limits"):
        lim = d["limits"]["limit"]
        print(f"what limits the error: {lim or 'none of friction, chatter sources, filter alone'}")
    print(f"wrote {args.out}/design.json, {report} in {d['seconds']:.0f} s")
    return 0 if d.get("ranking") else 3
