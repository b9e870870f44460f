"""Gradient tuner vs Nelder-Mead on the same objective and start (issue 6).

Objective: :func:`fricjax.tune.tuner.make_objective` on the built-in joint, Table II's gains as
the start, the default tuned fields (l_i, k_p, k_d, k_z, kappa'_i: 13 coordinates), the fair
comparison's chatter bound, on a shortened paper trajectory (``--duration``, default 4 s; scored
over [0.5, end]) to keep the run short. Nelder-Mead (scipy) minimizes the same function of the
same coordinates, unconstrained; the gradient tuner's steps are LMI-certified.

Counts: one Nelder-Mead evaluation = 1 simulation; one gradient evaluation (``jax.jacfwd``,
all 13 tangents in one pass) = 1 simulation-with-tangents; both are printed with the wall
time per evaluation (after warm-up, median of repeats) and the compile times apart. Also
measured: reverse mode (``jax.grad``) per evaluation. Ends with one JSON line.
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import jax.numpy as jnp
import numpy as np


def timed(fn, x, repeats=3):
    t = time.perf_counter()
    jax.block_until_ready(fn(x))
    first = time.perf_counter() - t
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(fn(x))
        ts.append(time.perf_counter() - t)
    return first, float(np.median(ts))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=4.0)
    ap.add_argument("--nm-budget", type=int, default=300)
    ap.add_argument("--steps", type=int, default=40)
    args = ap.parse_args()

    from fricjax.tune.tuner import TuneSettings, build_problem, make_objective, run_problem
    from scipy.optimize import minimize

    import fricjax  # noqa: F401  (float64)
    from fricjax.reference import paper_reference

    ref = paper_reference(duration=args.duration)
    prob = build_problem(reference=ref, settings=TuneSettings(steps=args.steps))
    x0 = prob.x_starts[:1]
    P = x0.shape[1]
    obj = prob.objective

    c_f, t_f = timed(lambda x: obj.value(x)[0], jnp.asarray(x0))
    c_g, t_g = timed(lambda x: obj.value_and_grad(x)[1], jnp.asarray(x0))
    from fricjax.compare import default_chatter_bound
    from fricjax.plant import paper_joint

    rev = make_objective(
        [paper_joint()],
        prob.start,
        prob.layout,
        ref,
        chatter_bound=default_chatter_bound(paper_joint()),
        mode="reverse",
    )
    c_r, t_r = timed(lambda x: rev.value_and_grad(x)[1], jnp.asarray(x0))
    g_f = np.asarray(obj.value_and_grad(jnp.asarray(x0))[1])
    g_r = np.asarray(rev.value_and_grad(jnp.asarray(x0))[1])
    print(f"objective on a {args.duration:g} s trajectory, {P} parameters")
    print(f"  forward pass            : {t_f * 1e3:8.1f} ms (compile+first {c_f:.1f} s)")
    print(
        f"  jacfwd ({P} tangents)    : {t_g * 1e3:8.1f} ms = {t_g / t_f:.2f} x forward "
        f"(compile+first {c_g:.1f} s)"
    )
    print(
        f"  grad (reverse)          : {t_r * 1e3:8.1f} ms = {t_r / t_f:.2f} x forward "
        f"(compile+first {c_r:.1f} s); max |fwd - rev| / max|g| = "
        f"{np.max(np.abs(g_f - g_r)) / np.max(np.abs(g_f)):.2e}"
    )

    # --- Nelder-Mead on the same objective --------------------------------------------------
    nm_hist, nm_x = [], []

    def f(x):
        c = float(obj.value(jnp.asarray(x[None]))[0][0])
        nm_hist.append(c)
        nm_x.append(np.array(x))
        return c

    t = time.perf_counter()
    simplex = np.vstack([x0[0]] + [x0[0] + np.log(2.0) * np.eye(P)[i] for i in range(P)])
    minimize(
        f,
        x0[0],
        method="Nelder-Mead",
        options={
            "maxfev": args.nm_budget,
            "initial_simplex": simplex,
            "xatol": 1e-4,
            "fatol": 1e-10,
        },
    )
    t_nm = time.perf_counter() - t
    nm_res_x = nm_x[int(np.argmin(nm_hist))]
    best_nm = np.minimum.accumulate(nm_hist)
    nm_final = float(best_nm[-1])

    # --- gradient tuner ---------------------------------------------------------------------
    t = time.perf_counter()
    res = run_problem(prob)
    t_gt = time.perf_counter() - t
    # simulations spent until the tuner first reached Nelder-Mead's final cost: the initial
    # evaluation plus one per evaluated candidate up to that iterate (n_sims counts them all)
    reach = next((h for h in res.history if h["cost"] <= nm_final), None)
    print(f"\nNelder-Mead: {len(nm_hist)} simulations, {t_nm:.1f} s, final cost {nm_final:.5g}")
    print(
        f"gradient tuner: {res.n_sims} simulations-with-tangents + {res.n_lmi} LMI checks, "
        f"{t_gt:.1f} s, final cost {res.cost_final:.5g} (rms {res.rms_final:.5g}), "
        f"stopped: {res.stopped}"
    )
    nm_at_grad = None
    grad_to_reach = None
    if reach is not None:
        grad_to_reach = reach["simulations"]
        print(
            f"  reached Nelder-Mead's final cost at iteration {reach['iteration']} after "
            f"{grad_to_reach} simulations-with-tangents = "
            f"{grad_to_reach / len(nm_hist):.3f} of Nelder-Mead's {len(nm_hist)}"
        )
    else:
        k = (
            int(np.argmax(best_nm <= res.cost_final)) + 1
            if np.any(best_nm <= res.cost_final)
            else None
        )
        nm_at_grad = k
        print(
            f"  did NOT reach Nelder-Mead's final cost; Nelder-Mead needed {k} simulations to "
            f"reach the gradient tuner's final cost {res.cost_final:.5g}"
        )
    # Is Nelder-Mead's (unconstrained) optimum inside the certified set?
    from fricjax.tune.tuner import concrete_gains

    nm_cert = prob.certifier.check_many([concrete_gains(prob.start, prob.layout, nm_res_x)])[0]
    print(
        f"  Nelder-Mead's best point: LMI certificate {nm_cert.status} "
        f"(feasible {nm_cert.feasible}, max Re eig of the vertices {nm_cert.max_real:.4g} 1/s)"
    )
    # The same gradient search without the LMI constraint (same objective and start)
    free = build_problem(reference=ref, settings=TuneSettings(steps=args.steps), certificate=None)
    free = free._replace(objective=obj)  # the compiled objective is the same function
    t = time.perf_counter()
    res_free = run_problem(free)
    t_free = time.perf_counter() - t
    reach_f = next((h for h in res_free.history if h["cost"] <= nm_final), None)
    print(
        f"gradient tuner without the LMI: {res_free.n_sims} simulations-with-tangents, "
        f"{t_free:.1f} s, final cost {res_free.cost_final:.5g}; reached Nelder-Mead's final "
        f"cost: {'after ' + str(reach_f['simulations']) + ' simulations' if reach_f else 'no'}"
    )
    k_f = (
        int(np.argmax(best_nm <= res_free.cost_final)) + 1
        if np.any(best_nm <= res_free.cost_final)
        else None
    )
    print(f"  Nelder-Mead needed {k_f} simulations to reach that cost")
    out = {
        "benchmark": "tune",
        "duration_s": args.duration,
        "n_params": P,
        "forward_ms": t_f * 1e3,
        "jacfwd_ms": t_g * 1e3,
        "grad_reverse_ms": t_r * 1e3,
        "jacfwd_over_forward": t_g / t_f,
        "reverse_over_forward": t_r / t_f,
        "nm_sims": len(nm_hist),
        "nm_seconds": t_nm,
        "nm_final_cost": nm_final,
        "grad_sims": res.n_sims,
        "grad_lmi_checks": res.n_lmi,
        "grad_seconds": t_gt,
        "grad_final_cost": res.cost_final,
        "grad_rms_initial": res.rms_initial,
        "grad_rms_final": res.rms_final,
        "grad_reached_nm": bool(res.cost_final <= nm_final),
        "grad_sims_to_reach_nm_final": grad_to_reach,
        "sims_ratio_to_reach": None if grad_to_reach is None else grad_to_reach / len(nm_hist),
        "nm_sims_to_reach_grad_final": nm_at_grad,
        "nm_best_certified": bool(nm_cert.feasible and nm_cert.verified),
        "free_grad_sims": res_free.n_sims,
        "free_grad_seconds": t_free,
        "free_grad_final_cost": res_free.cost_final,
        "free_grad_sims_to_reach_nm_final": None if reach_f is None else reach_f["simulations"],
        "nm_sims_to_reach_free_grad_final": k_f,
        "all_iterates_certified": all(h["feasible"] and h["verified"] for h in res.history),
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
