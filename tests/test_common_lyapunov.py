"""The common-P LMI of the sampled polytope (fricjax.design.common_lyapunov), checked with
eigvalsh."""

import numpy as np
import pytest

from fricjax.design.common_lyapunov import check, common_lyapunov, decrease_eigs, largest_width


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


def test_peeled_states_lift_back_exactly():
    """A state never read (zero column) and one reset every step (zero row) are removed before
    the solve and put back; the lifted P passes eigvalsh on the full matrices, as the unreduced
    solve does."""
    A, _ = _with_common_p(8, 4, seed=5, contraction=0.9)
    rng = np.random.default_rng(2)
    m = len(A)
    full = np.zeros((m, 6, 6))
    full[:, :4, :4] = A
    full[:, 4, :4] = rng.normal(size=(m, 4))  # x4+ = a' x: read by nobody (column 4 zero)
    full[:, :4, 5] = 0.3 * rng.normal(size=(m, 4))  # x5 feeds the rest, x5+ = 0 (row 5 zero)
    r = common_lyapunov(full, margin=0.01)
    assert r.status == "feasible"
    L = 0.99 * r.P - np.swapaxes(full, 1, 2) @ r.P @ full
    assert np.linalg.eigvalsh(r.P)[0] > 0
    assert np.all(np.linalg.eigvalsh(0.5 * (L + np.swapaxes(L, 1, 2)))[:, 0] > 0)
    assert common_lyapunov(full, margin=0.01, reduce=False).status == "feasible"


def test_active_set_is_exact_on_large_sets():
    """Over 32 vertices the SDP grows a subset: a P found passes every vertex by eigvalsh, and
    the diverging pair hidden among 60 contractions is still found infeasible."""
    A, _ = _with_common_p(70, 4, seed=7, contraction=0.97)
    r = common_lyapunov(A, margin=0.01)
    assert r.status == "feasible"
    L = 0.99 * r.P - np.swapaxes(A, 1, 2) @ r.P @ A
    assert np.all(np.linalg.eigvalsh(0.5 * (L + np.swapaxes(L, 1, 2)))[:, 0] > 0)
    A1 = np.array([[0.5, 2.0], [0.0, 0.5]])
    rng = np.random.default_rng(3)
    C = rng.normal(size=(60, 2, 2))
    C *= 0.3 / np.linalg.norm(C, 2, axis=(1, 2))[:, None, None]
    mix = np.concatenate([C[:30], A1[None], C[30:], A1.T[None]])
    assert common_lyapunov(mix, margin=0.0).status == "infeasible"
