"""The DOB's observer on the measured motion vs on the reference (``DOBGains.observer_ff``),
tuned by the fair comparison's rules on the built-in joint.

    python benchmarks/dob_observer.py [--robust] [--heldout N] [--only measured|reference]

For each ``observer_ff`` (0 ``"measured"``: the observer subtracts ``J_n qdd + f_v qd`` of the
measured motion; 1 ``"reference"``: ``J_n qdd_ref + f_v qd_ref`` of the command used) the
baseline's procedure of :mod:`fricjax.compare`: the shipped seeds
(``load_seeds()``), the starts ``dob_o1``, ``dob_o2`` and ``dob_o2_5hz`` of ``v2_starts`` (fields
kp, kd, cutoff, inertia, ff_viscous), Nelder-Mead ``tune_entry`` with ``V2Settings``' budget,
starts and the scored chatter bound on the nominal joint (and with ``--robust`` on the 8 training
plants), the best entry refined by a second round (``refine_v2``'s rule); then the tuned gains
on the nominal joint over noise seeds 0..4 (median [min, max], ``score_seeds``) and with
``--heldout N`` the robust-tuned gains on N held-out joints (``score_heldout``, seed 0). One
closing JSON line.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

import fricjax  # noqa: F401  (float64)
from fricjax.compare import (
    V2Settings,
    _controller,
    _plants,
    load_seeds,
    score_heldout,
    score_seeds,
    tune_entry,
    v2_starts,
)
from fricjax.metrics import default_chatter_bound
from fricjax.plant import paper_joint
from fricjax.reference import paper_reference

ENTRIES = ("dob_o1", "dob_o2", "dob_o2_5hz")
FF = (0.0, 1.0)


def tune_variant(joint, observer_ff: float, mode: str, st: V2Settings):
    """The best DOB entry of ``mode`` ("nominal": 1 plant, "robust": n_train) after the refine
    round: ``(gains, order, training cost, seconds)``."""
    ref = paper_reference(duration=st.duration)
    bound = default_chatter_bound(joint) * st.train_bound
    plants = _plants(joint, 1 if mode == "nominal" else None, st)
    starts = v2_starts(joint, load_seeds())
    t = time.perf_counter()
    best = None
    for name in ENTRIES:
        start, fields, order = starts[name]
        start = start._replace(observer_ff=float(observer_ff))
        res = tune_entry(joint, _controller(start, order), ref, plants, start, fields,
                         budget=st.budget, bound=bound, starts=st.starts)  # fmt: skip
        print(f"  {mode} observer_ff={observer_ff:g} {name}: cost {res.cost_final:.4g}")
        if best is None or res.cost_final < best[2]:
            best = (res.gains, order, res.cost_final, fields)
    g, order, _, fields = best
    res = tune_entry(joint, _controller(g, order), ref, plants, g, fields,
                     budget=st.budget, bound=bound, starts=(0.0,))  # fmt: skip
    if res.cost_final < best[2]:
        g = res.gains
    print(f"  {mode} observer_ff={observer_ff:g} refined: cost {min(res.cost_final, best[2]):.4g}")
    return g, order, float(min(res.cost_final, best[2])), time.perf_counter() - t


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--robust", action="store_true", help="also the robust tuning")
    ap.add_argument("--heldout", type=int, default=0, help="held-out joints of the robust gains")
    ap.add_argument("--only", choices=("measured", "reference"), default=None)
    args = ap.parse_args()
    global FF
    FF = FF if args.only is None else (float(args.only == "reference"),)
    joint, st = paper_joint(), V2Settings()
    ref = paper_reference()
    out = {"benchmark": "dob_observer", "chatter_bound": default_chatter_bound(joint)}
    for ff in FF:
        key = ("measured", "reference")[int(ff)]
        out[key] = {}
        for mode in ("nominal", "robust") if args.robust else ("nominal",):
            g, order, cost, sec = tune_variant(joint, ff, mode, st)
            sc = score_seeds(joint, _controller(g, order), [g], ref, st.score_seeds)[0]
            out[key][mode] = {
                "order": order,
                "train_cost": cost,
                "seconds": sec,
                "gains": {f: float(getattr(g, f)) for f in g._fields},
                "nominal_median": sc["median"],
                "nominal_min": sc["min"],
                "nominal_max": sc["max"],
                "chatter_max": sc["chatter_max"],
            }
            print(
                f"{key} {mode}-tuned (order {order}): nominal joint median {sc['median']:.4g} "
                f"[{sc['min']:.4g}, {sc['max']:.4g}] rad, chatter max {sc['chatter_max']:.4g} "
                f"N m ({sec:.0f} s)"
            )
            if mode == "robust" and args.heldout:
                _, summ = score_heldout({"dob": (_controller(g, order), g)}, args.heldout, 0)
                h = summ["controllers"]["dob"] if "controllers" in summ else summ["dob"]
                out[key]["heldout"] = {k: h[k] for k in ("rms_median", "rms_p95") if k in h}
                print(f"  held-out: {out[key]['heldout']}")
    print(json.dumps(out))


if __name__ == "__main__":
    np.set_printoptions(precision=4)
    main()
