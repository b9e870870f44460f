"""Benchmark: the dynamic fit of the fuzzy model (eq. 9 through its lax.scan), fricjax vs
scipy.optimize.least_squares on the same residual and start (finite-difference Jacobian, as
users would run it). Prints final loss and wall time side by side (after warm-up, compile time
reported apart, median of repeats) and ends with one line of JSON.

Run: ``python benchmarks/bench_identify.py [--repeats 3]``.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--maxiter", type=int, default=40)
    args = ap.parse_args(argv)

    import jax
    from fricjax.identify import identify
    from fricjax.identify.dynamic import _levenberg_marquardt, _residual, fuzzy_problem
    from fricjax.identify.synthetic import identification_experiment
    from scipy.optimize import least_squares

    import fricjax  # noqa: F401
    from fricjax.friction import stribeck_level
    from fricjax.fuzzy import Triangular
    from fricjax.plant import paper_joint

    joint = paper_joint(ripple_amplitude=0.0)
    log, _ = identification_experiment(joint, speeds=np.geomspace(0.002, 0.5, 5), hold=2.0)
    res = identify(log, resonance=20.0, maxiter=1)  # the problem as the pipeline builds it
    p, sd = res.prep, res.stribeck_data
    nodes = np.asarray(res.dynamic.fuzzy.nodes)
    levels0 = np.asarray(stribeck_level(res.static.stribeck, nodes))
    steady = (sd.velocity, sd.friction, sd.n)
    pr, cfg = fuzzy_problem(
        nodes,
        levels0,
        res.static.stribeck.fv,
        res.sigma0,
        p.qd,
        p.dt,
        res.friction_measured,
        np.ones(len(p.qd)),
        Triangular(),
        steady,
    )
    # every node level (not the zero node's) and d0 free: the "weighted" fit
    pr = pr._replace(idx=np.flatnonzero(np.append(np.abs(nodes) > 0, True)))
    n_par = len(pr.idx)
    u0 = np.zeros(n_par)

    def run_fricjax():
        u, it, _ = _levenberg_marquardt(pr, cfg, u0, args.maxiter, None)
        r = np.asarray(jax.jit(_residual, static_argnames="cfg")(u, pr, cfg))
        return float(np.sum(r**2)), it

    t0 = time.perf_counter()
    run_fricjax()
    t_first = time.perf_counter() - t0
    times, loss_fj = [], None
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        loss_fj, it_fj = run_fricjax()
        times.append(time.perf_counter() - t0)
    t_fj = float(np.median(times))

    res_np = jax.jit(lambda u: _residual(u, pr, cfg))
    res_np(u0).block_until_ready()  # warm-up: scipy gets the compiled residual too

    def f_scipy(x):
        return np.asarray(res_np(x))

    times, loss_sp = [], None
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        sol = least_squares(f_scipy, np.zeros(n_par), jac="2-point", method="trf")
        times.append(time.perf_counter() - t0)
        loss_sp = float(np.sum(sol.fun**2))
    t_sp = float(np.median(times))

    print(f"problem: {len(p.qd)} samples, {n_par} parameters (node levels + d0)")
    print(f"{'':22s}{'loss':>14s}{'time [s]':>12s}")
    print(
        f"{'fricjax (LM, jacfwd)':22s}{loss_fj:14.6e}{t_fj:12.3f}   ({it_fj} iterations; first "
        f"call incl. compile {t_first:.2f} s)"
    )
    print(
        f"{'scipy least_squares':22s}{loss_sp:14.6e}{t_sp:12.3f}   ({sol.nfev} evaluations + "
        f"{sol.njev} FD Jacobians)"
    )
    print(f"time ratio fricjax/scipy = {t_fj / t_sp:.3f}, loss ratio = {loss_fj / loss_sp:.6f}")
    print(
        json.dumps(
            {
                "benchmark": "identify",
                "loss_fricjax": loss_fj,
                "loss_scipy": loss_sp,
                "time_fricjax": t_fj,
                "time_scipy": t_sp,
                "compile_fricjax": t_first - t_fj,
                "time_ratio": t_fj / t_sp,
            }
        )
    )


if __name__ == "__main__":
    main()
