"""Benchmark: one LMI feasibility check on 28 vertices, cold (cvxpy build + solve) vs re-solve.

Vertices: the paper's form (7 local models x 4 box corners, see tests/test_lmi.py and
docs/lmi.md), gamma = 1e3, pole disk 6e4 rad/s. Cold = ``lmi.synthesize`` (build, solve,
verify); re-solve = ``FeasibilityChecker.check`` (direct conic data + clarabel, verify) and the
cvxpy-Parameter backend, and the barrier backend (phase-I log-det barrier from the last
certificate, clarabel fallback when undecided). Median over repeats after one warm-up.
Sampled certificate (``fricjax.design.lmi_sampled.certify_sampled``, the tuner's per-candidate
check):
one candidate over every vertex of the default +-20 % box (the synthesized proposed controller
on the built-in joint), cold (vertices built) and warm (cached vertices, one batched eigenvalue
call), and a batch of 16 candidates per call. Common P (``fricjax.design.common_lyapunov``, the
tuner's ``--certificate common``) on the same vertices: the fast check of one candidate against a
kept P (closed loops + one batched Cholesky; target <= 20 ms warm) and one full SDP solve (target
<= 60 s).
Last line: one JSON object.
"""

from __future__ import annotations

import json
import time

import numpy as np

from fricjax.design import lmi

SIGMA0 = 1e4
NODES = np.array([-0.5, -0.1, -0.01, 0.0, 0.01, 0.1, 0.5])
LEVELS = np.array([0.1, 0.08, 0.05, 0.05, 0.05, 0.08, 0.1])
L = np.array([0.0, -0.5, -1.5, -4.5, -1.5, 0.5, 0.0])


def vertices(scale=1.0):
    """The 28 paper vertices; ``scale`` multiplies the observer gains l_i (a tuner's move)."""
    alpha = -SIGMA0 * np.abs(NODES) / LEVELS
    kap = np.where(np.abs(NODES) <= 0.01, 0.001, 0.0)
    kapp = np.where(np.abs(NODES) <= 0.01, 0.02, 0.0)
    return lmi.paper_vertices(alpha, scale * L, kap, kapp, 0.5, 0.0, 0.1)


def median_ms(fn, repeats):
    fn(0)  # warm-up
    ts = []
    for k in range(repeats):
        t = time.perf_counter()
        fn(k)
        ts.append(time.perf_counter() - t)
    return 1e3 * float(np.median(ts))


def sampled():
    """Timings of certify_sampled [ms]: cold, warm single, warm per candidate in a batch of 16."""
    import jax

    jax.config.update("jax_enable_x64", True)
    from fricjax.controllers import table2_proposed
    from fricjax.design.sampled_certificate import _CACHE, certify_sampled
    from fricjax.plant import paper_joint

    j = paper_joint()
    g = table2_proposed(j)._replace(k_z=6299.6, k_p=79.6, k_d=0.495)
    _CACHE.clear()
    t = time.perf_counter()
    c = certify_sampled("proposed", g, j)
    cold = (time.perf_counter() - t) * 1e3
    warm = median_ms(lambda k: certify_sampled("proposed", g._replace(k_p=70.0 + k), j), 10)
    cands = [g._replace(k_p=60.0 + 2 * k) for k in range(16)]
    batch = median_ms(lambda k: certify_sampled("proposed", cands, j), 5) / 16
    # the tuner's case: a candidate with new observer gains l_i (its controller rows rebuilt on
    # the cached plant part), the left-out nodes fixed once (SampledCertificate)
    ex = c.excluded_nodes
    new_l = median_ms(
        lambda k: certify_sampled("proposed", g._replace(l=g.l * (1.1 + 0.01 * k)), j, exclude=ex),
        10,
    )
    return {
        "vertices": int(c.rho.shape[0]),
        "ok": bool(c.ok),
        "cold_ms": cold,
        "warm_ms": warm,
        "batch16_per_candidate_ms": batch,
        "new_l_ms": new_l,
    }


def common():
    """The common-P certificate on the same 517 vertices: the tuner's fast path (one candidate's
    closed loops on the cached vertices, in fixed coordinates, and one batched Cholesky of
    ``(1 - eps) P - A_i' P A_i`` less its floor against a kept ``P``) warm [ms], the batched
    ``eigvalsh`` of the same matrices (what the verifier computes) [ms], and one full SDP solve
    (cvxpy build + Clarabel) [s] with its status."""
    import jax

    jax.config.update("jax_enable_x64", True)
    from fricjax.controllers import table2_proposed
    from fricjax.design.common_lyapunov import common_lyapunov, decrease_eigs, decrease_holds
    from fricjax.design.sampled_certificate import balanced_closed_loops, certify_sampled
    from fricjax.design.sampled_model import KINDS
    from fricjax.design.sampled_vertices import build_vertices, closed_loops, default_nodes
    from fricjax.plant import paper_joint

    j = paper_joint()
    g = table2_proposed(j)._replace(k_z=6299.6, k_p=79.6, k_d=0.495)
    ex = certify_sampled("proposed", g, j).excluded_nodes
    nodes = [v for v in default_nodes(j, g) if v not in ex]
    vs = build_vertices("proposed", g, j, nodes=nodes)
    A, T, sc = balanced_closed_loops(vs, KINDS["proposed"].to_K(g))
    Ti = np.linalg.inv(T)
    # a kept P: the common one of the sliding nodes' nominal models (one exists there)
    sl = np.flatnonzero(vs.nominal & (vs.node != 0.0))
    P = common_lyapunov(A[sl]).P

    def fast(k):
        Acl = closed_loops(vs, KINDS["proposed"].to_K(g._replace(k_p=70.0 + k)))
        Ah = (1.0 / sc)[:, None] * (T @ Acl @ Ti) * sc[None, :]
        return decrease_holds(P, Ah)

    fast_ms = median_ms(fast, 20)
    eig_ms = median_ms(lambda k: decrease_eigs(P, A), 20)
    r = common_lyapunov(A)
    # a polytope that has one (docs/lmi.md: the sliding nodes x +-2.5 %): the solve that must
    # verify every vertex
    from fricjax.design.sampled_model import default_box

    vf = build_vertices("proposed", g, j, default_box(0.025), nodes=[-0.5, -0.1, 0.1, 0.5])
    rf = common_lyapunov(balanced_closed_loops(vf, KINDS["proposed"].to_K(g))[0])
    return {
        "vertices": int(A.shape[0]),
        "fast_ms": fast_ms,
        "eigvalsh_ms": eig_ms,
        "sdp_s": r.seconds,
        "sdp_status": r.status,
        "feasible_vertices": int(len(vf.node)),
        "feasible_sdp_s": rf.seconds,
        "feasible_status": rf.status,
    }


def main():
    cm = common()
    sm = sampled()
    settings = dict(gamma=1e3, max_pole=6e4)
    batch = [vertices(s) for s in np.linspace(0.8, 1.2, 16)]
    cold = median_ms(lambda k: lmi.synthesize(batch[k % 16], **settings), 5)
    fast = lmi.FeasibilityChecker(batch[0], **settings)
    resolve = median_ms(lambda k: fast.check(batch[k % 16]), 16)
    bar = lmi.FeasibilityChecker(batch[0], backend="barrier", **settings)
    resolve_barrier = median_ms(lambda k: bar.check(batch[k % 16]), 16)
    bar_alone = lmi.FeasibilityChecker(batch[0], backend="barrier", fallback=False, **settings)
    bar_alone.check(batch[0])
    alone = [bar_alone.check(b) for b in batch]
    n_fast = sum(r.verified for r in alone)
    param = lmi.FeasibilityChecker(batch[0], backend="cvxpy", **settings)
    resolve_cvxpy = median_ms(lambda k: param.check(batch[k % 16]), 8)
    answers = {r.status for r in fast.check_many(batch)}
    print(f"cold build+solve+verify : {cold:8.1f} ms")
    print(f"re-solve (direct conic) : {resolve:8.1f} ms   speedup {cold / resolve:5.1f}x")
    print(
        f"re-solve (cvxpy params) : {resolve_cvxpy:8.1f} ms   speedup {cold / resolve_cvxpy:5.1f}x"
    )
    print(
        f"re-solve (barrier+fb)   : {resolve_barrier:8.1f} ms   speedup "
        f"{cold / resolve_barrier:5.1f}x   (barrier alone decided {n_fast}/16, rest -> clarabel)"
    )
    print(f"statuses over the batch : {sorted(answers)}")
    print(
        f"sampled certify ({sm['vertices']} vertices): cold {sm['cold_ms']:8.1f} ms, warm "
        f"{sm['warm_ms']:6.1f} ms, batch of 16 {sm['batch16_per_candidate_ms']:6.1f} ms per "
        f"candidate, new l_i (the tuner's candidate) {sm['new_l_ms']:6.1f} ms; warm vs "
        f"continuous re-solve {resolve / sm['warm_ms']:5.2f}x faster"
    )
    print(
        f"common P ({cm['vertices']} vertices): fast check {cm['fast_ms']:6.1f} ms per "
        f"candidate (eigvalsh alone {cm['eigvalsh_ms']:5.2f} ms), full SDP solve "
        f"{cm['sdp_s']:6.1f} s ({cm['sdp_status']}); on {cm['feasible_vertices']} vertices "
        f"with one: {cm['feasible_sdp_s']:6.1f} s ({cm['feasible_status']})"
    )
    print(
        json.dumps(
            {
                "benchmark": "lmi",
                "vertices": 28,
                "cold_ms": round(cold, 2),
                "resolve_ms": round(resolve, 2),
                "resolve_cvxpy_ms": round(resolve_cvxpy, 2),
                "resolve_barrier_ms": round(resolve_barrier, 2),
                "barrier_decided": n_fast,
                "speedup": round(cold / resolve, 2),
                "sampled_vertices": sm["vertices"],
                "sampled_cold_ms": round(sm["cold_ms"], 1),
                "sampled_warm_ms": round(sm["warm_ms"], 2),
                "sampled_batch16_per_candidate_ms": round(sm["batch16_per_candidate_ms"], 2),
                "sampled_new_l_ms": round(sm["new_l_ms"], 2),
                "common_vertices": cm["vertices"],
                "common_fast_check_ms": round(cm["fast_ms"], 2),
                "common_eigvalsh_ms": round(cm["eigvalsh_ms"], 2),
                "common_sdp_s": round(cm["sdp_s"], 1),
                "common_sdp_status": cm["sdp_status"],
                "common_feasible_vertices": cm["feasible_vertices"],
                "common_feasible_sdp_s": round(cm["feasible_sdp_s"], 1),
                "common_feasible_status": cm["feasible_status"],
            }
        )
    )


if __name__ == "__main__":
    main()
