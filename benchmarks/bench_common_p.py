"""Where one Lyapunov matrix covers the built-in joint's controllers (docs/lmi.md, issue 25).

For the synthesized controllers (``fricjax/data/synthesized.json``, the proposed one), the
gradient-tuned one (``fricjax/data/gradient_tuned.json``, ``fricjax tune``) and the fair
comparison's robust-tuned ones (``fricjax/data/tuned_v2.json``: PD, DOB, proposed,
fuzzy_ff) on :func:`fricjax.plant.paper_joint`'s +-20 % box (``default_box()``, 1 kHz):

* the frozen-vertex check (:func:`fricjax.design.sampled_certificate.certify_sampled`): the
  largest vertex spectral radius and the nodes no gain stabilizes;
* the common-P LMI (cvxpy + Clarabel, :mod:`fricjax.design.common_lyapunov`) on the whole box,
  and where it has none the next best
  (:func:`fricjax.design.sampled_certificate.common_next_best`): the largest node set whose
  nominal models share one and the largest fraction of the box for it (bisection to 1/32).

Prints one row per controller, then one line of JSON. ``python benchmarks/bench_common_p.py``
(about 5 to 10 minutes on 2 cores).
"""

from __future__ import annotations

import json
import time
from importlib.resources import files

import numpy as np

import fricjax  # noqa: F401  (float64, the XLA flags)
from fricjax.compare import load_v2
from fricjax.controllers.serialize import gains_from_dict
from fricjax.design.sampled_certificate import certify_sampled, common_next_best
from fricjax.design.sampled_model import default_box, kind_of
from fricjax.design.sampled_vertices import default_nodes
from fricjax.formats import read
from fricjax.plant import paper_joint

TOL = 1 / 32


def controllers() -> dict:
    """``{name: gains}``: the synthesized proposed controller and the robust-tuned v2 ones."""
    out = {}
    syn = read("controller", str(files("fricjax.data") / "synthesized.json"))
    out["proposed (synthesized)"] = gains_from_dict(syn["controller"])  # the gains alone
    grad = read("tuned", str(files("fricjax.data") / "gradient_tuned.json"))
    out["proposed (fricjax tune)"] = gains_from_dict(grad["controller"])
    v2 = load_v2()["controllers"]
    for name in ("pd", "dob", "proposed", "fuzzy_ff"):
        out[f"{name} (tuned v2, robust)"] = v2[name]["robust"][1]
    return out


def coverage(gains, joint, box) -> dict:
    """The frozen-vertex figures and the common-P next best of ``gains`` on ``joint``."""
    kind = kind_of(gains)
    t0 = time.perf_counter()
    fr = certify_sampled(kind, gains, joint, box)
    nodes = [v for v in default_nodes(joint, gains) if v not in fr.excluded_nodes]
    nb = common_next_best(kind, gains, joint, box, nodes=nodes, tol=TOL)
    return {
        "kind": kind,
        "frozen_ok": bool(fr.ok),
        "largest_radius": float(np.max(fr.rho)),
        "vertices": int(np.size(fr.rho)),
        "unstabilizable": sorted(float(v) for v in fr.excluded_nodes),
        "common_nodes": [float(v) for v in nb["nodes"]],
        "dropped_for_common": [float(v) for v in nb["dropped_nodes"]],
        "box_fraction": nb["box_fraction"],
        "tried": nb["tried"],
        "seconds": time.perf_counter() - t0,
    }


def main() -> None:
    joint, box = paper_joint(), default_box()
    rows = {}
    for name, g in controllers().items():
        r = rows[name] = coverage(g, joint, box)
        frac = r["box_fraction"]
        print(
            f"{name:28s} frozen {'ok' if r['frozen_ok'] else 'NOT ok'} (radius "
            f"{r['largest_radius']:.6f}, {r['vertices']} vertices, unstabilizable "
            f"{r['unstabilizable']}); common P: nodes {r['common_nodes']} (dropped "
            f"{r['dropped_for_common']}), box fraction "
            f"{'none' if frac is None else f'{frac:.4f} (+-{20 * frac:.2f} %)'}; "
            f"{r['seconds']:.0f} s",
            flush=True,
        )
    print(json.dumps({"bench": "common_p", "box": "default_box() +-20 %", "rows": rows}))


if __name__ == "__main__":
    main()
