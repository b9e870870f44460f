"""The fair comparison: every controller tuned by one procedure, nominally and robustly, and
scored on held-out perturbed joints (the figures behind README's table; the ``fricjax demo``
shows them, ``fricjax demo --retune`` and ``fricjax reproduce`` recompute them).

Controllers (:func:`v2_starts`): ``pd`` (PD with acceleration and viscous feed-forward), ``dob``
(DOB with its nominal inverse model ``J_n qdd_ref + f_v qd_ref`` fed forward, Q-filter order 1
and 2 tuned alike, the stronger on the training plants kept), ``proposed`` (the paper's
controller, eq. 10 to 12), ``fuzzy_ff`` (the fuzzy model on the reference as feed-forward plus a
residual DOB, :mod:`fricjax.controllers.feedforward`) and ``fuzzy_ff_adaptive`` (the same with the
bounded online adaptation of the Coulomb scale).

Procedure (the same for every controller, :func:`tune_entry`: :func:`fricjax.tune.tune` with
``method="nelder-mead"`` on a :class:`fricjax.tune.ScaleProblem`):

* parameters are log-scales of named gain fields relative to a start
  (:func:`fricjax.tune.scale_gains`); Nelder-Mead from each start in ``starts``, initial simplex
  steps of ``log 2``, ``budget`` evaluations in all, split evenly over the starts;
* one evaluation runs the gains on every training plant at once (``vmap``,
  :func:`make_evaluator`): the nominal joint and ``n_train - 1`` joints drawn from the sweep
  spec at ``train_seed`` (:func:`fricjax.tune.draw_plants`; seeds disjoint from the held-out
  sweep's), each with its own torque-noise key. Cost (:mod:`fricjax.tune.cost`): the mean RMS
  over the plants; if the largest chatter over the plants exceeds the bound, ``mean_rms (1 + 100
  (max_chatter / bound - 1))``; any diverged plant costs 1 rad. The result is the best run
  feasible on *every* training plant. The training bound is ``train_bound`` times the scored
  bound (1: the shipped run; < 1 leaves a margin for held-out joints, which the tuner never saw,
  at some cost in RMS);
* "nominal" tuning is the same with the nominal joint alone (``n_train = 1``);
* the DOB baseline gets more: orders 1 and 2, order 2 also from a 5 Hz cut-off, and the best
  of them a second round of the same budget from its first-round gains (:func:`refine_v2`,
  ``settings.refine``); the strongest on the robust training cost is the ``dob``;
* the starts (:func:`seed_gains`, recomputed by every run): Table II's PD, DOB and proposed
  gains (:func:`fair_starts`) each tuned nominally by the same Nelder-Mead (``seed_budget``
  evaluations from the log-offsets ``seed_starts``, the paper reference, the nominal joint, noise
  key 0); every controller starts from its family's seed with its new parts at their natural
  values (feed-forward = the nominal model; ``theta = 1``). The shipped run's seeds are
  ``fricjax/data/tuned_gains.json`` (:func:`load_seeds`), the shipped ``tuned_v2.json`` the run
  from them: both what ``fricjax reproduce`` (full) recomputes with today's code (the same
  gains on 2026-12-20, 2 CPU cores; seeds of an earlier version of this stage had led to other
  gains, a stronger proposed controller among them).

Scoring (:func:`score_heldout`, :func:`score_seeds`): the tuned gains on the nominal joint over
several noise seeds (median, min, max), and on held-out joints of
:func:`fricjax.sweep.run_sweep` (seed 0 by default; the training draws use another seed)
with :func:`fricjax.sweep.summarize`: median, p95, fraction over the chatter bound,
P(beats the strongest DOB) with its Wilson interval.

Layer 1 (it drives :mod:`fricjax.tune` and :mod:`fricjax.sweep`); the application
(``fricjax demo``, ``fricjax reproduce``) only calls it and prints.
"""

from __future__ import annotations

import importlib.resources
import math
import time
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from fricjax import formats
from fricjax import sweep as sw
from fricjax.controllers.feedforward import fuzzy_ff_gains
from fricjax.controllers.presets import (
    TABLE2_DOB_CUTOFF,
    TABLE2_PD,
    table2_dob,
    table2_proposed,
)
from fricjax.controllers.serialize import (
    controller_for,
    controller_from_dict,
    gains_from_dict,
    gains_to_dict,
)
from fricjax.errors import ParameterError, message
from fricjax.metrics import chatter, default_chatter_bound
from fricjax.plant import paper_joint, total_inertia
from fricjax.reference import paper_reference
from fricjax.simulate import Controller, rms_error, simulate
from fricjax.sweep.sampling import perturb
from fricjax.tune import draw_plants, scale_problem, tune

#: The shipped tuned gains (``fricjax demo --retune`` writes a fresh copy to its output).
TUNED_V2_PATH = importlib.resources.files("fricjax") / "data" / "tuned_v2.json"
#: The seeds of the shipped run (:func:`load_seeds`; ``--retune`` writes fresh ones beside its
#: ``tuned_v2.json``).
SEEDS_PATH = importlib.resources.files("fricjax") / "data" / "tuned_gains.json"


class V2Settings(NamedTuple):
    """Settings of :func:`fair_comparison_v2` (recorded in the data file it writes)."""

    budget: int = 150  # evaluations per controller and tuning (all starts together)
    starts: tuple = (0.0, -math.log(2.0))  # log-offsets of the starts [-]
    n_train: int = 8  # training plants of the robust tuning (the nominal one included)
    train_seed: int = 1  # sweep seed of the training draws (held-out sweeps use others)
    width: float = 0.2  # +-width of the default sweep spec [-]
    duration: float = 10.0  # scored reference length after the warm-up [s]
    noise_key: int = 0  # PRNG seed of the nominal plant's torque noise while tuning
    dob_orders: tuple = (1, 2)  # Q-filter orders tried for the DOB
    score_seeds: tuple = (0, 1, 2, 3, 4)  # noise seeds of the nominal scores
    heldout_samples: int = 64  # held-out sweep joints
    heldout_seed: int = 0  # held-out sweep seed
    train_bound: float = 1.0  # training chatter bound as a fraction of the scored bound [-]
    refine: tuple = ("best_dob",)  # entries given a second round ("best_dob": the DOB entry
    # with the lowest robust training cost after the first round)
    seed_budget: int = 120  # evaluations of each family's seed tuning (seed_gains)
    seed_starts: tuple = (0.0, math.log(3.0))  # log-offsets of the seed tuning's starts [-]


def make_evaluator(joint, controller: Controller, reference, plants, t0=0.5):
    """A jitted ``f(gains) -> (rms (N,), chatter (N,), diverged (N,))`` over the plants
    ``perturb(joint, plants.values[i])`` with noise ``plants.keys[i]`` (vmap);
    ``plants``: :func:`fricjax.tune.draw_plants`."""

    values = jnp.asarray(plants.values)
    keys = jnp.asarray(plants.keys)
    names = plants.names

    @jax.jit
    def f(gains):
        def one(vals, key):
            j = perturb(joint, {n: vals[k] for k, n in enumerate(names)})
            tr = simulate(j, controller, gains, reference, key=key)
            return rms_error(tr, t0), chatter(tr, t0), tr.status.diverged

        return jax.vmap(one)(values, keys)

    return f


def tune_entry(joint, controller, reference, plants, start, fields, *, budget, bound, starts,
               progress=None):  # fmt: skip
    """One tuning of the procedure (module docstring): :func:`fricjax.tune.tune` by Nelder-Mead
    of the log-scales of ``fields`` of ``start`` on ``plants``; its
    :class:`fricjax.tune.TuneResult`."""

    ev = make_evaluator(joint, controller, reference, plants)
    p = scale_problem(ev, start, fields, bound=bound, starts=starts, budget=budget)
    return tune(p, method="nelder-mead", progress=progress)


def fair_starts(joint, *, dob_cutoff: float | None = None) -> dict:
    """``{name: (gains, fields)}``: Table II's gains of each family, the start of
    :func:`seed_gains`. Every start has the acceleration feed-forward of the joint's total
    inertia, the DOB uses the joint's inertia, viscous coefficient and delay as its nominal
    model, the proposed controller Table II's gains on the fuzzy model of the joint's Stribeck
    curve."""

    J = float(total_inertia(joint))
    cutoff = TABLE2_DOB_CUTOFF if dob_cutoff is None else dob_cutoff
    return {
        "pd": (TABLE2_PD._replace(ff_inertia=J), ("kp", "kd")),
        "dob": (table2_dob(joint, cutoff=cutoff, ff_inertia=J), ("kp", "kd", "cutoff")),
        "proposed": (
            table2_proposed(joint, ff_inertia=J),
            ("k_p", "k_d", "k_z", "l", "kappa_prime"),
        ),
    }


def seed_gains(joint, settings: V2Settings | None = None, *, progress=None, log=None) -> dict:
    """``{pd, dob, proposed}``: each family's Table II gains (:func:`fair_starts`) tuned on the
    nominal joint over the paper reference by :func:`tune_entry` (``seed_budget`` evaluations,
    starts ``seed_starts``, noise key ``noise_key``, the scored chatter bound): the recomputed
    starts of :func:`v2_starts` (about 20 s on 2 cores)."""

    settings = V2Settings() if settings is None else settings
    ref = paper_reference()
    plants = draw_plants(joint, 1, width=settings.width, noise_key=settings.noise_key)
    out = {}
    for name, (start, fields) in fair_starts(joint).items():
        res = tune_entry(joint, controller_for(start), ref, plants, start, fields,
                         budget=settings.seed_budget, bound=default_chatter_bound(joint),
                         starts=settings.seed_starts, progress=progress)  # fmt: skip
        out[name] = res.gains
        if log is not None:
            log(f"seed {name}: rms {res.rms_final:.4g} rad")
    return out


def save_seeds(path, seeds: dict, settings: V2Settings | None = None, joint=None) -> None:
    """Write :func:`seed_gains`'s gains (:func:`fricjax.formats.write`, kind ``tuned_gains``)."""

    st = V2Settings() if settings is None else settings
    joint = paper_joint() if joint is None else joint
    formats.write(
        "tuned_gains",
        path,
        {
            "about": "the seeds of fricjax.compare.fair_comparison_v2 (fricjax.compare."
            "seed_gains: Table II's gains tuned nominally); `fricjax demo --retune` recomputes "
            "them",
            "settings": {"budget": st.seed_budget, "chatter_bound": default_chatter_bound(joint),
                         "method": "Nelder-Mead on log-scales", "starts": list(st.seed_starts)},
            "gains": {k: gains_to_dict(g) for k, g in seeds.items()},
        },
    )  # fmt: skip


def load_seeds(path=None) -> dict:
    """``{pd, dob, proposed}`` gains of a :func:`save_seeds` file (default the shipped run's
    seeds, ``fricjax/data/tuned_gains.json``): ``fair_comparison_v2(joint, seeds=load_seeds())``
    starts where the shipped run started."""

    d = formats.read("tuned_gains", SEEDS_PATH if path is None else path)
    return {k: gains_from_dict(g) for k, g in d["gains"].items()}


def v2_starts(joint, seeds: dict | None = None) -> dict:
    """``{name: (start gains, tuned fields, Q-filter order)}`` (module docstring).

    ``seeds``: ``{pd, dob, proposed}`` gains whose parts start every controller (default
    :func:`seed_gains` of ``joint``, recomputed).
    """

    seeds = seed_gains(joint) if seeds is None else seeds
    J = float(total_inertia(joint))
    fr = joint.friction
    fv = float(getattr(getattr(fr, "stribeck", fr), "fv", 0.0))
    pd0, dob0, prop0 = seeds["pd"], seeds["dob"], seeds["proposed"]
    pd_start = pd0._replace(ff_inertia=J, ff_viscous=fv)
    dob_start = dob0._replace(ff_inertia=J, ff_viscous=fv, inertia=J, fv=fv)
    ff = fuzzy_ff_gains(joint, k_p=dob0.kp, k_d=dob0.kd, cutoff=dob0.cutoff, theta=1.0)
    out = {
        "pd": (pd_start, ("kp", "kd", "ff_viscous"), None),
    }
    dob_fields = ("kp", "kd", "cutoff", "inertia", "ff_viscous")
    for order in (1, 2, 3):
        out[f"dob_o{order}"] = (dob_start, dob_fields, order)
    # More for the baseline: order 2 also from a 5 Hz cut-off (where a prototype found the
    # feed-forward DOB's optimum; v1's tuned cut-off is 2.2 Hz).
    out["dob_o2_5hz"] = (dob_start._replace(cutoff=5.0), dob_fields, 2)
    out["proposed"] = (
        prop0._replace(ff_inertia=J),
        ("k_p", "k_d", "k_z", "l", "kappa_prime"),
        None,
    )
    out["fuzzy_ff"] = (ff, ("k_p", "k_d", "cutoff", "theta"), 2)
    ada = ff._replace(gamma=2000.0, theta_min=0.3, theta_max=1.5)
    out["fuzzy_ff_adaptive"] = (ada, ("k_p", "k_d", "cutoff", "theta", "gamma"), 2)
    return out


def _controller(gains, order):

    return controller_for(gains, dob_order=order or 2)


def fair_comparison_v2(
    joint,
    settings: V2Settings | None = None,
    *,
    names=None,
    seeds=None,
    spec=None,
    progress=None,
    log=None,
) -> dict:
    """Tune every controller of :func:`v2_starts` nominally and robustly (module docstring).

    ``seeds``: the starts' gains (default :func:`seed_gains`, recomputed); ``spec``: the sweep
    spec of the training draws (default ``default_spec(settings.width)``; an identified joint's
    :func:`fricjax.sweep.identified_spec`, say). Returns
    ``{"settings": ..., "chatter_bound": ..., "seeds": {name: gains}, "controllers": {name:
    {"order", "fields", "nominal": gains, "robust": gains, "train": {...}}}}``; the DOB orders
    are kept under ``dob_o<k>`` and the strongest (lowest robust training cost) is copied to
    ``"dob"``.
    """

    settings = V2Settings() if settings is None else settings
    ref = paper_reference(duration=settings.duration)
    bound = default_chatter_bound(joint) * settings.train_bound
    seeds = seed_gains(joint, settings, log=log) if seeds is None else seeds
    starts = v2_starts(joint, seeds)
    keep = [
        n
        for n in starts
        if (names is None or n in names)
        and (not n.startswith("dob_o") or int(n[5]) in settings.dob_orders)
    ]
    out = {
        "settings": settings._asdict(),
        "chatter_bound": default_chatter_bound(joint),
        "train_chatter_bound": bound,
        "method": "Nelder-Mead on log-scales; cost mean RMS over plants, max-chatter penalty",
        "seeds": dict(seeds),
        "controllers": {},
    }
    plants = {
        "nominal": _plants(joint, 1, settings, spec),
        "robust": _plants(joint, None, settings, spec),
    }
    for name in keep:
        start, fields, order = starts[name]
        ctrl = _controller(start, order)
        entry = {"order": order, "fields": list(fields), "train": {}}
        for mode, pl in plants.items():
            t = time.perf_counter()
            res = tune_entry(joint, ctrl, ref, pl, start, fields, budget=settings.budget,
                             bound=bound, starts=settings.starts, progress=progress)  # fmt: skip
            entry[mode] = res.gains
            entry["train"][mode] = _train_record(res, t)
            if log is not None:
                log(f"{name} {mode}: cost {res.cost_final:.4g} ({time.perf_counter() - t:.0f} s)")
        out["controllers"][name] = entry
    return pick_dob(out)


def _plants(joint, n, settings: V2Settings, spec=None):
    """The training plants: the nominal joint alone (``n = 1``) or ``n_train`` plants."""

    return draw_plants(joint, settings.n_train if n is None else n, spec=spec,
                       width=settings.width, seed=settings.train_seed,
                       noise_key=settings.noise_key)  # fmt: skip


def _train_record(res, t0: float) -> dict:
    """The ``train`` entry of one tuning ``res`` (a :class:`fricjax.tune.TuneResult`) started
    at ``time.perf_counter() == t0``."""
    return {
        "cost": res.cost_final,
        "rms": res.rms_plants.tolist(),
        "chatter": res.chatter_plants.tolist(),
        "x": res.x.tolist(),
        "n_evals": res.n_sims,
        "seconds": time.perf_counter() - t0,
    }


def refine_v2(
    joint, result: dict, name: str, settings: V2Settings | None = None, log=None, spec=None
):
    """A second round of the same procedure and budget for the entry ``name`` of ``result``,
    each tuning (nominal, robust) starting from its own first-round gains; adds the entry
    ``<name>_r2`` (used for the DOB baseline only: more effort for the baseline than for
    fricjax's controllers). Returns ``result``."""

    settings = V2Settings() if settings is None else settings
    ref = paper_reference(duration=settings.duration)
    bound = default_chatter_bound(joint) * settings.train_bound
    e = result["controllers"][name]
    ctrl = _controller(e["robust"], e["order"])
    new = {"order": e["order"], "fields": list(e["fields"]), "train": {}, "refines": name}
    for mode, n in (("nominal", 1), ("robust", None)):
        t = time.perf_counter()
        res = tune_entry(joint, ctrl, ref, _plants(joint, n, settings, spec), e[mode], e["fields"],
                         budget=settings.budget, bound=bound, starts=(0.0,))  # fmt: skip
        new[mode] = res.gains
        new["train"][mode] = _train_record(res, t)
        if log is not None:
            log(f"{name}_r2 {mode}: cost {res.cost_final:.4g} ({time.perf_counter() - t:.0f} s)")
    result["controllers"][f"{name}_r2"] = new
    return pick_dob(result)


def best_dob(result: dict) -> str:
    """The ``dob_o<k>...`` entry with the lowest robust training cost."""
    c = result["controllers"]
    return min(
        (n for n in c if n.startswith("dob_o")), key=lambda n: c[n]["train"]["robust"]["cost"]
    )


def pick_dob(result: dict) -> dict:
    """Copy the strongest DOB (lowest robust training cost over the ``dob_o<k>`` entries) to
    ``result["controllers"]["dob"]`` (with ``"from"``: its entry); returns ``result``."""
    c = result["controllers"]
    if any(n.startswith("dob_o") for n in c):
        best = best_dob(result)
        c["dob"] = {**c[best], "from": best}
    return result


def merge_v2(parts: Sequence[dict]) -> dict:
    """One result from :func:`fair_comparison_v2` runs over disjoint ``names`` (same settings)."""
    out = {**parts[0], "controllers": {}}
    for p in parts:
        if p["settings"] != parts[0]["settings"]:
            raise ParameterError(
                message("parts", "runs with the same settings", p["settings"], "rerun alike")
            )
        out["controllers"].update({k: v for k, v in p["controllers"].items() if k != "dob"})
    return pick_dob(out)


def save_v2(path, result: dict, extra: dict | None = None) -> None:
    """Write :func:`fair_comparison_v2`'s result (gains in the ``gains_to_dict`` format)."""

    ctrls = {}
    for name, e in result["controllers"].items():
        ctrls[name] = {
            k: (gains_to_dict(v, order=e["order"]) if k in ("nominal", "robust") else v)
            for k, v in e.items()
        }
    d = {
        "about": "fricjax.compare.fair_comparison_v2 on fricjax.plant.paper_joint(); "
        "regenerate with `fricjax demo --retune` (written to the demo's output folder)",
        "settings": result["settings"],
        "chatter_bound": result["chatter_bound"],
        "train_chatter_bound": result.get("train_chatter_bound", result["chatter_bound"]),
        "method": result["method"],
        "controllers": ctrls,
    }
    if "seeds" in result:  # the recomputed starts (seed_gains)
        d["seeds"] = {k: gains_to_dict(g) for k, g in result["seeds"].items()}
    if extra:
        d.update(extra)
    formats.write("tuned_v2", path, d)


def load_v2(path=None) -> dict:
    """The v2 data file (:func:`fricjax.formats.read`, kind ``tuned_v2``): ``{"settings",
    "chatter_bound", "controllers": {name: {"nominal": (controller, gains), "robust":
    (controller, gains), ...}}, ...}``."""

    d = formats.read("tuned_v2", TUNED_V2_PATH if path is None else path)
    for e in d["controllers"].values():
        for k in ("nominal", "robust"):
            e[k] = controller_from_dict(e[k])
    return d


def score_seeds(joint, controller, gains_list: Sequence, reference, seeds: Sequence[int]):
    """Every gains of ``gains_list`` (one structure) on the nominal joint over noise ``seeds``,
    in one vmapped run; returns one dict per gains: ``{"seeds", "rms", "chatter", "median",
    "min", "max", "chatter_median", "chatter_max"}`` (RMS [rad], chatter [N m])."""
    keys = jnp.stack([jax.random.PRNGKey(int(s)) for s in seeds])
    stacked = jax.tree_util.tree_map(lambda *a: jnp.stack([jnp.asarray(x) for x in a]), *gains_list)

    @jax.jit
    def f(gs, keys):
        def one(g, k):
            tr = simulate(joint, controller, g, reference, key=k)
            return rms_error(tr), chatter(tr)

        return jax.vmap(lambda g: jax.vmap(lambda k: one(g, k))(keys))(gs)

    rms, ch = (np.asarray(a) for a in f(stacked, keys))
    return [
        {
            "seeds": [int(s) for s in seeds],
            "rms": r.tolist(),
            "chatter": c.tolist(),
            "median": float(np.median(r)),
            "min": float(np.min(r)),
            "max": float(np.max(r)),
            "chatter_median": float(np.median(c)),
            "chatter_max": float(np.max(c)),
        }
        for r, c in zip(rms, ch)
    ]


def score_heldout(controllers: dict, n_samples: int, seed: int, *, joint=None, width=0.2):
    """:func:`fricjax.sweep.run_sweep` of ``{name: (controller, gains)}`` on ``n_samples``
    held-out joints at ``seed``; returns ``(result, summary)``."""

    res = sw.run_sweep(
        controllers, n_samples, sw.default_spec(width), seed=seed, joint=joint, progress=False
    )
    return res, sw.summarize(res)


def heldout_figures(summary: dict) -> dict:
    """The held-out part of the data file from a :func:`fricjax.sweep.summarize` dict."""
    keys = ("rms_median", "rms_p95", "chatter_median", "chatter_p95", "chatter_over_bound",
            "diverged_fraction")  # fmt: skip
    return {
        "n_samples": summary["n_samples"],
        "seed": summary["seed"],
        "chatter_bound": summary["chatter_bound"],
        "controllers": {
            n: {k: c[k] for k in keys if k in c} for n, c in summary["controllers"].items()
        },
        "p_beats_dob": summary["p_beats_dob"],
        "p_beats_dob_ci95": summary["p_beats_dob_ci95"],
    }


def retune_v2(joint, path, *, settings: V2Settings | None = None, progress=None, log=None):
    """Tune (:func:`fair_comparison_v2`, its seeds recomputed), score the robust-tuned gains on
    the held-out sweep (:func:`score_heldout`) and write everything to ``path``
    (:func:`save_v2`; the seeds also to ``tuned_gains.json`` beside it, :func:`save_seeds`);
    returns the file's dict (:func:`load_v2`)."""

    settings = V2Settings() if settings is None else settings
    res = fair_comparison_v2(joint, settings, progress=progress, log=log)
    for name in settings.refine:
        if name == "best_dob":
            name = best_dob(res)
        res = refine_v2(joint, res, name, settings, log=log)
    save_seeds(Path(path).with_name("tuned_gains.json"), res["seeds"], settings, joint)
    save_v2(path, res)
    return add_heldout(path, joint=joint)


def add_heldout(path, *, joint=None, names=None) -> dict:
    """Score the robust-tuned gains of the data file at ``path`` on its held-out sweep
    (settings ``heldout_samples``, ``heldout_seed``, ``width``) and add the figures to it."""

    d = load_v2(path)
    s = d["settings"]
    if joint is None:
        joint = paper_joint()
    names = [n for n in d["controllers"] if not n.startswith("dob_o")] if names is None else names
    ctrls = {n: d["controllers"][n]["robust"] for n in names}
    _, summary = score_heldout(
        ctrls, s["heldout_samples"], s["heldout_seed"], joint=joint, width=s["width"]
    )
    raw = formats.read("tuned_v2", path)
    raw["heldout"] = heldout_figures(summary)
    formats.write("tuned_v2", path, raw)
    return load_v2(path)


__all__ = [
    "heldout_figures",
    "retune_v2",
    "add_heldout",
    "V2Settings",
    "TUNED_V2_PATH",
    "make_evaluator",
    "tune_entry",
    "fair_starts",
    "seed_gains",
    "save_seeds",
    "load_seeds",
    "SEEDS_PATH",
    "v2_starts",
    "fair_comparison_v2",
    "refine_v2",
    "pick_dob",
    "best_dob",
    "merge_v2",
    "save_v2",
    "load_v2",
    "score_seeds",
    "score_heldout",
]
