"""One Lyapunov matrix for every vertex of a polytope of sampled closed loops (quadratic stability).

Given the frozen closed-loop matrices ``A_i (m, n, n)`` of the sampled polytope (every operating
node times every corner of the mismatch box, :mod:`fricjax.design.sampled_vertices`, in its balanced
coordinates), :func:`common_lyapunov` looks for one ``P (n, n)`` with

    P > 0   and   A_i' P A_i - (1 - eps) P < 0   for every vertex i,

``eps`` in ``[0, 1)`` the stated decay margin: ``V(x) = x' P x`` then falls by at least the factor
``1 - eps`` per sample along ``x+ = A_i x``.

**What it proves.** ``A -> A' P A`` is convex in ``A``, so the inequality holds for every convex
combination ``A(mu) = sum_i mu_i A_i`` as well, and ``V`` falls at every step whatever ``mu`` does
from one step to the next. Hence the linear loop ``x+ = A(mu_k) x`` is exponentially stable for
every blend of the nodes (the membership-weighted observer, a Takagi-Sugeno system), every
switching sequence between them, at any speed, and every plant in the convex hull of the box
corners that is itself a convex combination of the corner matrices (quadratic stability of the
polytope; Boyd et al., *Linear Matrix Inequalities in System and Control Theory*, SIAM 1994,
sec. 5.1). Every blend's spectral radius is at most ``sqrt(1 - eps)``.

**What it does not prove.** Quantization (the encoder, as a nonlinearity), saturation of the
effort, the nonlinear friction state beyond its linearization at the nodes, plants of the box
whose matrices are not convex combinations of the corners' (the sampled matrices depend
nonlinearly on the parameters), and nodes left out of the polytope (named where they are).

Solver: cvxpy with Clarabel, an interior-point conic solver: it returns an accurate ``P`` or a
certificate of infeasibility (SCS, first-order, is also installed but converges to ~1e-4 and
often reports "inaccurate" on problems this tight; Clarabel does not warm-start, so the tuner's
fast path re-uses the last ``P`` instead: :func:`decrease_holds`). Scaling: ``I / kappa_max <= P
<= I`` and the decrease ``t I`` maximized (the most robust certificate; no common ``P`` when
``t <= 0``). Every result is checked again with ``numpy.linalg.eigvalsh`` (:func:`check`)
before it is called feasible; :mod:`fricjax.plainjson` repeats that check with numpy alone.
"""

from __future__ import annotations

import math
import time
import warnings
from typing import NamedTuple

import numpy as np

#: The default decay margin ``eps`` [-]: ``V`` falls by at least ``1e-5`` of itself per sample.
DEFAULT_MARGIN = 1e-5
#: Largest condition number ``kappa`` of ``P`` the solver may use.
KAPPA_MAX = 1e8
_EPS = np.finfo(float).eps


class CommonP(NamedTuple):
    """Outcome of :func:`common_lyapunov`: ``status`` ("feasible", "infeasible",
    "not_verified": the solver's ``P`` fails the numpy check, "solver_error"), ``P (n, n)`` (None
    unless feasible), ``margin`` the ``eps`` used, ``kappa`` ``P``'s condition number,
    ``min_eig`` the least eigenvalue over the vertices of ``(1 - eps) P - A_i' P A_i``
    relative to ``||P||_2`` (> 0 when feasible), ``seconds`` (build + solve), ``solver``."""

    status: str
    P: np.ndarray | None
    margin: float
    kappa: float
    min_eig: float
    seconds: float
    solver: str


def _decrease(P, A, margin):
    """``((1 - eps) P - A' P A) / ||P||_2`` symmetrized and the rounding floor ``100 n eps_mach
    max(1, ||A||_F)^2`` per vertex (the Frobenius norm bounds the 2-norm and costs no SVD)."""
    P = np.asarray(P, float)
    P = 0.5 * (P + P.T)
    A = np.asarray(A, float)
    L = (1.0 - margin) * P - np.swapaxes(A, -1, -2) @ P @ A
    L = 0.5 * (L + np.swapaxes(L, -1, -2))
    pn = float(np.linalg.norm(P, 2))
    an = np.sqrt(np.sum(A * A, axis=(-2, -1)))
    floor = 100 * P.shape[0] * _EPS * np.maximum(1.0, an) ** 2
    return L / pn, floor, pn


def decrease_eigs(P, A, margin: float = DEFAULT_MARGIN) -> np.ndarray:
    """The least eigenvalue of ``(1 - eps) P - A_i' P A_i`` per vertex, ``(m,)``, relative to
    ``||P||_2``, minus the rounding floor ``100 n eps_mach max(1, ||A_i||_F)^2``: > 0 where the
    decrease holds beyond rounding. ``P (n, n)``, ``A (m, n, n)`` (or ``(b, m, n, n)``); one
    batched ``numpy.linalg.eigvalsh``."""
    L, floor, pn = _decrease(P, A, margin)
    if not (math.isfinite(pn) and pn > 0):
        return np.full(np.shape(A)[:-2], -np.inf)
    return np.linalg.eigvalsh(L)[..., 0] - floor


def decrease_holds(P, A, margin: float = DEFAULT_MARGIN) -> bool:
    """Whether :func:`decrease_eigs` is positive at every vertex, by one batched Cholesky
    factorization of ``L_i - floor_i I`` (it exists iff the least eigenvalue exceeds the floor):
    the tuner's fast path, several times cheaper than the eigenvalues. ``P (n, n)``, ``A (m, n,
    n)``, ``margin`` [-]."""
    L, floor, pn = _decrease(P, A, margin)
    if not (math.isfinite(pn) and pn > 0) or not np.all(np.isfinite(L)):
        return False
    n = L.shape[-1]
    try:
        np.linalg.cholesky(L - floor[..., None, None] * np.eye(n))
    except np.linalg.LinAlgError:
        return False
    return True


def check(P, A, margin: float = DEFAULT_MARGIN) -> tuple[bool, float]:
    """``(ok, min_eig)``: ``P`` symmetric positive definite and every vertex's decrease positive
    beyond rounding (:func:`decrease_eigs`); ``min_eig`` the least relative eigenvalue."""
    P = np.asarray(P, float)
    if P.ndim != 2 or P.shape[0] != P.shape[1] or not np.all(np.isfinite(P)):
        return False, -math.inf
    if np.max(np.abs(P - P.T)) > 1e-9 * max(1.0, float(np.max(np.abs(P)))):
        return False, -math.inf
    pe = np.linalg.eigvalsh(0.5 * (P + P.T))
    if not pe[0] > 100 * P.shape[0] * _EPS * pe[-1]:
        return False, -math.inf
    d = decrease_eigs(P, A, margin)
    mn = float(np.min(d)) if d.size else math.inf
    return bool(mn > 0), mn


def common_lyapunov(
    A,
    margin: float = DEFAULT_MARGIN,
    *,
    solver: str = "CLARABEL",
    kappa_max: float = KAPPA_MAX,
    reduce: bool = True,
) -> CommonP:
    """One ``P`` for every vertex ``A (m, n, n)`` (module docstring), in cvxpy: the most robust
    one, ``max t`` subject to ``I / kappa_max <= P <= I`` and ``(1 - eps) P - A_i' P A_i >= t
    I`` at every vertex (the largest decrease relative to ``||P||``, condition number at most
    ``kappa_max``), so that a nearby candidate passes the same ``P`` (the tuner's fast path);
    "infeasible" when ``t <= 0``. With ``reduce``, states never read (a zero column in every
    ``A_i``: the bristle state of the quasi-static friction) or reset every step (a zero row:
    the encoder noise) are peeled off first (:func:`_peel`), the SDP solved on the rest and
    ``P`` lifted back (:func:`_lift`: exact, no conservatism: such a state's block of the
    inequality follows from the rest's). The SDP runs on a growing subset of the vertices
    (:func:`_active_set`; exact: a subset without ``P`` proves none exists). Checked again by
    :func:`check` on the full ``A``;
    returned normalized to its least eigenvalue 1. ``margin`` the decay margin ``eps`` in
    ``[0, 1)``."""
    A = np.asarray(A, float)
    if A.ndim != 3 or A.shape[1] != A.shape[2] or not np.all(np.isfinite(A)):
        raise ValueError(f"A: expected finite (m, n, n) matrices, got shape {A.shape}")
    if not (0.0 <= margin < 1.0):
        raise ValueError(f"margin: expected a decay margin in [0, 1), got {margin}")
    t0 = time.perf_counter()
    keep, steps = _peel(A) if reduce else (list(range(A.shape[1])), [])
    st, P, t = _active_set(A[:, keep][:, :, keep], margin, solver, kappa_max)
    if P is None:
        return CommonP(st, None, margin, math.nan, t, _dt(t0), solver)
    for j, how, kp in reversed(steps):
        P = _lift(A, P, j, how, kp, margin)
        if P is None:
            return CommonP("not_verified", None, margin, math.nan, t, _dt(t0), solver)
    P = 0.5 * (P + P.T)
    P = P / np.linalg.eigvalsh(P)[0]  # smallest eigenvalue 1: the stored normalization
    ok, mn = check(P, A, margin)
    st = "feasible" if ok else "not_verified"
    kap = float(np.linalg.cond(P))
    return CommonP(st, P if ok else None, margin, kap, mn, _dt(t0), solver)


def _peel(A):
    """``(keep, steps)``: the states left after removing, one at a time, a state whose column is
    zero in every ``A_i`` (never read) or whose row is (reset to 0 every step); ``steps`` the
    ``(state, "col" | "row", states before its removal)`` in removal order."""
    keep, steps = list(range(A.shape[1])), []
    while len(keep) > 1:
        sub = A[:, keep][:, :, keep]
        for pos, j in enumerate(keep):
            how = "col" if not np.any(sub[:, :, pos]) else "row" if not np.any(sub[:, pos]) else ""
            if how:
                steps.append((j, how, list(keep)))
                keep.remove(j)
                break
        else:
            break
    return keep, steps


def _lift(A, Pr, j, how, kp, margin):
    """``P`` on the states ``kp`` (``j`` among them) from ``Pr`` on the others:
    ``diag(Pr, c)`` with ``c`` chosen so the inequality holds with ``j`` back. A never-read
    state (``x_j+ = a_i' x_r``): ``L = diag(L_r - c a_i a_i', (1 - eps) c)``, so ``c = min_i
    lambda_min(L_r,i) / (2 ||a_i||^2)``. A reset state (``x_r+ = A_rr x_r + b_i x_j``, ``x_j+ =
    0``): the Schur complement ``(1 - eps) c - b' Pr b - g' L_r^-1 g > 0`` (``g = A_rr' Pr
    b``), so ``c`` twice the largest such term. None when ``L_r`` is not positive definite."""
    pos = kp.index(j)
    rest = [k for k in kp if k != j]
    sub = A[:, kp][:, :, kp]
    Arr = sub[:, [kp.index(k) for k in rest]][:, :, [kp.index(k) for k in rest]]
    Lr = (1.0 - margin) * Pr - np.swapaxes(Arr, 1, 2) @ Pr @ Arr
    Lr = 0.5 * (Lr + np.swapaxes(Lr, 1, 2))
    lam = np.linalg.eigvalsh(Lr)[:, 0]
    if not np.all(lam > 0):
        return None
    ri = [kp.index(k) for k in rest]
    if how == "col":
        a = sub[:, pos][:, ri]  # (m, r)
        an = np.sum(a * a, axis=1)
        c = 0.5 * float(np.min(lam / np.maximum(an, 1e-300)))
        c = min(c, float(np.linalg.norm(Pr, 2)))
    else:
        b = sub[:, ri, pos]  # (m, r)
        g = np.einsum("mji,jk,mk->mi", Arr, Pr, b)
        d = np.einsum("mi,ij,mj->m", b, Pr, b)
        s = np.einsum("mi,mi->m", g, np.linalg.solve(Lr, g[..., None])[..., 0])
        c = 2.0 * float(np.max(d + s)) / (1.0 - margin)
        c = max(c, 1e-9 * float(np.linalg.norm(Pr, 2)))
    n = len(kp)
    P = np.zeros((n, n))
    P[np.ix_(ri, ri)] = Pr
    P[pos, pos] = c
    return P


#: Vertices of the first active set and added per round (:func:`_active_set`).
ACTIVE_BATCH = 16


def _active_set(A, margin, solver, kappa_max, rounds: int = 12):
    """``(status, P or None, t)``: the SDP on a growing subset of the vertices, exact either
    way: a subset without a common ``P`` proves the whole set has none, and a subset's ``P``
    that passes :func:`decrease_eigs` at every vertex is one for the whole set. Starts from the
    :data:`ACTIVE_BATCH` vertices of largest spectral radius and adds the most violated ones;
    after ``rounds`` the whole set is solved at once."""
    m = A.shape[0]
    if m <= 2 * ACTIVE_BATCH:
        return _solve(A, margin, solver, kappa_max)
    rho = np.max(np.abs(np.linalg.eigvals(A)), axis=-1)
    act = list(np.argsort(-rho)[:ACTIVE_BATCH])
    for _ in range(rounds):
        st, P, t = _solve(A[act], margin, solver, kappa_max)
        if P is None:
            return st, None, t
        d = decrease_eigs(P, A, margin)
        bad = [int(i) for i in np.argsort(d) if d[i] <= 0 and i not in act]
        if not bad:
            return st, P, t
        act += bad[:ACTIVE_BATCH]
    return _solve(A, margin, solver, kappa_max)


def _solve(A, margin, solver, kappa_max):
    """``(status, P or None, t)`` of the SDP of :func:`common_lyapunov` on ``A (m, n, n)``."""
    import cvxpy as cp

    m, n = A.shape[:2]
    # P = sum_k p_k E_k over the upper triangle: each vertex's matrix is affine in p, built by one
    # einsum (cvxpy compiles one (n^2, nv) matrix per vertex instead of an A' P A expression)
    iu = np.triu_indices(n)
    nv = len(iu[0])
    E = np.zeros((nv, n, n))
    E[np.arange(nv), iu[0], iu[1]] = 1.0
    E[np.arange(nv), iu[1], iu[0]] = 1.0
    F = (1.0 - margin) * E[None] - np.einsum("vji,kjl,vlm->vkim", A, E, A)  # (m, nv, n, n)
    p = cp.Variable(nv)
    t = cp.Variable()
    Pm = cp.reshape(E.reshape(nv, n * n).T @ p, (n, n), order="C")
    I = np.eye(n)
    cons = [Pm >> I / kappa_max, Pm << I]
    Fm = F.reshape(m, nv, n * n)
    for i in range(m):
        cons.append(cp.reshape(Fm[i].T @ p, (n, n), order="C") >> t * I)
    prob = cp.Problem(cp.Maximize(t), cons)
    try:
        with warnings.catch_warnings():  # "inaccurate": the numpy check below decides
            warnings.simplefilter("ignore", UserWarning)
            prob.solve(solver=solver)
    except cp.error.SolverError:
        return "solver_error", None, math.nan
    if prob.status not in ("optimal", "optimal_inaccurate") or p.value is None:
        st = "infeasible" if "infeasible" in str(prob.status) else "solver_error"
        return st, None, math.nan
    if not float(t.value) > 0:
        return "infeasible", None, float(t.value)
    P = (E.reshape(nv, n * n).T @ p.value).reshape(n, n)
    return "feasible", 0.5 * (P + P.T), float(t.value)


def _dt(t0: float) -> float:
    return time.perf_counter() - t0


def largest_width(feasible, hi: float, *, lo: float = 0.0, tol: float = 0.01):
    """The largest box half-width ``w`` in ``[lo, hi]`` for which ``feasible(w)`` (a common
    ``P`` exists), by bisection to ``tol``: ``(w, tried)`` with ``tried`` the list of ``(w,
    feasible)`` evaluated; ``w`` None when not even ``lo`` is feasible. Assumes a smaller box is
    no harder (its corners lie inside the larger box's hull, up to the nonlinear map from
    parameters to matrices)."""
    tried = []
    ok_lo = feasible(lo)
    tried.append((lo, bool(ok_lo)))
    if not ok_lo:
        return None, tried
    ok_hi = feasible(hi)
    tried.append((hi, bool(ok_hi)))
    if ok_hi:
        return hi, tried
    a, b = lo, hi
    while b - a > tol:
        mid = 0.5 * (a + b)
        f = bool(feasible(mid))
        tried.append((mid, f))
        a, b = (mid, b) if f else (a, mid)
    return a, tried
