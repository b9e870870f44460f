"""Benchmark of a controller step outside the scan (issue 19): the Python runner and the C export.

Per controller kind (PD, DOB order 2, the proposed fuzzy observer on 7 nodes; Table II gains on
the built-in joint), side by side in one run, on the same 1000 observations of a closed loop:

* ``runner``: :class:`fricjax.runner.Runner` (flat state, one array in, one out), per call;
* ``pytree``: the same jitted ``controller.step`` called with a pytree state and a numpy
  observation, the effort read with ``float`` (the plain way);
* ``asarray``: as ``pytree`` with every ``Observation`` field built with ``jnp.asarray`` (what
  a loop does without being told; the issue measured ~0.22 ms a period);
* ``floor``: a jitted function with the runner's inputs and output and a trivial body (one
  add): what any jitted call costs on this machine, the runner's lower bound;
* ``crunner``: :class:`fricjax.export_c.CRunner`, the exported C step called from Python
  through ``ctypes`` behind the runner's interface;
* ``c``: the exported C step (``fricjax export-c``, ``cc -std=c99 -O2``), timed inside C over
  ``--c-calls`` calls (``clock_gettime``), so the pipe and process costs are not counted.

Every timing is the median of ``--repeats`` runs after a warm-up (compile time apart). The
machine is shared: read the ratios, which are measured in the same run. Ends with one JSON line.

    python benchmarks/bench_runner.py [--repeats 5] [--calls 1000] [--c-calls 2000000]
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import fricjax  # noqa: F401  (float64)
from fricjax.controllers import TABLE2_PD, controller_for, table2_proposed
from fricjax.controllers.presets import table2_dob
from fricjax.export_c import controller_c
from fricjax.plant import paper_joint
from fricjax.reference import paper_reference
from fricjax.runner import Runner
from fricjax.simulate import Observation, simulate

BENCH_C = r"""
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "fricjax_controller.h"

int main(int argc, char **argv)
{
    long calls = atol(argv[1]), n = 0, i, k;
    static double x[100000][7];
    fricjax_controller_state s;
    fricjax_observation o;
    struct timespec a, b;
    double sink = 0.0;
    while (n < 100000 && scanf("%lf,%lf,%lf,%lf,%lf,%lf,%lf", &x[n][0], &x[n][1], &x[n][2],
                               &x[n][3], &x[n][4], &x[n][5], &x[n][6]) == 7) ++n;
    o.t = x[0][0]; o.dt = x[0][1]; o.q = x[0][2]; o.qd = x[0][3];
    o.q_ref = x[0][4]; o.qd_ref = x[0][5]; o.qdd_ref = x[0][6];
    fricjax_controller_init(&s, &o);
    clock_gettime(CLOCK_MONOTONIC, &a);
    for (i = 0, k = 0; i < calls; ++i, k = (k + 1 == n) ? 0 : k + 1) {
        o.t = x[k][0]; o.dt = x[k][1]; o.q = x[k][2]; o.qd = x[k][3];
        o.q_ref = x[k][4]; o.qd_ref = x[k][5]; o.qdd_ref = x[k][6];
        sink += fricjax_controller_step(&s, &o);
    }
    clock_gettime(CLOCK_MONOTONIC, &b);
    printf("%.6f %g\n", ((b.tv_sec - a.tv_sec) * 1e9 + (b.tv_nsec - a.tv_nsec)) / calls, sink);
    return 0;
}
"""


def observations(n):
    joint = paper_joint()
    ref = paper_reference(duration=n * 1e-3 - 1e-9)
    tr = simulate(joint, controller_for(TABLE2_PD), TABLE2_PD, ref)
    cols = (ref.t, jnp.full_like(ref.t, 1e-3), tr.q_meas, tr.qd_meas, ref.q, ref.qd, ref.qdd)
    return np.stack([np.asarray(c) for c in cols], axis=1)[:n]


def time_loop(fn, rows, repeats):
    fn(rows[:50])  # warm-up (compiles)
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(rows)
        ts.append((time.perf_counter() - t0) / len(rows))
    return float(np.median(ts))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--calls", type=int, default=1000)
    ap.add_argument("--c-calls", type=int, default=2_000_000)
    args = ap.parse_args(argv)
    rows = observations(args.calls)
    joint = paper_joint()
    kinds = {"pd": TABLE2_PD, "dob": table2_dob(joint), "proposed": table2_proposed(joint)}
    cc = shutil.which("cc")
    res = {"benchmark": "runner", "calls": len(rows), "repeats": args.repeats}
    floor = jax.jit(lambda sv, x: sv + x[0])

    def run_floor(rs):
        sv = jnp.zeros(2)
        for row in rs:
            sv = floor(sv, row)
            float(np.asarray(sv)[-1])

    t_f = time_loop(run_floor, rows, args.repeats)
    res["floor_us"] = t_f * 1e6
    print(f"floor     jitted call with the runner's I/O, trivial body: {t_f * 1e6:.1f} us/call")
    for name, gains in kinds.items():
        r = Runner(gains)

        def run_runner(rs, r=r):
            r.reset(*rs[0, [0, 2, 3, 4, 5, 6]])
            for row in rs:
                r.step_row(row)

        c = controller_for(gains)
        jstep = jax.jit(lambda s, o, c=c, g=gains: c.step(g, s, o)[:2])

        def run_pytree(rs, c=c, g=gains, jstep=jstep):
            s = c.init(g, Observation(*rs[0]))
            for row in rs:
                s, tau = jstep(s, Observation(*row))
                float(tau)

        def run_asarray(rs, c=c, g=gains, jstep=jstep):
            s = c.init(g, Observation(*rs[0]))
            for row in rs:
                s, tau = jstep(s, Observation(*(jnp.asarray(x) for x in row)))
                float(tau)

        t_r = time_loop(run_runner, rows, args.repeats)
        t_p = time_loop(run_pytree, rows, args.repeats)
        t_a = time_loop(run_asarray, rows, args.repeats)
        res[f"{name}_runner_us"] = t_r * 1e6
        res[f"{name}_pytree_us"] = t_p * 1e6
        res[f"{name}_asarray_us"] = t_a * 1e6
        res[f"{name}_runner_over_floor"] = t_r / t_f
        line = (
            f"{name:9s} runner {t_r * 1e6:8.1f} us/call ({t_r / t_f:.2f}x floor)   "
            f"pytree {t_p * 1e6:8.1f} us "
            f"({t_p / t_r:.2f}x)   asarray {t_a * 1e6:8.1f} us ({t_a / t_r:.2f}x)"
        )
        if cc:
            from fricjax.export_c import CRunner

            cr = CRunner(gains)

            def run_crunner(rs, cr=cr):
                cr.reset(*rs[0, [0, 2, 3, 4, 5, 6]])
                for row in rs:
                    cr.step_row(row)

            t_cr = time_loop(run_crunner, rows, args.repeats)
            res[f"{name}_crunner_us"] = t_cr * 1e6
            line += f"   CRunner {t_cr * 1e6:6.2f} us ({t_r / t_cr:.0f}x faster)"
            with tempfile.TemporaryDirectory() as tmp:
                tmp = Path(tmp)
                for fname, text in controller_c(gains).items():
                    (tmp / fname).write_text(text)
                (tmp / "bench.c").write_text(BENCH_C)
                exe = tmp / "bench"
                subprocess.run(
                    [cc, "-std=c99", "-O2", "-D_POSIX_C_SOURCE=199309L", "-o", str(exe)]
                    + [str(tmp / "bench.c"), str(tmp / "fricjax_controller.c"), "-lm"],
                    check=True,
                )
                text = "\n".join(",".join(repr(float(x)) for x in r_) for r_ in rows) + "\n"
                ns = []
                for _ in range(args.repeats):
                    out = subprocess.run(
                        [str(exe), str(args.c_calls)],
                        input=text,
                        capture_output=True,
                        text=True,
                        check=True,
                    )
                    ns.append(float(out.stdout.split()[0]))
                t_c = float(np.median(ns)) * 1e-9
            res[f"{name}_c_ns"] = t_c * 1e9
            res[f"{name}_runner_over_c"] = t_r / t_c
            line += f"   C {t_c * 1e9:7.1f} ns/call (runner {t_r / t_c:.0f}x)"
        print(line, flush=True)
    print(json.dumps({k: (round(v, 3) if isinstance(v, float) else v) for k, v in res.items()}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
