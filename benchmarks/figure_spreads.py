"""The measured spread of each tuned figure of ``fricjax/data/figures.json`` (its tolerance).

    python benchmarks/figure_spreads.py [DIR]   # DIR: a folder with tuned_v2.json and
                                                # gradient_tuned.json (default: the shipped ones)

For fixed gains (the tuned files), each figure's spread as figures.json states it:

* ``v2.<name>.rms`` and ``gradient.proposed.rms``: the largest deviation from the seed-0 RMS
  over torque-noise seeds 0..5 on the nominal joint (:func:`fricjax.compare.score_seeds`);
  also the nominal- and robust-tuned seed-0 figures of PD, DOB and the proposed controller
  with their deviation over seeds 1..5 (notebooks/reproduce_paper.ipynb);
* ``seeds.<name>.rms`` / ``.chatter``: the fair comparison's seeds (``tuned_gains.json``) alike;
* ``heldout.*``: the largest deviation from the sweep-seed-0 figure over held-out sweep seeds
  0..3 (64 joints each, :func:`fricjax.compare.score_heldout`,
  :func:`fricjax.app.reproduce.heldout_values`); the demo's 16-joint sweep medians alike
  (tests/test_demo.py);
* ``sweep1000.gradient.*``: twice the bootstrap standard error of the quantile over the 1000
  joints (2000 resamples, numpy's default_rng(0)).

Prints one JSON object ``{name: {"value", "spread"}}``. About 10 minutes on 2 cores.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from fricjax import formats
from fricjax import sweep as sw
from fricjax.app.reproduce import HELDOUT_NAMES, heldout_values
from fricjax.app.tuning_demo import GRADIENT_TUNED_PATH
from fricjax.compare import TUNED_V2_PATH, load_seeds, load_v2, score_heldout, score_seeds
from fricjax.controllers.serialize import controller_for
from fricjax.design.synthesize import controller_from_json
from fricjax.plant import paper_joint
from fricjax.reference import paper_reference

SEEDS = (0, 1, 2, 3, 4, 5)
NAMES = HELDOUT_NAMES


def _seed_spread(joint, c, gains, ref, what="rms"):
    """(seed-0 figure, max |figure_s - figure_0| over SEEDS) of ``gains`` on the nominal joint
    (``what``: ``"rms"`` [rad] or ``"chatter"`` [N m])."""
    r = np.asarray(score_seeds(joint, c, [gains], ref, SEEDS)[0][what])
    return float(r[0]), float(np.max(np.abs(r - r[0])))


def _bootstrap(x, q, n=2000):
    """Twice the bootstrap standard error of the ``q`` quantile of ``x``."""
    rng = np.random.default_rng(0)
    idx = rng.integers(0, len(x), (n, len(x)))
    return float(2 * np.std(np.quantile(x[idx], q, axis=1)))


def main(folder=None) -> dict:
    joint, ref = paper_joint(), paper_reference()
    v2_path = TUNED_V2_PATH if folder is None else Path(folder) / "tuned_v2.json"
    grad_path = GRADIENT_TUNED_PATH if folder is None else Path(folder) / "gradient_tuned.json"
    d = load_v2(v2_path)
    out = {}
    for n in NAMES:
        for mode in ("robust", "nominal"):
            c, g = d["controllers"][n][mode]
            v, s = _seed_spread(joint, c, g, ref)
            out[f"seed0.{n}.{mode}"] = {"value": v, "spread": s}
        out[f"v2.{n}.rms"] = out[f"seed0.{n}.robust"]
        out[f"v2.{n}.nominal_rms"] = out[f"seed0.{n}.nominal"]
    seeds = load_seeds(None if folder is None else Path(folder) / "tuned_gains.json")
    for n, g in seeds.items():
        v, s = _seed_spread(joint, controller_for(g), g, ref)
        out[f"seeds.{n}.rms"] = {"value": v, "spread": s}
        v, s = _seed_spread(joint, controller_for(g), g, ref, "chatter")
        out[f"seeds.{n}.chatter"] = {"value": v, "spread": s}
    gg = controller_from_json(formats.read("tuned", grad_path))
    v, s = _seed_spread(joint, controller_for(gg), gg, ref)
    out["gradient.proposed.rms"] = {"value": v, "spread": s}

    st = d["settings"]
    ctrls = {n: d["controllers"][n]["robust"] for n in NAMES}
    held = [heldout_values(score_heldout(ctrls, st["heldout_samples"], s, width=st["width"])[1])
            for s in range(4)]  # fmt: skip
    demo = [sw.summarize(sw.run_sweep(ctrls, 16, joint=joint, reference=ref, seed=s,
                                      progress=False)) for s in range(4)]  # fmt: skip
    for k in held[0]:
        out[k] = {"value": held[0][k], "spread": max(abs(h[k] - held[0][k]) for h in held)}
    for n in NAMES:
        m = [x["controllers"][n]["rms_median"] for x in demo]
        out[f"demo_sweep16.{n}.median"] = {"value": m[0], "spread": max(abs(x - m[0]) for x in m)}

    res = sw.run_sweep({"proposed": (controller_for(gg), gg)}, 1000, sw.default_spec(0.2),
                       seed=0, progress=False)  # fmt: skip
    for metric, field in (("", "rms"), ("chatter_", "chatter")):
        x = np.asarray(getattr(res.metrics, field))[:, 0]
        for q, qn in ((0.5, "median"), (0.95, "p95")):
            out[f"sweep1000.gradient.{metric}{qn}"] = {
                "value": float(np.quantile(x, q)), "spread": _bootstrap(x, q)}  # fmt: skip
    return out


if __name__ == "__main__":
    print(json.dumps(main(sys.argv[1] if len(sys.argv) > 1 else None), indent=1))
