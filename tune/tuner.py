"""Gradient tuning of controller gains through the closed-loop simulation, certified.

The paper tuned the observer gains ``l_i`` by hand; :func:`fricjax.tune.tune` tunes them
(and optionally ``kappa_i``, ``kappa'_i``, ``k_p``, ``k_d``, ``k_z`` of eq. 12, or the PD / DOB
gains, so the baselines can be tuned by the same machinery) by gradient descent on a
differentiable objective through :func:`fricjax.simulate.simulate`'s ``lax.scan``, and
accepts a step only if the candidate passes a certificate (:mod:`fricjax.tune.certificate`: by
default the sampled-loop check of every node at every corner of a +-20 % box, for every
controller kind).

Parameters (:class:`Param`). Each tuned gain entry is an unconstrained coordinate ``x``:
``"linear"`` fields are the gain itself (``l_i``: signed), ``"log"`` fields are
``start * exp(x)`` (positive gains stay positive; an entry that is 0 in the start stays 0 and is
not a parameter, e.g. ``kappa'_i`` outside the presliding band).

Objective (:func:`fricjax.tune.objective.make_batch_objective`), per plant ``p`` of the batch,
on the trajectory scored over ``[t0, end]``:

    c_p = rms_p (1 + w h(chatter_p / bound - 1)) + effort_weight rms(tau_cmd)_p

the cost of :mod:`fricjax.tune.cost` (``w = 100``, ``h`` :func:`fricjax.tune.cost.chatter_hinge`,
``s = 0.02``): the fair comparison's ``rms (1 + w max(0, chatter/bound - 1))`` with its kink
rounded over 2% of the bound *above* it, so at or under the bound the cost is the RMS alone (the
tuner holds the bound as stated rather than stopping short of it), and ``c_p = 1 rad`` if the run
diverged.

``chatter`` and ``bound`` are :func:`fricjax.metrics.chatter` and
:func:`fricjax.metrics.default_chatter_bound`: the same cost the fair comparison's Nelder-Mead
minimizes, so a gradient-tuned controller is comparable to the fair-comparison ones. The batch
cost is the mean over plants (``robust="mean"``) or the CVaR: the mean of the worst
``ceil(alpha N)`` plants (``robust="cvar"``). Gradients by forward mode (``jax.jacfwd``: all
tangents in one pass, no stored residuals; docs/design.md point 10) or reverse mode (``jax.grad``),
vmapped over starts and plants, one compiled function per problem.

Certificate (:mod:`fricjax.tune.certificate`): by default :class:`SampledCertificate`, the
sampled loop the simulator runs at every fuzzy node times every corner of the mismatch box, each
vertex with spectral radius < 1 (exact eigenvalues); ``certificate="continuous"`` is the paper's
LMI (:class:`LMICertificate`: one ``P`` of the bounded-real LMI at level ``gamma`` over the
continuous frozen models). docs/tune.md says what each certifies.

Search (:func:`trust_region`, :mod:`fricjax.tune.optimizer`): a batched Gauss-Newton trust-region
method; per iteration every start of every joint proposes steps on its Levenberg-Marquardt
path (and on coordinate subspaces), all measured in one vmapped forward call
(:mod:`fricjax.tune.objective`: joints x starts x candidates x plants x noise seeds); per start
the best measured decrease that passes the certificate is accepted (a pluggable function),
else a step along the certified set's boundary, else the certified point of the segment to the
best rejected one (bisection), else the radius shrinks. A start outside the certified set is
moved by the certificate's ``restore`` or the run stops with the reason. The
state after every iteration can be checkpointed (atomic JSON) and resumed bit for bit.

Over 500 lines: the problem (starts, plants, certificates, settings hash) and its run are one
idea; the coordinates, objective, search and certificates are their own modules.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

import jax
import numpy as np
from fricjax.tune.certificate import (  # noqa: F401 (public names of fricjax.tune.tuner)
    Certificate,
    Certifier,
    CertStatus,
    CommonCertificate,
    LMICertificate,
    SampledCertificate,
    closed_loop_vertices,
    restore,
)
from fricjax.tune.coordinates import (  # noqa: F401 (public names of fricjax.tune.tuner)
    DEFAULT_PARAMS,
    Layout,
    Param,
    _as_param,
    concrete_gains,
    default_params,
    layout,
    pack,
    unpack,
)
from fricjax.tune.objective import make_batch_objective
from fricjax.tune.optimizer import SearchSettings, _check_grad, search  # noqa: F401
from fricjax.tune.plants import plant_joints
from fricjax.tune.result import TuneResult  # noqa: F401 (public name of fricjax.tune.tuner)

from fricjax.controllers.fuzzy_observer import ProposedGains
from fricjax.controllers.presets import table2_proposed
from fricjax.controllers.serialize import gains_to_dict
from fricjax.controllers.validation import validate_gains
from fricjax.errors import (
    FricjaxTypeError,
    ParameterError,
    SpecError,
    message,
)
from fricjax.formats import tag
from fricjax.io import to_jsonable
from fricjax.metrics import default_chatter_bound
from fricjax.plainjson import tuned_digest
from fricjax.plant import paper_joint, total_inertia
from fricjax.reference import paper_reference

# --------------------------------------------------------------------------------------------
# The search (fricjax.tune.optimizer) on a problem


TuneSettings = SearchSettings


def problem_hash(settings: dict) -> str:
    """SHA-256 of the canonical JSON of a problem's settings."""

    txt = json.dumps(to_jsonable(settings), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(txt.encode()).hexdigest()


def trust_region(
    objective,
    start,
    lay: Layout,
    x_starts,
    *,
    certifier=None,
    settings: TuneSettings | None = None,
    tasks=None,
    restore_infeasible: bool = True,
    problem_id: str = "",
    checkpoint: str | Path | None = None,
    resume: bool = False,
    progress=None,
    stop_after: int | None = None,
    stop=None,
) -> list[TuneResult]:
    """The certified search (:func:`fricjax.tune.optimizer.search`) from every row of
    ``x_starts`` ``(R, P)``; ``start``: the gains template, or a list of them (one per task,
    rows assigned by ``tasks (R,)``, default all task 0); ``certifier``: None, a certificate
    function (or a :class:`Certifier`), or a list, one per task. Returns one
    :class:`TuneResult` per task: the best of its starts."""
    templates = list(start) if isinstance(start, list | tuple) else [start]
    X = np.array(x_starts, dtype=float, ndmin=2)
    tasks = np.zeros(X.shape[0], int) if tasks is None else np.asarray(tasks, int)

    def as_fn(c):
        if isinstance(c, Certifier):
            return lambda gl, c=c: c.check_many(list(gl))
        return c

    certs = (
        [as_fn(c) for c in certifier] if isinstance(certifier, list | tuple) else as_fn(certifier)
    )
    res = search(
        objective,
        templates,
        lay,
        X,
        tasks,
        certify=certs,
        settings=settings,
        problem_id=problem_id,
        checkpoint=checkpoint,
        resume=resume,
        progress=progress,
        stop_after=stop_after,
        restore_infeasible=restore_infeasible,
        stop=stop,
    )
    out = []
    notes = ("; " + " | ".join(res.notes)) if res.notes else ""
    for t, g0 in enumerate(templates):
        rows = np.flatnonzero(tasks == t)
        best = int(rows[np.argmin(res.cost[rows])])
        gains = concrete_gains(g0, lay, res.x[best])
        validate_gains(gains)
        out.append(
            TuneResult(
                gains,
                res.x[best],
                float(res.rms0[best]),
                float(res.rms[best]),
                float(res.cost0[best]),
                float(res.cost[best]),
                [h for h in res.history if h["task"] == t],
                res.n_runs,
                res.n_cert,
                res.stopped + notes,
                int(np.sum(tasks[:best] == t)),
                lay.names,
                res.n_model_runs,
                res.seconds,
                t,
            )
        )
    return out


# --------------------------------------------------------------------------------------------
# A problem from the command line's inputs; tuned.json; the demo step


class Problem(NamedTuple):
    """Everything :func:`fricjax.tune.tune` needs, built by :func:`build_problem`. ``start`` is
    task 0's template, ``starts_of`` all tasks' templates, ``tasks`` the task of each row of
    ``x_starts``, ``certifier`` one certificate function per task (or None)."""

    start: Any
    layout: Layout
    x_starts: np.ndarray  # starting coordinates, shape (rows, layout.size)
    objective: Any  # fricjax.tune.objective.BatchObjective
    certifier: Any
    settings: TuneSettings
    problem_id: str
    description: dict
    templates: tuple = ()
    tasks: np.ndarray | None = None
    joints: tuple = ()
    bounds: tuple = ()  # chatter bound per task [N m]
    box: dict | None = None  # the sampled certificates' box (None: their default)


def start_offsets(lay: Layout, x0, n_starts: int, *, seed: int = 0) -> np.ndarray:
    """``(n_starts, P)``: ``x0`` and ``n_starts - 1`` seeded perturbations of it (log fields
    by a factor in [1/2, 2], linear and abs fields by +-50% of their value)."""
    if not (isinstance(n_starts, int) and n_starts >= 1):
        raise ParameterError(message("starts", "an integer >= 1", n_starts, "e.g. --starts 2"))
    rng = np.random.default_rng(seed)
    X = [np.asarray(x0, float)]
    lin = np.zeros(len(x0), bool)
    for p, (lo, hi, _) in zip(lay.params, lay.slots):
        lin[lo:hi] = p.transform != "log"
    for _ in range(n_starts - 1):
        u = rng.uniform(-1.0, 1.0, len(x0))
        X.append(np.where(lin, x0 * (1 + 0.5 * u), x0 + math.log(2.0) * u))
    return np.stack(X)


def _describe_cert(c):
    if c is None:
        return None
    if isinstance(c, Certificate):
        return c._asdict()
    d = getattr(c, "describe", None)
    if d is not None:
        return d
    return f"{getattr(c, '__module__', '')}.{getattr(c, '__qualname__', repr(c))}"


def _joints_and_templates(joint, start):
    """``(joints, templates)`` of :func:`build_problem`'s ``joint`` and ``start``, checked."""

    if isinstance(joint, list | tuple) and not hasattr(joint, "_fields"):  # a Joint is a tuple
        joints = list(joint)
    else:
        joints = [paper_joint() if joint is None else joint]
    if not joints:
        raise SpecError(message("joint", "at least one joint", "[]", "pass a joint"))
    if start is None:
        templates = [table2_proposed(j) for j in joints]
    elif callable(start) and not hasattr(start, "_fields"):
        templates = [start(j) for j in joints]
    elif isinstance(start, list | tuple) and not hasattr(start, "_fields"):
        templates = list(start)
    else:
        templates = [start] * len(joints)
    if len(templates) != len(joints):
        raise SpecError(
            message(
                "start", f"one gains per joint ({len(joints)})", len(templates), "pass one each"
            )
        )
    for g in templates:
        validate_gains(g)
    return joints, templates


def _layout_of(templates, params) -> Layout:
    """The shared layout of ``params`` (default: the kind's tuned fields,
    :func:`fricjax.tune.coordinates.default_params`) over every template."""
    params = default_params(templates[0]) if params is None else params
    if params is None:
        raise FricjaxTypeError(
            message(
                "params",
                f"the gain fields to tune for {type(templates[0]).__name__}",
                None,
                f"pass params=[...], field names of {templates[0]._fields}",
            )
        )
    params = [_as_param(templates[0], p) for p in params]
    lay = layout(templates[0], params)
    for i, g in enumerate(templates[1:], 1):
        if layout(g, params).names != lay.names:
            raise SpecError(
                message(
                    f"joint {i}",
                    f"the tuned entries of joint 0 {lay.names}",
                    layout(g, params).names,
                    "tune joints whose gains have the same non-zero entries together",
                )
            )
    return lay


def _describe_problem(joints, templates, reference, lay, X, bounds, desc_c, settings, *,
                      plants, seeds, robust, cvar_alpha, effort_weight, t0, seed,
                      plant_spec):  # fmt: skip
    """The settings of a problem (what :func:`problem_hash` hashes)."""

    jl = lambda j: jax.tree_util.tree_map(lambda a: np.asarray(a, float).tolist(), j)  # noqa: E731
    desc = {
        "joint": jl(joints[0]) if len(joints) == 1 else [jl(j) for j in joints],
        "reference_sha": hashlib.sha256(
            np.ascontiguousarray(np.stack([np.asarray(reference.t), np.asarray(reference.q)]))
        ).hexdigest(),
        "start": gains_to_dict(templates[0])
        if len(joints) == 1
        else [gains_to_dict(g) for g in templates],
        "params": [list(p) for p in lay.params],
        "x_starts": X.tolist(),
        "plants": plants,
        "seeds": seeds,
        "robust": robust,
        "cvar_alpha": cvar_alpha,
        "effort_weight": effort_weight,
        "chatter_bound": bounds[0] if len(bounds) == 1 else bounds,
        "certificate": desc_c,
        "settings": {k: v for k, v in settings._asdict().items() if k != "steps"},
        "method": "gauss-newton trust region (fricjax.tune.optimizer)",
        "t0": t0,
        "seed": seed,
    }
    if plant_spec is not None:  # (absent otherwise: the hash of a default problem is kept)
        desc["plant_spec"] = repr(plant_spec)
    return desc


def build_problem(
    joint=None,
    *,
    start=None,
    params: Sequence[Param | str] | None = None,
    reference=None,
    plants: int = 1,
    starts: int = 1,
    seeds: int = 1,
    robust: str = "mean",
    cvar_alpha: float = 0.25,
    effort_weight: float = 0.0,
    chatter_bound: float | None = None,
    certificate: Any = "default",
    box: dict | None = None,
    settings: TuneSettings | None = None,
    mode: str = "forward",
    t0: float = 0.5,
    seed: int = 0,
    plant_spec=None,
    nodes=None,
) -> Problem:
    """A tuning problem over one joint or several (``joint`` a list: one task each, each with
    its own gains, plants and certificate, tuned in one vmapped run).

    Defaults: the built-in joint; start Table II's gains on each joint's fuzzy model
    (:func:`fricjax.controllers.table2_proposed`; ``start`` may be one gains NamedTuple of any
    kind, a list of them per joint, or a function ``joint -> gains``); ``params``
    :data:`DEFAULT_PARAMS` of the start's type or any list of its field names (strings: the
    transform is ``"log"`` for fields >= 0, else ``"linear"``), so a new controller kind needs
    no change here; the fair comparison's chatter bound (per joint); ``plants`` = the joint and
    ``plants - 1`` draws of ``plant_spec`` (a :class:`fricjax.sweep.Spec`, one for all or a list
    per joint; default ``default_spec``, +-20%); ``seeds`` noise seeds per plant.

    ``certificate``: ``"default"`` or ``"sampled"`` (:class:`SampledCertificate`, every
    controller kind: the sampled loop at every node x every corner of ``box``, name ->
    relative half-width, default :func:`fricjax.design.sampled_model.default_box`, +-20 %:
    frozen-vertex stability), ``"common"`` (:class:`CommonCertificate`: one Lyapunov matrix for all
    those vertices, every blend and switching of the nodes; fast check against the last ``P``, an
    SDP solve only when it fails), ``"continuous"`` (the paper's LMI, :class:`LMICertificate`,
    with the :class:`Certificate` defaults ``"estimate"``, ``dsigma0 = 0``, ``dd0 = 0.5 d0``,
    ``gamma = 100``; proposed controller only), a :class:`Certificate` (the LMI with those
    settings), None, a function ``certify(gains_list) -> ok | (ok, margin)`` used for every
    joint, a list of such functions (one per joint), or a factory (an object with
    ``for_joint(joint, template) -> certify``).
    ``nodes``: the sampled certificates' operating nodes [rad/s] (one sequence, or a list per
    joint; default the start's fuzzy nodes, else the paper's seven: pass an identified joint's
    own nodes for a PD or DOB on it).
    ``mode`` must be ``"forward"`` (the model's Jacobians are forward-mode).
    """

    if mode != "forward":
        raise SpecError(
            message("mode", "'forward' (the tuner's model is forward-mode)", mode, "omit mode")
        )
    settings = TuneSettings() if settings is None else settings
    joints, templates = _joints_and_templates(joint, start)
    reference = paper_reference() if reference is None else reference
    lay = _layout_of(templates, params)
    if isinstance(chatter_bound, list | tuple):  # one per joint
        bounds = [float(b) for b in chatter_bound]
    else:
        bounds = [
            default_chatter_bound(j, reference, t0)
            if chatter_bound is None
            else float(chatter_bound)
            for j in joints
        ]
    specs = plant_spec if isinstance(plant_spec, list | tuple) else [plant_spec] * len(joints)
    plant_sets = [plant_joints(j, plants, seed=seed, spec=sp) for j, sp in zip(joints, specs)]
    objective = make_batch_objective(
        templates,
        plant_sets,
        lay,
        reference,
        seeds=seeds,
        t0=t0,
        chatter_bound=bounds,
        effort_weight=effort_weight,
        robust=robust,
        cvar_alpha=cvar_alpha,
    )
    certs, desc_c = make_certifiers(certificate, joints, templates, bounds, lay, box, nodes)
    X0 = [start_offsets(lay, pack(g, lay), starts, seed=seed) for g in templates]
    X = np.concatenate(X0)
    tasks = np.repeat(np.arange(len(joints)), starts)
    desc = _describe_problem(joints, templates, reference, lay, X, bounds, desc_c, settings,
                             plants=plants, seeds=seeds, robust=robust, cvar_alpha=cvar_alpha,
                             effort_weight=effort_weight, t0=t0, seed=seed,
                             plant_spec=plant_spec)  # fmt: skip
    return Problem(
        templates[0],
        lay,
        X,
        objective,
        certs,
        settings,
        problem_hash(desc),
        desc,
        tuple(templates),
        tasks,
        tuple(joints),
        tuple(bounds),
        box,
    )


def make_certifiers(certificate, joints, templates, bounds, lay, box=None, nodes=None):
    """``(certificates, description)``: one certificate function per joint (or None) from
    :func:`build_problem`'s ``certificate`` argument (its docstring lists the forms); ``nodes``
    the sampled certificates' operating nodes, one sequence for all joints or a list per joint
    (None: :func:`fricjax.design.sampled_vertices.default_nodes`)."""

    if isinstance(certificate, str):
        if certificate not in ("default", "sampled", "common", "continuous"):
            raise SpecError(
                message(
                    "certificate",
                    "'sampled', 'common', 'continuous', None or a function",
                    certificate,
                    "pass certificate='sampled'",
                )
            )
        if certificate == "continuous":
            certificate = Certificate(dd0=math.nan)  # dd0 = 0.5 d0 of each joint's fuzzy model
    if isinstance(certificate, str):  # the sampled-loop check, one per joint
        cls = CommonCertificate if certificate == "common" else SampledCertificate
        per = nodes if nodes and not isinstance(nodes[0], int | float) else [nodes] * len(joints)
        certs = [
            cls(g, j, box, lay=lay, chatter_bound=b, operating_nodes=n)
            for j, g, b, n in zip(joints, templates, bounds, per)
        ]
        desc_c = [c.describe for c in certs]
    elif certificate is None:
        certs, desc_c = None, None
    elif isinstance(certificate, Certificate):
        certs = []
        for j, g in zip(joints, templates):
            c = certificate
            if isinstance(g, ProposedGains) and math.isnan(c.dd0):
                c = c._replace(dd0=0.5 * float(g.fuzzy.d0))  # the default box, per joint
            certs.append(LMICertificate(g, float(total_inertia(j)), c, lay))
        desc_c = [c.describe for c in certs]
    elif hasattr(certificate, "for_joint"):
        certs = [certificate.for_joint(j, g) for j, g in zip(joints, templates)]
        desc_c = [_describe_cert(c) for c in certs]
    elif isinstance(certificate, list | tuple):
        certs = list(certificate)
        desc_c = [_describe_cert(c) for c in certs]
    elif callable(certificate):
        certs, desc_c = [certificate] * len(joints), _describe_cert(certificate)
    else:
        raise FricjaxTypeError(
            message(
                "certificate",
                "'default', a Certificate, None, a function or a list of functions",
                type(certificate).__name__,
                "pass certificate=None to tune without one",
            )
        )
    return certs, desc_c


def with_certificate(problem: Problem, certificate) -> Problem:
    """``problem`` under another ``certificate`` (any form :func:`build_problem` takes); its
    description and hash name the new one."""
    certs, desc_c = make_certifiers(
        certificate,
        list(problem.joints),
        list(problem.templates),
        list(problem.bounds),
        problem.layout,
        problem.box,
    )
    desc = {**problem.description, "certificate": desc_c}
    return problem._replace(certifier=certs, description=desc, problem_id=problem_hash(desc))


def leave_out_nodes(prob: Problem, nodes) -> None:
    """The sampled certificate of each joint of ``prob`` leaves out ``nodes`` [rad/s] too: the
    nodes the start's synthesis left out (its ``sampled.info.unstabilizable_nodes``: a node no
    gain stabilizes, or none together with the others, docs/lmi.md), so that every tuned
    iterate is certified on the same nodes as its start; the certificate's description names
    them. A certificate without nodes (none, the continuous LMI) is left as it is."""
    certs = prob.certifier if isinstance(prob.certifier, list | tuple) else [prob.certifier]
    for c in certs:
        if nodes and hasattr(c, "leave_out"):
            c.leave_out(nodes)


def run_batch(problem: Problem, **kw) -> list[TuneResult]:
    """:func:`trust_region` on a :class:`Problem`: one :class:`TuneResult` per joint (what
    :func:`fricjax.tune.tune` runs for ``method="trust-region"``)."""
    return trust_region(
        problem.objective,
        list(problem.templates) or [problem.start],
        problem.layout,
        problem.x_starts,
        certifier=problem.certifier,
        settings=problem.settings,
        tasks=problem.tasks,
        problem_id=problem.problem_id,
        **kw,
    )


def run_problem(problem: Problem, **kw) -> TuneResult:
    """:func:`run_batch` for a single-joint problem: its :class:`TuneResult` (the first joint's
    when there are several)."""
    return run_batch(problem, **kw)[0]


def tuned_to_json(result: TuneResult, problem: Problem) -> dict:
    """``tuned.json``: ``controller`` (the :func:`fricjax.controllers.gains_to_dict` form that
    :func:`fricjax.design.synthesize.controller_from_json` reads), ``rms_initial``, ``rms_final``,
    ``history`` (one entry per accepted iterate) and the settings."""

    d = problem.description
    return {
        "format": tag("tuned"),
        "controller": gains_to_dict(result.gains),
        "rms_initial": result.rms_initial,
        "rms_final": result.rms_final,
        "cost_initial": result.cost_initial,
        "cost_final": result.cost_final,
        "parameters": list(result.names),
        "x": [float(v) for v in result.x],
        "history": result.history,
        "n_simulations": result.n_sims,
        "n_model_simulations": result.n_model_runs,
        "n_lmi_checks": result.n_lmi,
        "seconds": result.seconds,
        "stopped": result.stopped,
        "best_start": result.best_start,
        "task": result.task,
        "problem": problem.problem_id,
        "settings": {k: d[k] for k in d if k not in ("joint", "start")},
        **_certificate_block(result, problem),
    }


def _certificate_block(result: TuneResult, problem: Problem) -> dict:
    """``{"certificate": ...}`` of a run under :class:`CommonCertificate`: the kept ``P``
    checked once more on the tuned gains' vertices (``P.common``, ``P.margin``, the coordinates
    ``T``, ``s`` it is expressed in, the nodes and box, ``status``), the fast checks and SDP
    solves the run used, and ``digest`` binding it to the gains
    (:func:`fricjax.plainjson.tuned_digest`); ``{}`` for any other certificate."""

    certs = (
        problem.certifier if isinstance(problem.certifier, list | tuple) else [problem.certifier]
    )
    c = certs[min(result.task, len(certs) - 1)] if certs else None
    if not isinstance(c, CommonCertificate):
        return {}
    st = c([result.gains])[0]
    ok = bool(st.feasible and st.verified) and c.P is not None
    block = {
        "kind": "common",
        "status": "feasible" if ok else "infeasible",
        "controller": c.kind,
        "dt": c.dt,
        "box": c.box,
        "nodes": list(c.nodes),
        "excluded_nodes": sorted(c.excluded),
        "coordinates": {"T": c.T.tolist(), "s": c.s.tolist()},
        "P": {"common": c.P.tolist() if ok else None, "margin": c.margin},
        "checks": c.counts(),
    }
    out = {"certificate": block}
    block["digest"] = tuned_digest(out | {"controller": gains_to_dict(result.gains)})
    return out
