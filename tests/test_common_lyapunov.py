"""The common-P LMI of the sampled polytope (fricjax.common_lyapunov), checked with eigvalsh."""

import numpy as np
import pytest

from fricjax.common_lyapunov import check, common_lyapunov, decrease_eigs, largest_width


def _with_common_p(m, n, seed, contraction=0.95):
    """``m`` matrices sharing the Lyapunov matrix ``P0`` by construction: ``A = P0^-1/2 Q P0^1/2``
    with ``||Q||_2 = contraction`` (then ``A' P0 A = P0^1/2 Q'Q P0^1/2 <= c^2 P0``)."""
    rng = np.random.default_rng(seed)
    M = rng.normal(size=(n, n))
    P0 = M @ M.T + n * np.eye(n)
    w, V = np.linalg.eigh(P0)
    Ph, Pmh = V @ np.diag(w**0.5) @ V.T, V @ np.diag(w**-0.5) @ V.T
    As = []
    for _ in range(m):
        Q = rng.normal(size=(n, n))
        Q *= contraction / np.linalg.norm(Q, 2)
        As.append(Pmh @ Q @ Ph)
    return np.stack(As), P0


def test_finds_a_common_p_that_eigvalsh_confirms():
    A, P0 = _with_common_p(12, 5, seed=3)
    assert np.all(np.linalg.eigvalsh(P0 - np.swapaxes(A, 1, 2) @ P0 @ A)[:, 0] > 0)
    r = common_lyapunov(A, margin=0.05)
    assert r.status == "feasible", r
    P = r.P
    # independent check: plain eigvalsh, no helper of the module
    assert np.linalg.eigvalsh(P)[0] == pytest.approx(1.0, rel=1e-9)  # normalized
    L = 0.95 * P[None] - np.swapaxes(A, 1, 2) @ P @ A
    assert np.all(np.linalg.eigvalsh(0.5 * (L + np.swapaxes(L, 1, 2)))[:, 0] > 0)
    # and every blend and a switching product decay (what the certificate claims)
    rng = np.random.default_rng(0)
    mu = rng.dirichlet(np.ones(len(A)), size=20)
    blends = np.einsum("bm,mij->bij", mu, A)
    assert np.max(np.abs(np.linalg.eigvals(blends))) <= np.sqrt(0.95) + 1e-9
    x = rng.normal(size=5)
    v0 = x @ P @ x
    for k in rng.integers(0, len(A), size=200):
        x = A[k] @ x
    assert x @ P @ x <= 0.95**200 * v0 * (1 + 1e-9)


def test_switching_that_diverges_has_no_common_p():
    """Two Schur matrices (spectral radius 0.5) whose alternation diverges: no common P, and the
    solver says infeasible."""
    A1 = np.array([[0.5, 2.0], [0.0, 0.5]])
    A2 = A1.T
    assert max(np.abs(np.linalg.eigvals(A1)).max(), np.abs(np.linalg.eigvals(A2)).max()) < 1
    assert np.abs(np.linalg.eigvals(A1 @ A2)).max() > 1  # switching A1, A2, ... diverges
    r = common_lyapunov(np.stack([A1, A2]), margin=0.0)
    assert r.status == "infeasible" and r.P is None
    # either alone has one
    assert common_lyapunov(A1[None], margin=0.0).status == "feasible"


def test_fast_check_refuses_a_wrong_p_and_a_moved_vertex():
    A, _ = _with_common_p(6, 4, seed=1)
    r = common_lyapunov(A, margin=0.01)
    assert check(r.P, A, 0.01)[0]
    assert not check(-r.P, A, 0.01)[0]
    bad = A.copy()
    bad[2] = 1.5 * np.eye(4)  # an unstable vertex: no P can pass
    assert not check(r.P, bad, 0.01)[0]
    d = decrease_eigs(r.P, np.stack([A, bad]), 0.01)  # batched over candidates
    assert d.shape == (2, 6) and np.all(d[0] > 0) and d[1, 2] < 0


def test_largest_width_bisects():
    tried = []

    def feasible(w):
        tried.append(w)
        return w <= 0.137

    w, log = largest_width(feasible, 0.2, tol=0.005)
    assert 0.137 - 0.005 <= w <= 0.137 and len(log) == len(tried)
    assert largest_width(lambda w: False, 0.2)[0] is None
