"""Certified gradient tuner vs Nelder-Mead and CMA-ES, same objective, same start, equal wall time.

Problems (built-in joint, Table II's gains as the start, the 13 default coordinates of the
proposed controller: ``l_i, k_p, k_d, k_z, kappa'_i``; paper trajectory shortened to
``--duration`` s, scored over [0.5, end]; the fair comparison's chatter bound on every plant):

* ``nominal``: the nominal joint;
* ``robust``: ``--plants`` plants (the joint and draws of ``tune.sweep.default_spec``, +-20%),
  CVaR of the worst quarter.

Every method minimizes the same compiled objective (``BatchObjective.evaluate``) restricted to
the certified set (the tuner's default, the sampled-loop check ``SampledCertificate`` over the
+-20 % box; the start, Table II's gains, is outside it and is restored once, by re-synthesizing
its (k_p, k_d) (and k_z over its outer grid), before any method runs, so all three start from
the same certified point): the
gradient tuner (its trust region restarted at the initial radius whenever it converges, as
Nelder-Mead is restarted when its simplex collapses) accepts only
certified iterates; Nelder-Mead (scipy, initial simplex steps log 2 as the fair comparison) and
CMA-ES (``cma``, sigma0 0.3, 0.1 and 0.03: each its own run with the whole budget, the best
of them is the baseline; default population, the population evaluated as one vmapped batch)
see an extreme barrier: a point whose cost would beat the best certified cost so far is
certified, and costs 1 rad if it fails (points that would not improve the best are not checked,
which only saves the derivative-free methods time). Their figure is the best certified cost.

Interleaving. The three methods run in three threads that pass one baton: only the holder runs,
each method yields after every evaluation (Nelder-Mead), generation (CMA-ES) or iteration
(gradient), and each method's clock counts only the time it held the baton, so load changes on
the shared machine hit all three alike. Each method gets ``--budget-*`` seconds of its own
clock. Compile time is spent before (warm-up of every batch shape). Forward-pass equivalents =
clock / median forward pass of one candidate (measured before and after).

Figures per problem: final best certified cost at equal wall time; the wall time each method
takes to reach the best derivative-free final cost; ``time_ratio`` = gradient time to reach it /
the time the best derivative-free method took to reach its own final cost. Robust: median and
95th percentile RMS of each result on held-out plants (32 new draws, 2 new noise seeds).
The last line is JSON.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import threading
import time

import jax
import jax.numpy as jnp
import numpy as np


class Baton:
    """Round-robin turns between threads; per-thread clocks of the time holding the baton."""

    def __init__(self, names):
        self.names = list(names)
        self.active = list(names)
        self.turn = self.names[0]
        self.cv = threading.Condition()
        self.clock = dict.fromkeys(names, 0.0)
        self.t_in = {}

    def acquire(self, name):
        with self.cv:
            self.cv.wait_for(lambda: self.turn == name)
        self.t_in[name] = time.perf_counter()

    def _next(self, name):
        i = self.active.index(name)
        return self.active[(i + 1) % len(self.active)]

    def yield_(self, name):
        self.clock[name] += time.perf_counter() - self.t_in[name]
        with self.cv:
            self.turn = self._next(name)
            self.cv.notify_all()
        self.acquire(name)

    def leave(self, name):
        self.clock[name] += time.perf_counter() - self.t_in[name]
        with self.cv:
            nxt = self._next(name) if len(self.active) > 1 else None
            self.active.remove(name)
            self.turn = nxt
            self.cv.notify_all()

    def now(self, name):
        return self.clock[name] + time.perf_counter() - self.t_in[name]


class Budget(Exception):
    pass


def reach_time(trace, target):
    """First clock time at which the best cost of ``trace [(t, best)]`` is <= target."""
    for t, c in trace:
        if c <= target * (1 + 1e-12):
            return t
    return None


def run_problem_bench(name, prob, budget, popsize, seed, load, sigmas=(0.3, 0.1, 0.03)):
    import cma
    from fricjax.tune.derivative_free import own_randn
    from fricjax.tune.objective import DIVERGED_COST
    from fricjax.tune.optimizer import check
    from fricjax.tune.tuner import concrete_gains, run_problem
    from scipy.optimize import minimize

    obj, lay, g0 = prob.objective, prob.layout, prob.start
    certify = prob.certifier[0]
    x0 = prob.x_starts[0]
    P = x0.size
    from fricjax.tune.optimizer import candidates_per_row

    K = candidates_per_row(prob.settings, lay)
    zero = lambda n: jnp.zeros(n, int)  # noqa: E731

    def fwd(X):
        e = obj.evaluate(jnp.asarray(np.atleast_2d(X)), zero(np.atleast_2d(X).shape[0]))
        return np.asarray(e.cost)

    # --- warm-up: every batch shape used below, then the forward time of one candidate ----
    t = time.perf_counter()
    for n in sorted({1, K, popsize}):
        fwd(np.repeat(x0[None], n, 0))
    jax.block_until_ready(obj.model(jnp.asarray(x0[None]), zero(1)))
    compile_s = time.perf_counter() - t

    def t_forward():
        ts = []
        for _ in range(3):
            t = time.perf_counter()
            fwd(x0[None])
            ts.append(time.perf_counter() - t)
        return float(np.median(ts))

    def t_model():
        ts = []
        for _ in range(3):
            t = time.perf_counter()
            jax.block_until_ready(obj.model(jnp.asarray(x0[None]), zero(1)))
            ts.append(time.perf_counter() - t)
        return float(np.median(ts))

    tf0, tm0 = t_forward(), t_model()
    tK = []
    for _ in range(3):
        t = time.perf_counter()
        fwd(np.repeat(x0[None], K, 0))
        tK.append(time.perf_counter() - t)
    load.append(os.getloadavg()[0])
    cma_names = [f"cma{sg:g}" for sg in sigmas]
    baton = Baton(["grad", "nm", *cma_names, "best"])
    out = {}

    def barrier_tracker(meth):
        best = {"c": math.inf, "x": None}
        trace = [(0.0, math.inf)]
        stats = {"evals": 0, "cert": 0}

        def score(X, costs):
            costs = np.array(costs, float)
            stats["evals"] += len(costs)
            for i in np.argsort(costs):
                if not costs[i] < best["c"]:
                    break
                stats["cert"] += 1
                ok = bool(check(certify, [concrete_gains(g0, lay, X[i])]).ok[0])
                if ok:
                    best["c"], best["x"] = float(costs[i]), np.array(X[i])
                    break
                costs[i] = DIVERGED_COST
            # points after the improving one that would beat it are not needed: best is kept
            trace.append((baton.now(meth), best["c"]))
            return costs

        return best, trace, stats, score

    def run_nm():
        baton.acquire("nm")
        best, trace, stats, score = barrier_tracker("nm")

        def f(x):
            if baton.now("nm") > budget:
                raise Budget
            c = score(x[None], fwd(x[None]))[0]
            baton.yield_("nm")
            return c

        xs, step = x0, math.log(2.0)
        try:
            while True:  # restart around the best point if the simplex collapses in budget
                simplex = np.vstack([xs] + [xs + step * np.eye(P)[i] for i in range(P)])
                minimize(
                    f,
                    xs,
                    method="Nelder-Mead",
                    options={
                        "maxfev": 10**6,
                        "initial_simplex": simplex,
                        "xatol": 1e-6,
                        "fatol": 1e-12,
                    },
                )
                xs, step = (best["x"] if best["x"] is not None else x0), 0.25
        except Budget:
            pass
        baton.leave("nm")
        out["nm"] = dict(best=best, trace=trace, stats=stats)

    def run_cma(name, sigma):
        baton.acquire(name)
        best, trace, stats, score = barrier_tracker(name)
        es = cma.CMAEvolutionStrategy(
            x0,
            sigma,
            {
                "popsize": popsize,
                "randn": own_randn(seed + 1),
                "verbose": -9,
                "tolx": 1e-12,
                "tolfun": 1e-14,
                "tolstagnation": 10**6,
            },
        )
        while baton.now(name) <= budget and not es.stop():
            X = np.array(es.ask())
            c = score(X, fwd(X))
            es.tell(list(X), list(c))
            baton.yield_(name)
        baton.leave(name)
        out[name] = dict(best=best, trace=trace, stats=stats, stop=dict(es.stop()))

    def run_grad():
        baton.acquire("grad")
        trace = []

        class Hook:  # called by the search after every iteration: record, pass the baton
            def update(self, n):
                pass

            def set_postfix(self, **kw):
                trace.append((baton.now("grad"), float(kw["cost"])))
                baton.yield_("grad")

        res = run_problem(prob, progress=Hook(), stop=lambda: baton.now("grad") > budget)
        baton.leave("grad")
        # the start's cost is known once it is certified and evaluated (its time_s: the
        # gradient held the baton throughout that phase)
        trace.insert(0, (res.history[0]["time_s"], res.history[0]["cost"]))
        out["grad"] = dict(res=res, trace=trace)

    def run_best_():
        from fricjax.tune.portfolio import run_best

        baton.acquire("best")

        class Hook:  # pass the baton after every iteration / evaluation
            def update(self, n):
                baton.yield_("best")

            def set_postfix(self, **kw):
                pass

        res = run_best(prob, budget, seed=seed, clock=lambda: baton.now("best"), progress=Hook())[0]
        baton.leave("best")
        out["best"] = dict(res=res)

    threads = [threading.Thread(target=f) for f in (run_grad, run_nm, run_best_)] + [
        threading.Thread(target=run_cma, args=(nm_, sg)) for nm_, sg in zip(cma_names, sigmas)
    ]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    load.append(os.getloadavg()[0])
    tf1 = t_forward()
    tf = float(np.median([tf0, tf1]))
    res = out["grad"]["res"]
    all_cert = all(h["certified"] for h in res.history)
    # CMA-ES: the best of its step sizes is the baseline (each ran the whole budget)
    cma_by_sigma = {sg: out[nm_]["best"]["c"] for nm_, sg in zip(cma_names, sigmas)}
    best_cma = cma_names[int(np.argmin(list(cma_by_sigma.values())))]
    out["cma"] = out[best_cma]
    clock_all = dict(baton.clock)
    baton.clock = {"grad": clock_all["grad"], "nm": clock_all["nm"], "cma": clock_all[best_cma]}
    finals = {
        "grad": float(res.cost_final),
        "nm": out["nm"]["best"]["c"],
        "cma": out["cma"]["best"]["c"],
    }
    best_res = out["best"]["res"]
    best_ok = bool(check(certify, [best_res.gains]).ok[0])
    clocks = dict(baton.clock)
    best_df = min(("nm", "cma"), key=lambda m: finals[m])
    target = finals[best_df]
    t_df = reach_time(out[best_df]["trace"], target)
    # the gradient's trace: (time, best certified cost) after each iteration
    gtrace = out["grad"]["trace"]
    t_g = reach_time(gtrace, target)
    reach = {
        "grad": t_g,
        "nm": reach_time(out["nm"]["trace"], target),
        "cma": reach_time(out["cma"]["trace"], target),
    }
    # equal-time figures: each method's best cost at the shortest of the three clocks
    t_eq = min(clocks.values())

    def at(trace, t):
        c = [b for (s, b) in trace if s <= t]
        return min(c) if c else math.inf

    eq = {
        "grad": at(gtrace, t_eq),
        "nm": at(out["nm"]["trace"], t_eq),
        "cma": at(out["cma"]["trace"], t_eq),
    }
    print(f"\n== {name}: {prob.objective.n_plants} plant(s), budget {budget:g} s per method ==")
    print(
        f"  compile {compile_s:.1f} s; forward pass {tf * 1e3:.0f} ms (before {tf0 * 1e3:.0f}, "
        f"after {tf1 * 1e3:.0f}); jacfwd model {tm0 * 1e3:.0f} ms = {tm0 / tf0:.2f} fwd; "
        f"batch of {K} candidates {np.median(tK) * 1e3:.0f} ms = {np.median(tK) / tf0:.2f} fwd"
    )
    for m in ("grad", "nm", "cma"):
        extra = (
            f"{res.n_sims} runs + {res.n_model_runs} with tangents, {res.n_lmi} LMI checks, "
            f"{len(res.history) - 1} accepted iterates, all certified: {all_cert}"
            if m == "grad"
            else f"{out[m]['stats']['evals']} evaluations, {out[m]['stats']['cert']} LMI checks"
        )
        rt = reach[m]
        print(
            f"  {m:4s}: clock {clocks[m]:6.1f} s = {clocks[m] / tf:6.0f} fwd-equiv; final "
            f"{finals[m]:.5g}; at {t_eq:.1f} s {eq[m]:.5g}; reaches {target:.5g} at "
            f"{'never' if rt is None else f'{rt:.1f} s'}; {extra}"
        )
    ratio = None if (t_g is None or not t_df) else t_g / t_df
    print(
        f"  best derivative-free: {best_df} {target:.5g} reached at {t_df:.1f} s; gradient "
        f"reaches it at {'never' if t_g is None else f'{t_g:.1f} s'}: time_ratio "
        f"{'n/a' if ratio is None else f'{ratio:.3f}'}"
    )
    print(
        f"  best: clock {clock_all['best']:6.1f} s; final {best_res.cost_final:.5g} (certified: "
        f"{best_ok}); {best_res.stopped}"
    )
    xs = {"grad": res.x, "nm": out["nm"]["best"]["x"], "cma": out["cma"]["best"]["x"]}
    xs["best"] = best_res.x
    own = {m: reach_time(out[m]["trace"], finals[m]) for m in ("nm", "cma")}
    own["grad"] = reach_time(gtrace, finals["grad"])
    return {
        "best_final": float(best_res.cost_final),
        "best_certified": best_ok,
        "time_to_own_final_s": own,
        "grad_final": finals["grad"],
        "nm_final": finals["nm"],
        "cma_final": finals["cma"],
        "cma_final_by_sigma": cma_by_sigma,
        "cma_sigma": float(best_cma[3:]),
        "time_ratio": ratio,
        "best_df": best_df,
        "equal_time_s": t_eq,
        "grad_at_equal_time": eq["grad"],
        "nm_at_equal_time": eq["nm"],
        "cma_at_equal_time": eq["cma"],
        "grad_time_to_best_df_s": t_g,
        "nm_time_to_best_df_s": reach["nm"],
        "cma_time_to_best_df_s": reach["cma"],
        "df_time_to_own_final_s": t_df,
        "clock_s": clock_all,
        "forward_ms": tf * 1e3,
        "model_over_forward": tm0 / tf0,
        "batch_over_forward": float(np.median(tK) / tf0),
        "fwd_equivalents": {m: clocks[m] / tf for m in clocks},
        "grad_all_certified": all_cert,
        "grad_runs": res.n_sims,
        "grad_model_runs": res.n_model_runs,
        "grad_lmi_checks": res.n_lmi,
        "nm_evals": out["nm"]["stats"]["evals"],
        "cma_evals": out["cma"]["stats"]["evals"],
        "compile_s": compile_s,
        # (own clock [s], best certified cost) after each step of each method: what a race
        # of any turn rule would get (benchmarks/race_rules.py replays them)
        "traces": {
            "grad": gtrace,
            "nm": out["nm"]["trace"],
            **{nm_: out[nm_]["trace"] for nm_ in cma_names},
        },  # fmt: skip
    }, xs


def held_out(prob, xs, ref, n=32, seed=2027):
    """Median and p95 RMS of each method's gains on ``n`` new plants x 2 new noise seeds."""
    from fricjax.tune.objective import make_batch_objective
    from fricjax.tune.plants import plant_joints

    from fricjax.metrics import default_chatter_bound
    from fricjax.plant import paper_joint

    j = paper_joint()
    plants = plant_joints(j, n + 1, seed=seed)[1:]
    ob = make_batch_objective(
        [prob.start],
        [plants],
        prob.layout,
        ref,
        seeds=2,
        key=jax.random.PRNGKey(seed),
        chatter_bound=default_chatter_bound(j),
    )
    names = [m for m in xs if xs[m] is not None]
    X = np.stack([xs[m] for m in names])
    e = ob.evaluate(jnp.asarray(X), jnp.zeros(len(names), int))
    r = np.asarray(e.rms_runs)
    out = {}
    for i, m in enumerate(names):
        out[m] = {
            "median": float(np.median(r[i])),
            "p95": float(np.quantile(r[i], 0.95)),
            "worst_chatter_ratio": float(np.asarray(e.chatter)[i]),
            "diverged": int(np.asarray(e.diverged)[i]),
        }
        print(
            f"  held-out {m:4s}: RMS median {out[m]['median']:.4g} p95 {out[m]['p95']:.4g} rad, "
            f"worst chatter/bound {out[m]['worst_chatter_ratio']:.3f}, diverged "
            f"{out[m]['diverged']}"
        )
    return out


def certified_start(prob, seed=0):
    """``prob`` with its start moved into the certified set (once, for every method); ``seed``
    > 0 first perturbs the start as ``build_problem(starts=2, seed=seed)``'s second start
    (``fricjax.tune.tuner.start_offsets``: log fields by a factor in [1/2, 2], ``l`` by
    +-50 %)."""
    from fricjax.tune.optimizer import check
    from fricjax.tune.tuner import concrete_gains, start_offsets

    cert, x0 = prob.certifier[0], prob.x_starts[0]
    if seed:
        x0 = start_offsets(prob.layout, x0, 2, seed=seed)[1]
        prob = prob._replace(x_starts=x0[None])
    if check(cert, [concrete_gains(prob.start, prob.layout, x0)]).ok[0]:
        return prob
    t = time.perf_counter()
    xr, _, _, reason = cert.restore(x0)
    if xr is None:
        raise SystemExit(f"the start cannot be certified: {reason}")
    from fricjax.tune.optimizer import best_of, candidates_per_row

    n = candidates_per_row(prob.settings, prob.layout)
    xr = best_of(prob.objective, np.atleast_2d(xr), 0, n)  # as the search does
    print(f"start restored into the certified set in {time.perf_counter() - t:.1f} s")
    return prob._replace(x_starts=np.asarray(xr)[None])


def spread(runs, key):
    """``{method: {median, min, max}}`` of ``runs[i][key][method]`` over the seeds."""
    out = {}
    for m in runs[0][key]:
        v = [r[key][m] for r in runs if r[key][m] is not None]
        out[m] = (
            {"median": float(np.median(v)), "min": float(np.min(v)), "max": float(np.max(v))}
            if v
            else None
        )
    return out


def summarize_seeds(name, runs):
    """Per method (grad, nm, cma, best) the median and min/max over the seeds of the final
    certified cost, the clock and the time each took to reach its own final cost; the wins."""
    for r in runs:
        r["finals"] = {m: r[f"{m}_final"] for m in ("grad", "nm", "cma", "best")}
        r["clocks"] = {
            "grad": r["clock_s"]["grad"],
            "nm": r["clock_s"]["nm"],
            "cma": r["clock_s"][f"cma{r['cma_sigma']:g}"],
            "best": r["clock_s"]["best"],
        }
        r["own"] = {**r["time_to_own_final_s"], "best": r["clock_s"]["best"]}
    wins = dict.fromkeys(runs[0]["finals"], 0)
    for r in runs:
        wins[min(r["finals"], key=r["finals"].get)] += 1
    summ = {
        "final_cost": spread(runs, "finals"),
        "clock_s": spread(runs, "clocks"),
        "time_to_own_final_s": spread(runs, "own"),
        "wins": wins,
    }
    print(f"\n== {name} over {len(runs)} seeds: final certified cost median [min, max] ==")
    for m, v in summ["final_cost"].items():
        t = summ["time_to_own_final_s"][m]
        reached = "n/a" if t is None else f"{t['median']:.1f} s [{t['min']:.1f}, {t['max']:.1f}]"
        print(
            f"  {m:4s}: {v['median']:.5g} [{v['min']:.5g}, {v['max']:.5g}]; reached at "
            f"{reached}; lowest on {wins[m]} seed(s)"
        )
    return summ


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=4.0, help="trajectory [s]")
    ap.add_argument("--budget-nominal", type=float, default=30.0, help="s per method")
    ap.add_argument("--budget-robust", type=float, default=60.0, help="s per method")
    ap.add_argument("--plants", type=int, default=8)
    ap.add_argument("--popsize", type=int, default=None, help="CMA-ES population")
    ap.add_argument(
        "--seeds",
        default="0,1,2",
        help="seeds, each a repeat of every method: the start perturbation (0: Table II's "
        "gains; s > 0: start_offsets' seeded perturbation, restored into the certified set) and "
        "CMA-ES's seed",
    )
    ap.add_argument("--only", choices=("nominal", "robust"), default=None)
    ap.add_argument(
        "--cma-sigma", default="0.3,0.1,0.03", help="CMA-ES step sizes, each a run; the best counts"
    )
    ap.add_argument("--no-held-out", action="store_true", help="skip the robust held-out score")
    args = ap.parse_args()
    sigmas = tuple(float(v) for v in args.cma_sigma.split(","))
    seeds = [int(v) for v in args.seeds.split(",")]

    from fricjax.tune.tuner import TuneSettings, build_problem

    import fricjax  # noqa: F401  (float64)
    from fricjax.reference import paper_reference

    ref = paper_reference(duration=args.duration)
    P = 13
    popsize = args.popsize or 4 + int(3 * math.log(P))
    load = [os.getloadavg()[0]]
    print(f"load average (1 min) at start: {load[0]:.2f}, cores: {os.cpu_count()}")
    result = {"benchmark": "tune", "duration_s": args.duration, "popsize": popsize,
              "seeds": seeds}  # fmt: skip
    steps = 10**6  # the wall-time budget stops the gradient tuner
    settings = TuneSettings(steps=steps, restarts=steps)
    problems = {
        "nominal": (dict(reference=ref, settings=settings), args.budget_nominal),
        "robust": (
            dict(reference=ref, plants=args.plants, robust="cvar", settings=settings),
            args.budget_robust,
        ),
    }
    for name, (kw, budget) in problems.items():
        if args.only not in (None, name):
            continue
        base = build_problem(**kw)
        runs = []
        for sd in seeds:
            print(f"\n-- {name}, seed {sd} --")
            prob = certified_start(base, sd)
            r, xs = run_problem_bench(name, prob, budget, popsize, sd, load, sigmas)
            if name == "robust" and not args.no_held_out:
                r["held_out"] = held_out(prob, xs, ref)
            r["seed"] = sd
            runs.append(r)
        result[name] = {"runs": runs, "over_seeds": summarize_seeds(name, runs)}
    result["load_average"] = load
    print(f"load average (1 min) during the run: {load}")
    print(json.dumps(result))


if __name__ == "__main__":
    main()
