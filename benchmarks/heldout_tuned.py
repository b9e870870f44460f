"""Held-out figures of a tuned (or synthesized) controller file on its identified joint.

    python benchmarks/heldout_tuned.py tuned.json N SEED

Draws ``N`` joints from the file's identified spec (``fricjax.sweep.identified_spec``,
the sweep's sampler, ``SEED``; use a seed other than the tuner's 0 so that no training plant is
among them), runs the file's gains on each over 10 s of the log's ``q_ref`` (one noise seed per
joint, ``fricjax.batch.simulate_batch``) and prints the RMS median and p95, the chatter median and
the share of joints at or under the drive's chatter bound (``fricjax.metrics.drive_chatter_bound``
on the same reference, as tune and the sweep of an identified joint use).
"""

import argparse
import json
import sys

import jax
import numpy as np

from fricjax.app.drive_cli import resolve_drive, resolve_reference
from fricjax.batch import simulate_batch
from fricjax.controllers.serialize import controller_for
from fricjax.design.synthesize import controller_from_json
from fricjax.metrics import chatter, drive_chatter_bound
from fricjax.params import joint_from_params
from fricjax.simulate import rms_error
from fricjax.sweep.sampling import draw_samples, perturb, validate_spec
from fricjax.sweep.specs import identified_spec

f = sys.argv[1]
n = int(sys.argv[2])
seed = int(sys.argv[3])
t = json.load(open(f))
plant = t["plant"]
a = argparse.Namespace(reference=None, drive=None)
ds, _ = resolve_drive(a, plant)
j = joint_from_params(plant, ds)
ref, _ = resolve_reference(a, plant, ds.dt, 10.0)
bound = drive_chatter_bound(j, ref)
g = controller_from_json(t)
vs = validate_spec(identified_spec(plant), j)
vals = draw_samples(vs, n, seed, joint=j)
js = [perturb(j, dict(zip(vs.names, map(float, row)))) for row in vals]
jb = jax.tree_util.tree_map(lambda *x: np.stack([np.asarray(v, float) for v in x]), *js)
keys = jax.random.split(jax.random.PRNGKey(seed + 1), n)
tr = simulate_batch(jb, controller_for(g), g, ref, keys=keys)
rms = np.asarray(rms_error(tr, 0.5))
ch = np.asarray(chatter(tr, 0.5))
div = np.asarray(tr.status.diverged)
print(
    f,
    "n",
    n,
    "seed",
    seed,
    "bound",
    bound,
    f"rms median {np.median(rms):.4g} p95 {np.percentile(rms, 95):.4g}",
    f"chatter median {np.median(ch):.4g}, held on {100 * np.mean(ch <= bound):.1f}%",
    "diverged",
    int(div.sum()),
)
