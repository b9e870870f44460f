"""The design chain behind ``fricjax design``: every controller kind synthesized, tuned robustly
and certified under the same rules, then scored together on one held-out sweep (layer 1: it
drives :mod:`fricjax.tune` and :mod:`fricjax.sweep`).

The rules, the same for every kind (:class:`Rules`): the joint's one uncertainty box
(:func:`fricjax.uncertainty.uncertainty_box`), the chatter bound its drive sets
(:func:`fricjax.metrics.drive_chatter_bound`; the built-in joint: its default bound), one
reference (the log's ``q_ref`` cut to ``duration``), the same training plants (the nominal joint
and ``plants - 1`` draws of the identified spec at seed 0) and the same tuning wall time per kind
(``budget / len(kinds)``; the trust region stops after the iteration that spends it).

Stages (:func:`run_chain`; ``design.json`` is rewritten atomically after each, so an
interrupted run keeps what is done):

1. per kind, the sampled synthesis (:func:`synthesize_file`, what ``fricjax synthesize``
   writes, less the common-P next-best search: ``controller-KIND.json``); an infeasible one is
   recorded with its binding constraint and the nearest feasible request
   (:func:`fricjax.design.nearest.nearest_feasible`), not tuned;
2. per kind, robust tuning from the synthesized gains (:func:`tune_kind`: one
   :func:`fricjax.tune.tune` problem as ``fricjax tune PARAMS --start controller-KIND.json``
   builds it, stopped when the kind's share of the budget is spent), ``tuned-KIND.json``, and
   the tuned gains' sampled certificate (:func:`fricjax.design.lmi_sampled.certify_gains`) in
   ``certified-KIND.json`` (a controller file: :func:`fricjax.plainjson.verify_sampled` checks
   it with numpy; ``replay``, ``export-c`` and ``sweep`` take it);
3. one held-out sweep of every certified controller together (:func:`heldout`:
   :func:`fricjax.sweep.run_sweep` on ``samples`` joints of the identified spec at ``seed``,
   disjoint from the training draws), the ranking by held-out median RMS;
4. what limits the error (:func:`limits`): the best controller re-simulated on the nominal
   joint with friction, the chatter sources (effort noise and encoder quantization) and the
   velocity filter each switched off in turn.

``fricjax.app.design_cli`` writes ``report.md`` and ``ecdf.png`` from the result
(:mod:`fricjax.design_report`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import jax
import numpy as np

from fricjax import formats
from fricjax import sweep as sw
from fricjax.controllers.serialize import controller_for, gains_from_dict
from fricjax.design.lmi_sampled import certify_gains
from fricjax.design.nearest import nearest_feasible
from fricjax.design.synthesize import (
    sampled_template,
    sampled_to_json,
    synthesize_sampled_controller,
)
from fricjax.friction import StribeckParams
from fricjax.metrics import default_chatter_bound, drive_chatter_bound
from fricjax.simulate import rms_error, simulate
from fricjax.sweep.specs import Spec, identified_spec
from fricjax.tune import TuneSettings, build_problem, tune, tuned_to_json
from fricjax.tune.tuner import leave_out_nodes
from fricjax.uncertainty import joint_box
from fricjax.user_joint import design_template, identified_nodes, plant_block

#: The kinds ``fricjax design`` runs by default: both baselines, the paper's controller and
#: the fuzzy feed-forward.
DEFAULT_KINDS = ("pd", "dob", "proposed", "fuzzy_ff")
#: The least relative drop of the RMS [-] that names a limit (:func:`limits`).
LIMIT_DROP = 0.05
#: Sweep parameters of a compliant transmission (left out of the spec of a rigid joint).
TRANSMISSION_PARAMETERS = ("link_inertia", "stiffness", "gear_damping")


class Settings(NamedTuple):
    """How much work the chain does (recorded in design.json)."""

    budget: float = 240.0  # wall time of the tunings, split evenly over the kinds [s]
    plants: int = 8  # training plants per kind (the nominal one included)
    steps: int = 40  # trust-region iterations at most (the budget usually stops it first)
    method: str = "best"  # fricjax.tune.tune's method
    evaluations: int = 150  # evaluations of nelder-mead / cma per kind
    samples: int = 200  # held-out joints
    seed: int = 7  # held-out sweep seed (the training plants are drawn at seed 0)
    box_width: float = 0.2  # stated half-width where identify bounded nothing [-]


class Rules(NamedTuple):
    """The joint and the rules every kind is designed under (module docstring)."""

    joint: Any  # the nominal plant (identified mechanics and friction with the drive)
    fuzzy: Any  # the identified fuzzy model (None: the built-in joint's presets)
    params: dict | None  # the params dict (None: the built-in joint)
    drive: Any  # the fricjax.drivespec.DriveSpec
    reference: Any  # the one reference of synthesis, tuning and sweep
    reference_source: str
    name: str  # the joint's name in the files
    box: dict  # the sampled box, name -> relative half-width
    chatter_bound: float  # [N m or N]
    width: float = 0.2  # the stated half-width the box was made with [-]
    nodes: tuple | None = None  # the certificate's nodes (identified; None: the kind's own)
    # a DOB's observer_ff ("measured", "reference"; None: the template's)
    observer_ff: str | None = None


def make_rules(joint, fuzzy, params, drive, reference, source, name, width=0.2) -> Rules:
    """:class:`Rules` of a joint: its uncertainty box at ``width`` (identified where identify
    bounded a parameter) and its drive's chatter bound on ``reference`` (the built-in joint:
    :func:`fricjax.metrics.default_chatter_bound`); on an identified joint every kind's
    certificate covers the identified nodes (:func:`fricjax.user_joint.identified_nodes`)."""
    box = joint_box(params, width)
    if params is not None:
        bound = drive_chatter_bound(joint, reference, dt=drive.dt)
    else:
        bound = default_chatter_bound(joint, reference)
    nodes = identified_nodes(params) if params is not None else None
    return Rules(joint, fuzzy, params, drive, reference, source, name, box, float(bound),
                 float(width), nodes)  # fmt: skip


def template(kind: str, rules: Rules):
    """The gains the synthesis holds (all but ``K``) for ``kind``, as ``fricjax synthesize``:
    :func:`fricjax.user_joint.design_template` on an identified joint, else the kind's preset
    (:func:`fricjax.design.synthesize.sampled_template`)."""
    g = (
        sampled_template(kind, rules.joint)
        if rules.params is None
        else design_template(kind, rules.joint, rules.fuzzy)
    )
    if kind == "dob" and rules.observer_ff is not None:
        g = g._replace(observer_ff=float(rules.observer_ff == "reference"))
    return g


def synthesize_file(kind: str, rules: Rules, *, common: bool = False, steps: int = 3,
                    next_best: bool = True):  # fmt: skip
    """``(controller.json dict, result, report)``: the sampled synthesis of ``kind`` under
    ``rules`` (:func:`fricjax.design.synthesize.synthesize_sampled_controller`) as ``fricjax
    synthesize`` writes it; an infeasible request carries ``nearest_feasible`` (the least chatter
    bound, the largest box width, the nodes left out; ``steps`` bisections). Without
    ``next_best`` the search for the largest node set and box with a common ``P``
    (``sampled.common_next_best``, two thirds of a synthesis' time on EMPS) is left out."""
    g0 = template(kind, rules)
    res, gs, report = synthesize_sampled_controller(
        rules.joint,
        kind=kind,
        box=rules.box,
        chatter_bound=rules.chatter_bound,
        reference=rules.reference,
        template=g0,
        dt=rules.drive.dt,
        common=common,
        nodes=rules.nodes,
    )
    out = sampled_to_json(res, gs, report, kind=kind, joint_name=rules.name, box=rules.box,
                          joint=rules.joint if next_best else None)  # fmt: skip
    if res.status != "optimal":  # the nearest request that has an answer (docs/lmi.md)
        out["nearest_feasible"] = nearest_feasible(
            kind,
            g0,
            rules.joint,
            rules.box,
            dt=rules.drive.dt,
            chatter_bound=report["chatter_bound"],
            steps=steps,
            binding=res.binding,
            width=rules.width,
            nodes=rules.nodes,
            box_of=lambda w: joint_box(rules.params, w),
        )
    if rules.params is not None:
        out["plant"] = plant_block(rules.params, rules.drive)
    return out, res, report


def tune_kind(start, rules: Rules, settings: Settings, left_out=(), deadline=None):
    """``(TuneResult, Problem)``: ``start`` (synthesized gains) tuned robustly by
    :func:`fricjax.tune.tune` (``settings.method``) on the nominal joint and ``plants - 1``
    draws of the identified spec (the built-in joint: every parameter +-20 %), the reference
    and chatter bound of ``rules``, every accepted iterate frozen-vertex stable on the sampled
    loop over ``rules.box`` (the nodes ``left_out`` by the synthesis left out too). ``best``
    spends the time to ``deadline`` (``time.perf_counter()``; None: the default kinds' even
    share of ``settings.budget``), the trust region stops after the iteration that passes it."""
    spec = identified_spec(rules.params) if rules.params is not None else None
    prob = build_problem(
        [rules.joint],
        start=[start],
        reference=rules.reference,
        plants=settings.plants,
        plant_spec=[spec],  # one per joint (a Spec is a tuple itself)
        chatter_bound=[rules.chatter_bound],
        certificate="sampled",
        box=rules.box,
        settings=TuneSettings(steps=settings.steps),
        nodes=[rules.nodes],
    )
    leave_out_nodes(prob, set(left_out))
    if settings.method == "trust-region":
        stop = None if deadline is None else (lambda: time.perf_counter() > deadline)
        res = tune(prob, "trust-region", stop=stop)
    elif settings.method == "best":
        now = time.perf_counter()
        end = now + settings.budget / len(DEFAULT_KINDS) if deadline is None else deadline
        res = tune(prob, "best", seconds=max(end - now, 1.0))
    else:
        res = tune(prob, settings.method, budget=settings.evaluations)
    return (res[0] if isinstance(res, list) else res), prob


def certified_file(kind: str, gains, rules: Rules, excluded, tuned: dict) -> dict:
    """The controller.json of tuned ``gains``: their sampled certificate over ``rules.box``
    with the nodes ``excluded`` left out (:func:`fricjax.design.lmi_sampled.certify_gains`;
    with a common ``P`` where one exists), ``tuned`` (the tuning's figures) and the plant."""
    res = certify_gains(kind, gains, rules.joint, rules.box, dt=rules.drive.dt, exclude=excluded,
                        nodes=rules.nodes)  # fmt: skip
    ok = res.status == "optimal"
    out = sampled_to_json(res, gains if ok else None, {"tuned": tuned}, kind=kind,
                          joint_name=rules.name, box=rules.box)  # fmt: skip
    if rules.params is not None:
        out["plant"] = plant_block(rules.params, rules.drive)
    return out


def certificate_summary(d: dict) -> dict:
    """What a controller file's ``sampled`` block proves: ``kind`` ("common P" or
    "frozen-vertex stability", None without a certificate), the largest vertex spectral radius,
    the vertex count and the nodes left out."""
    smp = d.get("sampled") or {}
    verts = smp.get("vertices") or []
    P = smp.get("P") if isinstance(smp.get("P"), dict) else {}
    kind = None
    if verts and d.get("status") == "optimal":
        kind = "common P" if P.get("common") is not None else "frozen-vertex stability"
    rho = smp.get("rho_max")
    left = (smp.get("info") or {}).get("unstabilizable_nodes") or {}
    return {
        "kind": kind,
        "largest_vertex_radius": None if rho is None else float(rho),
        "n_vertices": len(verts),
        "nodes": sorted({float(v["node"]) for v in verts}),
        "excluded_nodes": sorted(float(v) for v in left),
    }


def heldout_spec(rules: Rules):
    """The held-out sweep's spec: the identified spec of the params, else the default +-20 %
    spec over what the built-in joint has."""
    if rules.params is not None:
        return identified_spec(rules.params)
    spec = sw.default_spec()
    if rules.joint.transmission is not None:
        return spec
    return Spec({k: v for k, v in spec.parameters.items() if k not in TRANSMISSION_PARAMETERS})


def heldout(gains: dict, rules: Rules, settings: Settings):
    """``(SweepResult, summary)``: one sweep of every ``{kind: gains}`` together on
    ``settings.samples`` held-out joints (seed ``settings.seed``) over ``rules.reference``,
    summarized under ``rules.chatter_bound`` (:func:`fricjax.sweep.summarize`)."""
    ctrls = {k: (controller_for(g), g) for k, g in gains.items()}
    res = sw.run_sweep(ctrls, settings.samples, heldout_spec(rules), seed=settings.seed,
                       joint=rules.joint, reference=rules.reference, dt=rules.drive.dt,
                       progress=False)  # fmt: skip
    summary = sw.summarize(res, chatter_bound=rules.chatter_bound)
    sat = np.asarray(res.metrics.saturated_fraction, float)
    for k, name in enumerate(res.controllers):
        summary["controllers"][name]["saturated_periods_median"] = float(np.median(sat[:, k]))
    return res, summary


def kind_figures(c: dict, bound: float) -> dict:
    """One kind's held-out figures from its sweep summary entry ``c``: median / p95 RMS, the
    chatter margin ``bound / p95 chatter`` (> 1: the bound holds on 95 % of the joints), the
    share over the bound, the saturated share (runs with any saturated period) and the
    diverged share."""
    p95 = float(c["chatter_p95"])
    return {
        "rms_median": c["rms_median"],
        "rms_p95": c["rms_p95"],
        "chatter_p95": p95,
        "chatter_margin": bound / p95 if p95 > 0 else math.inf,
        "chatter_over_bound": c["chatter_over_bound"],
        "saturated_fraction": c["saturated_fraction"],
        "saturated_periods_median": c.get("saturated_periods_median"),
        "diverged_fraction": c["diverged_fraction"],
    }


def _without_friction_model(gains):
    """``gains`` told the plant has no friction: the friction parts of the feed-forward and of
    the DOB's nominal model set to 0 (``ff_viscous``, ``fv``; the fuzzy feed-forward's scale
    ``theta`` and its adaptation ``gamma``); the paper's observer estimates friction online and
    is left as it is."""
    rep = {f: 0.0 for f in ("ff_viscous", "fv", "theta", "gamma") if f in gains._fields}
    return gains._replace(**rep)


def limits(gains, rules: Rules, key: int = 0) -> dict:
    """What limits the error of ``gains`` on the nominal joint of ``rules`` over its reference
    (noise key ``key``): the RMS [rad or m] as it is, and with each of friction (the plant's
    friction removed and the controller's friction feed-forward with it,
    :func:`_without_friction_model`), the chatter sources (effort noise 0 and an exact encoder)
    and the velocity filter (infinite cut-off) switched off alone; ``ratio`` = RMS off / RMS as
    is. ``limit`` is the switch with the smallest ratio (the largest drop), None when no switch
    lowers the RMS by :data:`LIMIT_DROP` or more."""
    j = rules.joint
    # levels of 1e-12 (not 0: a friction model needs a positive level), no viscous term
    none = StribeckParams.symmetric(1e-12, 1e-12, 0.1, 2.0, 0.0)
    cases = {
        "friction": (
            j._replace(friction=none, ripple_amplitude=0.0),
            _without_friction_model(gains),
        ),
        "chatter": (
            j._replace(torque_noise=0.0, sensor=j.sensor._replace(counts_per_rev=math.inf)),
            gains,
        ),
        "filter": (j._replace(sensor=j.sensor._replace(velocity_cutoff=math.inf)), gains),
    }
    k = jax.random.PRNGKey(key)

    def rms(joint, g):
        tr = simulate(joint, controller_for(g), g, rules.reference, dt=rules.drive.dt, key=k)
        return float(rms_error(tr)) if not bool(tr.status.diverged) else math.inf

    base = rms(j, gains)
    out = {"rms": base, "switched_off": {}}
    for name, (joint, g) in cases.items():
        r = rms(joint, g)
        out["switched_off"][name] = {"rms": r, "ratio": r / base if base > 0 else math.nan}
    least = min(out["switched_off"], key=lambda n: out["switched_off"][n]["ratio"])
    # a drop under LIMIT_DROP of the RMS is no limit: none of the three then limits the error
    out["limit"] = least if out["switched_off"][least]["ratio"] < 1 - LIMIT_DROP else None
    return out


def _save(path: Path, d: dict) -> None:
    formats.write("design", path, d)


def _synth_stage(kind, rules, out, entry, log):
    """Stage 1 of one kind: synthesize, write ``controller-KIND.json``, record it in
    ``entry``; returns the synthesized gains (None when infeasible)."""
    t = time.perf_counter()
    d, res, _ = synthesize_file(kind, rules, next_best=False)
    path = out / f"controller-{kind}.json"
    formats.write("controller", path, d)
    entry["controller"] = path.name
    entry["synthesis"] = {"status": res.status, "binding": res.binding,
                          "seconds": time.perf_counter() - t,
                          "certificate": certificate_summary(d)}  # fmt: skip
    if res.status != "optimal":
        entry["status"] = "infeasible"
        entry["reason"] = res.binding or res.status
        entry["nearest_feasible"] = d.get("nearest_feasible")
        log(f"{kind}: synthesis infeasible ({entry['reason']}); nearest feasible recorded")
        return None, {}
    entry["status"] = "synthesized"
    log(f"{kind}: synthesized in {entry['synthesis']['seconds']:.0f} s -> {path.name}")
    left = (d["sampled"].get("info") or {}).get("unstabilizable_nodes") or {}
    return gains_from_dict(d["controller"]), left


def _tune_stage(kind, start, left, rules, settings, out, entry, deadline, log):
    """Stage 2 of one kind: tune, write ``tuned-KIND.json`` and ``certified-KIND.json``;
    returns the certified gains (None when the tuned gains fail their certificate)."""
    t = time.perf_counter()
    res, prob = tune_kind(start, rules, settings, left_out=[float(v) for v in left],
                          deadline=deadline)  # fmt: skip
    tj = tuned_to_json(res, prob)
    if rules.params is not None:
        tj["plant"] = plant_block(rules.params, rules.drive)
    formats.write("tuned", out / f"tuned-{kind}.json", tj)
    cert = prob.certifier[0] if isinstance(prob.certifier, list | tuple) else prob.certifier
    stopped = res.stopped  # the trust region's "interrupted" is the stop at the deadline here
    if stopped.startswith("interrupted"):
        stopped = "the kind's share of the budget spent" + stopped[len("interrupted") :]
    figs = {"rms_initial": res.rms_initial, "rms_final": res.rms_final,
            "cost_initial": res.cost_initial, "cost_final": res.cost_final, "method": res.method,
            "accepted": len(res.history), "stopped": stopped,
            "seconds": time.perf_counter() - t}  # fmt: skip
    cd = certified_file(kind, res.gains, rules, sorted(cert.excluded), figs)
    formats.write("controller", out / f"certified-{kind}.json", cd)
    entry.update(tuned=f"tuned-{kind}.json", certified=f"certified-{kind}.json", tune=figs,
                 certificate=certificate_summary(cd))  # fmt: skip
    log(f"{kind}: tuned {res.rms_initial:.4g} -> {res.rms_final:.4g} (training mean) in "
        f"{figs['seconds']:.0f} s, {entry['certificate']['kind'] or 'NOT certified'}")  # fmt: skip
    if cd.get("status") != "optimal":
        entry["status"], entry["reason"] = "not_certified", cd["sampled"].get("binding")
        return None
    entry["status"] = "tuned"
    return res.gains


def run_chain(rules: Rules, kinds, out_dir, settings: Settings | None = None,
              log: Callable[[str], None] = print) -> dict:  # fmt: skip
    """Run the chain (module docstring) for ``kinds`` under ``rules``, writing its files into
    ``out_dir``; returns design.json's dict (also written there after every stage)."""
    settings = Settings() if settings is None else settings
    out = Path(out_dir)
    path = out / "design.json"
    share = settings.budget / max(len(kinds), 1)
    d = {
        "joint": rules.name,
        "kind_of_joint": rules.drive.kind,
        "rules": {
            "chatter_bound": rules.chatter_bound,
            "box": rules.box,
            "reference": rules.reference_source,
            "reference_duration": float(rules.reference.t[-1] - rules.reference.t[0]),
            "dt": rules.drive.dt,
        },  # fmt: skip
        "settings": {**settings._asdict(), "seconds_per_kind": share},
        "kinds": {k: {"status": "pending"} for k in kinds},
        "stages": [],
    }
    t0 = time.perf_counter()
    tuned = {}
    for kind in kinds:
        entry = d["kinds"][kind]
        start, left = _synth_stage(kind, rules, out, entry, log)
        d["stages"].append(f"synthesize {kind}")
        _save(path, d)
        if start is None:
            continue
        deadline = time.perf_counter() + share  # the kind's tuning time, the same for each
        g = _tune_stage(kind, start, left, rules, settings, out, entry, deadline, log)
        d["stages"].append(f"tune {kind}")
        _save(path, d)
        if g is not None:
            tuned[kind] = g
    if tuned:
        _score(d, tuned, rules, settings, log)
        d["stages"].append("heldout sweep")
        _save(path, d)
        best = d["ranking"][0]
        d["limits"] = {"controller": best, **limits(tuned[best], rules)}
        d["stages"].append("limits")
    d["seconds"] = time.perf_counter() - t0
    _save(path, d)
    return d


def _score(d: dict, tuned: dict, rules: Rules, settings: Settings, log) -> None:
    """Stage 3: the held-out sweep, each kind's figures, the ranking and P(best beats DOB)."""
    t = time.perf_counter()
    res, summary = heldout(tuned, rules, settings)
    for kind in tuned:
        d["kinds"][kind]["heldout"] = kind_figures(summary["controllers"][kind],
                                                    rules.chatter_bound)  # fmt: skip
    ranking = sorted(tuned, key=lambda k: d["kinds"][k]["heldout"]["rms_median"])
    d["ranking"] = ranking
    d["heldout"] = {"n_samples": summary["n_samples"], "seed": summary["seed"],
                    "spec": summary["spec"], "seconds": time.perf_counter() - t,
                    "rms": {k: np.asarray(res.metrics.rms[:, j]).tolist()
                            for j, k in enumerate(res.controllers)}}  # fmt: skip
    best = ranking[0]
    p = ci = None
    if "dob" in tuned and best != "dob":
        p, ci = sw.p_beats(res, best, "dob")
    d["p_best_beats_dob"] = p
    d["p_best_beats_dob_ci95"] = None if ci is None else list(ci)
    d["p_beats_dob"] = summary.get("p_beats_dob", {})
    d["p_beats_dob_ci95"] = summary.get("p_beats_dob_ci95", {})
    log(f"held-out sweep of {len(tuned)} controllers on {summary['n_samples']} joints in "
        f"{d['heldout']['seconds']:.0f} s; best {best}")  # fmt: skip


def gains_of(entry: dict, out_dir):
    """The certified gains of one design.json kind entry (its ``certified`` file)."""
    d = formats.read("controller", Path(out_dir) / entry["certified"])
    return gains_from_dict(d["controller"])


__all__ = [
    "DEFAULT_KINDS",
    "Rules",
    "Settings",
    "certificate_summary",
    "certified_file",
    "gains_of",
    "heldout",
    "kind_figures",
    "limits",
    "make_rules",
    "run_chain",
    "synthesize_file",
    "template",
    "tune_kind",
]
