"""``fricjax synthesize [PARAMS.json] --out controller.json``: the paper's outer loop by LMIs.

Builds the vertices of the loop the code runs (:mod:`fricjax.design.loop_model`, docs/lmi_model.md)
from identified parameters (as written by ``fricjax identify``) or the built-in joint, solves
the polytopic H-infinity problem (:func:`fricjax.design.lmi.synthesize`) and writes
``controller.json``:
the certificate of :func:`fricjax.design.lmi.controller_json` (``K``, ``P``, ``gamma``, ``status``,
``vertices``) plus ``"controller"``, the gains of the proposed controller with the synthesized
``K`` (``k_z, k_p, k_d``), so that other commands rebuild it with :func:`controller_from_json`.
"""

from __future__ import annotations

import json
import math

import numpy as np

from fricjax import formats
from fricjax.controllers import registry
from fricjax.controllers.fuzzy_observer import fuzzy_from_dict
from fricjax.controllers.presets import nominal_of, table2_proposed
from fricjax.controllers.serialize import controller_for, gains_from_dict, gains_to_dict
from fricjax.design.lmi import controller_json, synthesize
from fricjax.design.lmi_sampled import synthesize_best, synthesize_search
from fricjax.design.loop_model import gains_from_state_feedback, loop_vertices
from fricjax.design.sampled_certificate import common_next_best, require_certificate
from fricjax.design.sampled_json import sampled_json
from fricjax.errors import DataError, ParameterError, message
from fricjax.io import reading, to_jsonable
from fricjax.metrics import default_chatter_bound, score
from fricjax.plainjson import bind
from fricjax.plant import paper_joint, total_inertia
from fricjax.reference import paper_reference
from fricjax.simulate import simulate
from fricjax.uncertainty import continuous_box, uncertainty_box

#: The outer loop's pole disk [rad/s] (half the Nyquist rate of a 1 kHz loop); the observer's
#: own stiff poles (|alpha_i| up to sigma0 |v_i| / F_i) are integrated exactly and may exceed it.
MAX_POLE = 3000.0


def params_from_json(d: dict):
    """``(fuzzy, inertia, box)`` from an identify PARAMS dict, checked by the params schema
    (:func:`fricjax.formats.read`: the tag, ``inertia`` [kg m^2], ``fuzzy`` {nodes [rad/s],
    alpha [1/s], sigma0 [N m/rad], d0 [N m s/rad]}, ...); ``box`` the absolute half-widths
    ``(dsigma0, dd0)`` of the joint's uncertainty box (:func:`fricjax.uncertainty.uncertainty_box`:
    identified where identify bounded them, else the stated +-20 %)."""

    d = formats.read("params", d, what="PARAMS")
    inertia = float(d["inertia"])
    if not (math.isfinite(inertia) and inertia > 0):
        raise ParameterError(
            message(
                "PARAMS.inertia",
                "a positive inertia in kg m^2",
                inertia,
                "fix the identified inertia",
            )
        )
    fz = fuzzy_from_dict(d["fuzzy"], "PARAMS.fuzzy")
    return fz, inertia, continuous_box(uncertainty_box(d), fz)


def builtin_params():
    """``(fuzzy, inertia, box)`` of :func:`fricjax.plant.paper_joint` (total inertia)."""

    j = paper_joint()
    fz = table2_proposed(j).fuzzy
    return fz, float(total_inertia(j)), continuous_box(uncertainty_box(None), fz)


def synthesize_controller(
    fuzzy,
    inertia,
    box,
    *,
    gamma=None,
    max_pole=None,
    control_weight=0.0,
    friction="exogenous",
    reading="consistent",
    template=None,
):
    """Solve the LMI for the proposed controller on ``fuzzy``; returns ``(result, vertices,
    gains)``, ``gains`` Table II's observer gains with the synthesized ``K`` (or ``template``'s).

    ``max_pole`` defaults to ``max(MAX_POLE, 1.5 max|alpha_i|)``: the disk must hold the
    observer's own stiff poles, which no bounded gain moves.
    """

    g = table2_proposed(fuzzy) if template is None else template._replace(fuzzy=fuzzy)
    amax = float(np.max(np.abs(np.asarray(fuzzy.alpha))))
    mp = max(MAX_POLE, 1.5 * amax) if max_pole is None else float(max_pole)
    V = loop_vertices(
        g,
        inertia,
        box[0],
        box[1],
        reading=reading,
        control_weight=control_weight,
        friction=friction,
    )
    res = synthesize(V, gamma=gamma, max_pole=mp)
    gs = gains_from_state_feedback(g, res.K, reading) if res.verified else None
    return res, V, gs


def controller_to_json(result, vertices, gains, **settings) -> dict:
    """``controller.json``: :func:`fricjax.design.lmi.controller_json` plus ``"controller"``."""

    d = controller_json(result, vertices)
    d["controller"] = None if gains is None else gains_to_dict(gains)
    d["model"] = {
        "state": ["z_hat", "e", "e_dot"],
        "u": "tau*",
        "K_to_gains": "K = (s_z k_z, -k_p, -k_d)",
        **settings,
    }
    return d


def controller_from_json(d: dict):
    """The controller's gains from a ``controller.json`` or ``tuned.json`` dict, or a bare gains
    block, checked by their schemas (:func:`fricjax.formats.read`); raises
    :class:`fricjax.errors.DataError` if the file has none."""

    d = formats.read(("controller", "tuned", "gains"), d, what="controller")
    require_certificate(d, "controller")
    if "controller" in d:
        d = d["controller"]
        if d is None:
            raise DataError(
                message(
                    "controller",
                    "gains of a verified synthesis",
                    None,
                    "the synthesis failed; see its status",
                )
            )
    return gains_from_dict(d)


def sampled_template(kind: str, joint):
    """The gains that fix everything but ``K`` for ``kind`` on ``joint``: the kind's preset
    (:mod:`fricjax.controllers.registry`: Table II's observer (proposed), Table II's DOB
    (nominal model of the joint), Table II's PD, the fuzzy feed-forward on the joint's model);
    each with the acceleration feed-forward of the joint's total inertia (as the fair
    comparison)."""

    return registry.get(kind, "preset", what="kind").preset(nominal_of(joint))


def synthesize_sampled_controller(
    joint=None,
    *,
    kind: str = "proposed",
    box=None,
    chatter_bound: float | None = None,
    calibrate: int = 3,
    reference=None,
    template=None,
    dt: float = 1e-3,
    common: bool = False,
    nodes=None,
):
    """The sampled-data synthesis (:mod:`fricjax.design.lmi_sampled`) on ``joint`` (default
    :func:`fricjax.plant.paper_joint`): the outer loop over ``k_z`` / the DOB cut-off, then
    ``calibrate`` rounds that simulate the nominal joint on ``reference`` (default the paper's)
    and re-synthesize with the synthesis bound moved (secant in log) until the simulated chatter
    is within 3 % of the bound (the prediction holds the noise part only; the reference adds a
    little). The result is the round of least simulated RMS whose chatter is at or under the
    bound. With ``common``, every candidate must carry one Lyapunov matrix for the whole
    polytope (:func:`fricjax.design.lmi_sampled.synthesize_search`). ``nodes`` the operating
    nodes [rad/s] (default the template's fuzzy nodes, else the paper's seven; on an identified
    joint pass its identified nodes). Returns ``(result, gains, report)``; ``report`` has every
    round's figures."""

    joint = paper_joint() if joint is None else joint
    ref = paper_reference() if reference is None else reference
    g0 = sampled_template(kind, joint) if template is None else template
    bound = default_chatter_bound(joint, ref) if chatter_bound is None else float(chatter_bound)
    kw = dict(dt=dt, common=common, nodes=nodes)
    best, _ = synthesize_best(kind, g0, joint, box, chatter_bound=bound, **kw)
    rounds = []
    target = bound
    tried = []  # (synthesis bound, simulated chatter, rms, result)
    for _ in range(calibrate + 1):
        if best.gains is None:
            break
        sc = score(simulate(joint, controller_for(best.gains), best.gains, ref, dt=dt))
        rounds.append(
            {
                "synthesis_bound": target,
                "rms": sc.rms,
                "chatter": sc.chatter,
                "saturated": sc.saturated,
                "diverged": sc.diverged,
                "predicted_chatter": best.predicted_chatter,
            }
        )
        tried.append((target, sc.chatter, sc.rms if not sc.diverged else math.inf, best))
        if abs(sc.chatter / bound - 1) < 0.03 or len(rounds) > calibrate:
            break
        if sc.chatter <= bound and best.predicted_chatter < 0.97 * target:
            break  # the chatter constraint does not bind: another bound gives the same K
        # secant in log(bound) through the last two rounds (first: proportional)
        if len(tried) >= 2 and tried[-1][1] != tried[-2][1]:
            (t1, c1, _, _), (t2, c2, _, _) = tried[-2], tried[-1]
            slope = (math.log(c2) - math.log(c1)) / (math.log(t2) - math.log(t1))
            slope = slope if slope > 0.1 else 1.0
            target = t2 * math.exp((math.log(bound) - math.log(c2)) / slope)
        else:
            target = target * bound / sc.chatter
        nxt = synthesize_search(kind, best.gains, joint, box, chatter_bound=target, **kw)
        if nxt.gains is None:
            break
        best = nxt
    ok = [k for k, t in enumerate(tried) if t[1] <= bound * (1 + 1e-9)]
    chosen = min(ok, key=lambda k: tried[k][2]) if ok else len(tried) - 1
    if tried:
        best = tried[chosen][3]
        if not math.isfinite(tried[chosen][2]):  # every certified K diverges on the joint
            best = best._replace(
                status="infeasible",
                gains=None,
                binding="simulation: the nominal joint diverges under every certified K "
                "(frozen-vertex stability does not cover the loop's nonlinearity)",
            )
    report = {"chatter_bound": bound, "rounds": rounds, "chosen": chosen if tried else None}
    return best, best.gains, report


def sampled_to_json(
    result, gains, report, *, kind: str, joint_name: str, box, joint=None, common: bool = True
) -> dict:
    """``controller.json`` of the sampled synthesis: ``controller`` (gains), ``model``,
    ``sampled`` (:func:`fricjax.design.sampled_json.sampled_json`, with the common ``P`` where one
    exists), ``simulated`` (the rounds); bound to the gains by ``sampled.digest``
    (:func:`fricjax.plainjson.bind`). Where no common ``P`` exists and ``joint`` is given,
    ``sampled.common_next_best`` holds the largest node set and box fraction for which one
    does (:func:`fricjax.design.sampled_certificate.common_next_best`)."""

    smp = sampled_json(result, kind=kind, common=common)
    if common and joint is not None and gains is not None and smp["P"]["common"] is None:
        nodes = sorted(set(result.vertices.node.tolist()))
        smp["common_next_best"] = common_next_best(
            kind, gains, joint, box, dt=result.vertices.dt, nodes=nodes, margin=smp["P"]["margin"]
        )
    out = {
        "model": {"kind": "sampled", "controller": kind, "joint": joint_name, "box": box},
        "status": result.status,
        "controller": None if gains is None else gains_to_dict(gains),
        "sampled": smp,
        "simulated": report,
    }
    return bind(json.loads(json.dumps(to_jsonable(out))))


def load_params_file(path: str):
    """``(fuzzy, inertia, box)`` of :func:`params_from_json` from the PARAMS file ``path``;
    every defect of the file is a one-line :class:`fricjax.errors.DataError`."""

    d = formats.read("params", path, what="PARAMS")
    with reading("PARAMS", d):
        return params_from_json(d)
