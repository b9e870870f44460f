"""Tests of fricjax.design.lmi: certificates, H-infinity norms, Riccati cross-check, errors, fast
path."""

import numpy as np
import pytest
import scipy.linalg as sla

from fricjax.design import lmi
from fricjax.errors import ParameterError, ShapeError, SolverError

SIGMA0 = 1e4
NODES = np.array([-0.5, -0.1, -0.01, 0.0, 0.01, 0.1, 0.5])
LEVELS = np.array([0.1, 0.08, 0.05, 0.05, 0.05, 0.08, 0.1])  # F_i, N m
ALPHA = -SIGMA0 * np.abs(NODES) / LEVELS  # eq. 8 with |v_i|, 1/s
L = np.array([0.0, -0.5, -1.5, -4.5, -1.5, 0.5, 0.0])
KAP = np.where(np.abs(NODES) <= 0.01, 0.001, 0.0)  # kappa_i only around zero velocity
KAPP = np.where(np.abs(NODES) <= 0.01, 0.02, 0.0)


def paper(sel, ds, dd):
    return lmi.paper_vertices(ALPHA[sel], L[sel], KAP[sel], KAPP[sel], 0.5, ds, dd)


def random_polytope(seed=0, m=4, n=3):
    rng = np.random.default_rng(seed)
    A0 = rng.normal(size=(n, n))
    A = A0 + 0.2 * rng.normal(size=(m, n, n))
    return lmi.make_vertices(
        A, rng.normal(size=(n, 1)), rng.normal(size=(n, 1)), rng.normal(size=(1, n))
    )


@pytest.fixture(scope="module")
def poly():
    v = random_polytope()
    return v, lmi.synthesize(v, max_pole=100.0)


def test_paper_vertices_form():
    v = lmi.paper_vertices(ALPHA, L, KAP, KAPP, 0.5, 0.1 * SIGMA0, 1.0)
    assert v.A.shape == (28, 3, 3) and v.B2.shape == (28, 3, 1) and v.C1.shape == (1, 3)
    i = 4 * 3 + 2 * 1 + 0  # node 0, dsigma0 = +box, dd0 = -box
    np.testing.assert_array_equal(v.A[i], [[ALPHA[3], 0.001, 1], [0, 0, 1], [1e3, 0.02, -1.0]])
    np.testing.assert_array_equal(v.B2[i, :, 0], [-4.5, 0, 0.5])
    np.testing.assert_array_equal(v.B1[i, :, 0], [1, 0, 1])
    assert np.all(v.D2 == 0) and np.all(v.D1 == 0)


def test_bad_input_errors():
    A = np.zeros((2, 3, 3))
    A[1, 0, 0] = np.nan
    with pytest.raises(ParameterError, match="A: expected finite"):
        lmi.make_vertices(A, np.ones(3), np.ones(3), [0, 1, 0])
    with pytest.raises(ShapeError, match="B2"):
        lmi.make_vertices(np.zeros((2, 3, 3)), np.ones(3), np.ones((3, 3, 1)), [0, 1, 0])
    with pytest.raises(ShapeError, match="C1"):
        lmi.make_vertices(np.zeros((2, 3, 3)), np.ones(3), np.ones(3), [0, 1])
    v = random_polytope()
    with pytest.raises(SolverError, match="solver"):
        lmi.synthesize(v, solver="MOSEKX")
    with pytest.raises(ParameterError, match="gamma"):
        lmi.synthesize(v, gamma=-1.0)


def test_hinf_norm_matches_dense_sweep():
    rng = np.random.default_rng(1)
    for _ in range(6):
        n, nw, p = 4, 2, 2
        A = rng.normal(size=(n, n))
        A -= (np.max(np.linalg.eigvals(A).real) + rng.uniform(0.05, 1.0)) * np.eye(n)
        B, C, D = rng.normal(size=(n, nw)), rng.normal(size=(p, n)), 0.3 * rng.normal(size=(p, nw))
        w = np.concatenate([[0.0], np.logspace(-3, 3, 20000)])
        G = C @ np.linalg.solve(1j * w[:, None, None] * np.eye(n) - A, B) + D
        sweep = np.linalg.norm(G, 2, axis=(1, 2)).max()
        h = lmi.hinf_norm(A, B, C, D)
        assert sweep <= h * (1 + 1e-8)
        assert h <= sweep * (1 + 1e-4)  # the sweep may miss the exact peak
    assert lmi.hinf_norm(np.eye(2), np.ones((2, 1)), np.ones((1, 2))) == np.inf


def test_certificate_verified_by_eigvalsh(poly):
    v, r = poly
    assert r.status == "optimal" and r.verified and r.solver == "CLARABEL"
    Y = r.K @ r.P
    for i in range(v.A.shape[0]):  # the LMI itself, written out once more here
        M = v.A[i] @ r.P + v.B2[i] @ Y
        L_ = np.block(
            [
                [M + M.T, v.B1[i], (v.C1 @ r.P).T],
                [v.B1[i].T, -np.eye(1), np.zeros((1, 1))],
                [v.C1 @ r.P, np.zeros((1, 1)), -(r.gamma**2) * np.eye(1)],
            ]
        )
        assert np.linalg.eigvalsh(L_)[-1] < 0
    rep = lmi.verify(r, v)
    assert rep.ok and np.all(rep.hinf <= r.gamma) and np.all(rep.pole_radius <= 100.0)
    assert len(r.binding) >= 1  # the optimum is set by at least one vertex


def test_verify_rejects_nonsymmetric_P(poly):
    v, r = poly
    bad = r._replace(P=r.P + np.triu(np.ones((3, 3)), 1))
    with pytest.raises(ParameterError, match="P: expected a symmetric"):
        lmi.verify(bad, v)
    assert not lmi.verify(r._replace(gamma=0.5 * r.gamma), v).ok


def riccati_gamma_opt(A, B1, B2, C1, D2, lo=1e-3, hi=1e3, iters=60):
    """State-feedback H-inf level by bisection on the ARE (D2^T C1 = 0)."""
    R2 = D2.T @ D2

    def ok(g):
        B = np.hstack([B1, B2])
        R = sla.block_diag(-(g**2) * np.eye(B1.shape[1]), R2)
        try:
            X = sla.solve_continuous_are(A, B, C1.T @ C1, R)
        except (np.linalg.LinAlgError, ValueError):
            return False
        if not np.all(np.isfinite(X)) or np.linalg.eigvalsh(0.5 * (X + X.T))[0] < -1e-9:
            return False
        Acl = A + (B1 @ B1.T / g**2 - B2 @ np.linalg.solve(R2, B2.T)) @ X
        return np.max(np.linalg.eigvals(Acl).real) < 0

    for _ in range(iters):
        mid = np.sqrt(lo * hi)
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    return hi


def test_lmi_gamma_matches_riccati():
    rng = np.random.default_rng(3)
    n = 3
    A = rng.normal(size=(n, n))
    B1, B2 = rng.normal(size=(n, 1)), rng.normal(size=(n, 1))
    C1 = np.vstack([rng.normal(size=(1, n)), np.zeros((1, n))])
    D2 = np.array([[0.0], [1.0]])
    v = lmi.make_vertices(A, B1, B2, C1, D2=D2)
    g_are = riccati_gamma_opt(A, B1, B2, C1, D2)
    # the LMI infimum is approached, not attained (P tends to singular), so the 1% agreement is
    # checked as feasibility just above and infeasibility just below the Riccati level
    above = lmi.synthesize(v, gamma=1.01 * g_are, max_pole=None, margin=1e-9)
    assert above.status == "feasible" and above.verified, above.info
    assert np.all(lmi.verify(above, v).hinf <= 1.01 * g_are)
    below = lmi.synthesize(v, gamma=0.99 * g_are, max_pole=None, margin=1e-9)
    assert below.status == "infeasible"


def test_infeasible_reports_binding_vertices():
    # node 0.5 rad/s has an observer mode at alpha = -5e4 rad/s: no 3000 rad/s disk holds it
    v = paper([6, 2], 0.1 * SIGMA0, 1.0)  # nodes 0.5 and -0.01 rad/s, the brief's box
    r = lmi.synthesize(v, max_pole=3000.0)
    assert r.status == "infeasible" and not r.verified
    assert np.all(np.isnan(r.K))
    assert set(r.binding) == {0, 1, 2, 3}
    fast = lmi.FeasibilityChecker(v, max_pole=3000.0).check(v)
    assert fast.status == "infeasible"


@pytest.mark.parametrize("backend", ["direct", "cvxpy"])
def test_fast_path_agrees_with_slow(poly, backend):
    v, r = poly
    for g in (1.1 * r.gamma, 0.9 * r.gamma):
        slow = lmi.synthesize(v, gamma=g, max_pole=100.0)
        chk = lmi.FeasibilityChecker(v, gamma=g, max_pole=100.0, backend=backend)
        fast = chk.check(v)
        assert fast.status == slow.status
        if fast.verified:
            assert lmi.verify(fast, v).ok
    chk = lmi.FeasibilityChecker(v, max_pole=100.0, backend=backend)
    res = chk.check_many([v, random_polytope(seed=0)])
    assert all(x.status == "optimal" for x in res)
    assert abs(res[0].gamma - r.gamma) < 1e-4 * r.gamma


def test_paper_preset_presliding_models_within_3000():
    # the three presliding models (|v| <= 0.01 rad/s, where kappa_i != 0); see docs/lmi.md
    v = paper([2, 3, 4], 0.0, 0.1)
    r = lmi.synthesize(v, gamma=1e3, max_pole=3000.0)
    assert r.status == "feasible" and r.verified
    rep = lmi.verify(r, v)
    assert np.all(rep.pole_radius <= 3000.0) and np.all(rep.hinf <= 1e3)
    fast = lmi.FeasibilityChecker(v, gamma=1e3, max_pole=3000.0).check(v)
    assert fast.status == "feasible" and lmi.verify(fast, v).ok


def test_paper_preset_28_vertices():
    v = paper(slice(None), 0.0, 0.1)
    assert v.A.shape[0] == 28
    r = lmi.synthesize(v, gamma=1e3, max_pole=6e4)
    assert r.verified
    assert np.all(lmi.verify(r, v).pole_radius <= 6e4)
    assert lmi.FeasibilityChecker(v, gamma=1e3, max_pole=6e4).check(v).verified


def test_gain_bound(poly):
    v, _ = poly
    r = lmi.synthesize(v, gamma=50.0, max_pole=100.0, gain_bound=200.0)
    assert r.verified and np.linalg.norm(r.K, 2) <= 200.0


def test_controller_json_roundtrip(poly):
    import json

    v, r = poly
    d = json.loads(json.dumps(lmi.controller_json(r, v)))
    assert len(d["vertices"]) == 4 and d["status"] == "optimal"
    assert lmi.verify_json(d).ok
    d["gamma"] = 0.5 * d["gamma"]
    assert not lmi.verify_json(d).ok


def test_per_state_gain_bound_and_partial_disk():
    import json

    v = random_polytope(seed=2)
    kmax = np.array([40.0, 20.0, 10.0])
    r = lmi.synthesize(v, gamma=50.0, max_pole=100.0, pole_vertices=[0, 2], gain_bound=kmax)
    assert r.verified, r.info
    assert np.linalg.norm(r.K / kmax, 2) <= 1 + 1e-9
    assert r.pole_vertices == (0, 2) and r.gain_max == tuple(kmax)
    rep = lmi.verify(r, v)
    assert rep.ok and np.all(rep.pole_radius[[0, 2]] <= 100.0)
    assert np.all(np.isinf(rep.pole_lmi_max_eig[[1, 3]]))  # no disk LMI there
    d = json.loads(json.dumps(lmi.controller_json(r, v)))
    assert d["max_pole"] is None and d["pole_disk"] == {"radius": 100.0, "vertices": [0, 2]}
    assert lmi.verify_json(d).ok
    d["gain_max"] = (0.5 * kmax).tolist()  # the same K violates a halved bound
    assert not lmi.verify_json(d).ok
    with pytest.raises(ShapeError, match="pole_vertices"):
        lmi.synthesize(v, pole_vertices=[7])
    with pytest.raises(ParameterError, match="gain_bound"):
        lmi.synthesize(v, gain_bound=[1.0, -1.0, 1.0])


def test_analysis_of_a_given_gain(poly):
    v, r = poly
    g = 1.2 * r.gamma
    ok = lmi.synthesize(v, gamma=g, max_pole=100.0, K=r.K)
    assert ok.status == "feasible" and np.array_equal(ok.K, r.K) and lmi.verify(ok, v).ok
    bad = lmi.synthesize(v, gamma=g, max_pole=100.0, K=np.zeros((1, 3)))  # open loop
    # the open loop has a pole at the origin and no H-infinity bound: no certificate for it
    assert bad.status != "feasible" and not bad.verified
    assert lmi.verify(lmi.synthesize(v, max_pole=None, K=r.K), v).ok
    chk = lmi.FeasibilityChecker(v, gamma=g, max_pole=100.0)
    assert chk.check(v, K=r.K).status == ok.status
    assert chk.check(v, K=np.zeros((1, 3))).status == bad.status
    with pytest.raises(ShapeError, match="K"):
        chk.check(v, K=np.zeros(4))


@pytest.mark.parametrize("seed", [0, 4])
def test_barrier_agrees_with_slow_near_the_boundary(seed):
    """The barrier backend: every feasible answer passes the full verify (Hamiltonian norms
    included); it never claims infeasibility itself, so near the optimal level the answers
    (barrier or its clarabel fallback) agree with the cvxpy path."""
    v = random_polytope(seed=seed)
    gmin = lmi.synthesize(v, max_pole=100.0).gamma
    for f in (0.98, 0.995, 1.005, 1.02, 1.5):
        slow = lmi.synthesize(v, gamma=f * gmin, max_pole=100.0)
        chk = lmi.FeasibilityChecker(v, gamma=f * gmin, max_pole=100.0, backend="barrier")
        fast = chk.check(v)
        assert fast.status == slow.status, (f, fast.info, slow.info)
        if fast.verified:
            assert lmi.verify(fast, v).ok
        alone = lmi.FeasibilityChecker(
            v, gamma=f * gmin, max_pole=100.0, backend="barrier", fallback=False
        ).check(v)
        assert alone.status in ("feasible", "unverified")  # never a barrier "infeasible"
        if alone.verified:
            assert slow.status == "feasible" and lmi.verify(alone, v).ok
