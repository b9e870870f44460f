"""The LMIs in direct conic form for Clarabel (numpy builds the data, no cvxpy): ``_Conic``, used
by the fast checker and to diagnose infeasibility.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from fricjax.design.lmi.blocks import _brl_blocks, _gain_blocks, _pole_blocks, _Settings
from fricjax.design.lmi.vertices import Vertices

# ----------------------------------------------------------------------------------------------
# Direct conic form (fast path): numpy builds the data, clarabel solves it
# ----------------------------------------------------------------------------------------------


def _svec_index(N):
    """Clarabel's PSDTriangle ordering: upper triangle by columns, off-diagonals times sqrt 2."""
    rows, cols = [], []
    for j in range(N):
        for i in range(j + 1):
            rows.append(i)
            cols.append(j)
    rows, cols = np.array(rows), np.array(cols)
    return rows, cols, np.where(rows == cols, 1.0, math.sqrt(2.0))


def _basis(n, nu, fixed_gamma, K=None, gain=False):
    """Basis of the decision variables, evaluated as ``(P, Y, g)`` stacks with a leading axis
    ``nv + 1`` (row 0 = all zero: the constant term; row k + 1 = unit variable k).

    Synthesis: ``x = (P upper triangle, Y row-major, [gamma^2])``. Analysis of a given ``K``
    (``K`` not None): ``x = (P upper triangle, [gamma^2])`` with ``Y = K P``. ``gain``: the
    scale ``c`` of the gain-bound LMIs comes before ``gamma^2``. Returns ``(iu, nv, Pb, Yb,
    gb, cb)``.
    """
    iu = np.triu_indices(n)
    npv = len(iu[0])
    nyv = 0 if K is not None else nu * n
    nv = npv + nyv + (1 if gain else 0) + (0 if fixed_gamma else 1)
    Pb = np.zeros((nv + 1, n, n))
    cb = np.zeros(nv + 1)
    Yb = np.zeros((nv + 1, nu, n))
    gb = np.zeros(nv + 1)
    for k, (i, j) in enumerate(zip(*iu)):
        Pb[k + 1, i, j] = Pb[k + 1, j, i] = 1.0
    if K is None:
        for k in range(nyv):
            Yb[npv + k + 1].flat[k] = 1.0
    else:
        Yb = np.asarray(K, float).reshape(nu, n) @ Pb
    if gain:
        cb[npv + nyv + 1] = 1.0
    if not fixed_gamma:
        gb[nv] = 1.0
    return iu, nv, Pb, Yb, gb, cb


def _unpack(x, iu, n, nu, K=None):
    """``(P, Y)`` from a variable vector of :func:`_basis`."""
    P = np.zeros((n, n))
    P[iu] = x[: len(iu[0])]
    P = P + np.triu(P, 1).T
    if K is None:
        npv = len(iu[0])
        Y = np.asarray(x[npv : npv + nu * n]).reshape(nu, n)
    else:
        Y = np.asarray(K, float).reshape(nu, n) @ P
    return P, Y


def _lmi_groups(v: Vertices, st: _Settings, basis, gamma_sq, p_cap=None):
    """Every LMI as ``(kind, G, margin)``, ``G (nv + 1, nb, N, N)`` evaluated at the basis.

    Each block must satisfy ``G(x) <= -margin I`` with ``G(x) = G[0] + sum_k x_k (G[k+1] -
    G[0])``: affine, so the basis evaluation gives the exact conic data, batched over vertices.
    Kinds: ``"P"`` (``-P``), ``"brl"`` (one per vertex), ``"pole"`` (the disk's vertices),
    ``"gain1"``, ``"gain2"`` (non-strict, margin 0).
    """
    iu, nv, Pb, Yb, gb, cb = basis
    P4, Y4 = Pb[:, None], Yb[:, None]
    g = gb[:, None] if gamma_sq is None else np.full((nv + 1, 1), float(gamma_sq))
    out = [("P", -P4, st.margin), ("brl", _brl_blocks(*v, P4, Y4, g), st.margin)]
    pidx = st.pole_index(v.sizes[0])
    if pidx.size:
        out.append(("pole", _pole_blocks(v.A[pidx], v.B2[pidx], P4, Y4, st.max_pole), st.margin))
    if st.gain_max is not None:
        g1, g2 = _gain_blocks(P4, Y4, st.gain_max, cb[:, None])
        out += [("gain1", g1, 0.0), ("gain2", g2, 0.0)]
    if p_cap is not None:  # fast path only: P <= p_cap I keeps the barrier's P well scaled
        out.append(("cap", P4 - p_cap * np.eye(P4.shape[-1]), 0.0))
    return out


class _ConicSolution(NamedTuple):
    status: str  # "optimal", "infeasible", "inaccurate", "error"
    P: np.ndarray
    Y: np.ndarray
    g: float
    binding: tuple
    raw: str


class _Conic:
    """The LMI problem as ``min q^T x  s.t.  A x + s = b, s in PSD cones`` for clarabel.

    Variables of :func:`_basis`. Every block ``G(x) <= -mI`` is affine; its coefficient
    matrices are got by evaluating the numpy LMI functions at the basis vectors, all vertices
    at once (:func:`_lmi_groups`), so new vertex matrices cost one batched evaluation, no
    cvxpy canonicalization.
    """

    def __init__(self, sizes, st: _Settings, K=None):
        import clarabel
        from scipy import sparse

        m, n, nu, nw, p = sizes
        self.sizes, self.st = sizes, st
        self.fixed = st.gamma is not None
        self.K = K
        self.basis = _basis(n, nu, self.fixed, K, st.gain_max is not None)
        self.nv = self.basis[1]
        self._cl, self._sparse = clarabel, sparse
        st_ = clarabel.DefaultSettings()
        st_.verbose = False
        self.settings = st_
        q = np.zeros(self.nv)
        if not self.fixed:
            q[-1] = 1.0
        self.q = q
        self.Pobj = sparse.csc_matrix((self.nv, self.nv))
        self._svec_cache = {}

    def _sv(self, N):
        if N not in self._svec_cache:
            self._svec_cache[N] = _svec_index(N)
        return self._svec_cache[N]

    def data(self, v: Vertices, gamma_sq):
        """Conic ``(A, b, cones, layout)`` for these vertices (``gamma_sq`` when fixed)."""
        groups = _lmi_groups(v, self.st, self.basis, None if not self.fixed else gamma_sq)
        cols, margins, cones, layout = [], [], [], []
        row = 0
        for kind, G, marg in groups:
            nb, N = G.shape[1], G.shape[-1]
            r, c, s = self._sv(N)
            sv = G[..., r, c] * s  # (nv+1, nb, L)
            cols.append(sv.reshape(sv.shape[0], -1))
            margins.append(np.tile(marg * (r == c), nb))
            cones += [self._cl.PSDTriangleConeT(N)] * nb
            layout.append((kind, row, nb, len(r)))
            row += nb * len(r)
        Gs = np.concatenate(cols, axis=1)
        G0 = Gs[0]
        Gk = Gs[1:] - G0
        b = -G0 - np.concatenate(margins)
        return self._sparse.csc_matrix(Gk.T), b, cones, layout

    def solve(self, v: Vertices, gamma_sq=None) -> _ConicSolution:
        m, n, nu, nw, p = self.sizes
        A, b, cones, layout = self.data(v, gamma_sq)
        try:
            s = self._cl.DefaultSolver(self.Pobj, self.q, A, b, cones, self.settings)
            sol = s.solve()
        except Exception as exc:  # clarabel panics surface as generic exceptions
            return _ConicSolution("error", None, None, np.nan, (), str(exc).splitlines()[0])
        raw = str(sol.status)
        x = np.asarray(sol.x)
        z = np.asarray(sol.z)
        almost = "Almost" in raw
        if raw.endswith("Solved") and not almost:
            status = "optimal"
        elif "PrimalInfeasible" in raw:
            status = "inaccurate_infeasible" if almost else "infeasible"
        else:
            status = "inaccurate" if almost else "error"
        binding = self._binding(z, layout, m)
        if status in ("optimal", "inaccurate"):
            P, Y = _unpack(x, self.basis[0], n, nu, self.K)
            g = float(gamma_sq) if self.fixed else float(x[-1])
            return _ConicSolution(status, P, Y, g, binding, raw)
        return _ConicSolution(status, None, None, np.nan, binding, raw)

    def _binding(self, z, layout, m, rel=1e-2):
        norms = np.zeros(m)
        pidx = self.st.pole_index(m)
        for kind, row, nb, L in layout:
            if kind not in ("brl", "pole"):
                continue
            seg = np.linalg.norm(z[row : row + nb * L].reshape(nb, L), axis=1)
            idx = np.arange(m) if kind == "brl" else pidx
            norms[idx] = np.maximum(norms[idx], seg)
        top = norms.max(initial=0.0)
        return tuple(np.flatnonzero(norms > rel * top).tolist()) if top > 0 else ()
