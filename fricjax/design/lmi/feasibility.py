"""The fast feasibility checker for fixed gains: a hand-written conic / barrier solver,
``FeasibilityChecker`` (warm-started, for tuning loops).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from fricjax.design.lmi.blocks import (
    _EPS,
    HinfResult,
    _check_settings,
    _nan_result,
    _result,
    _Settings,
)
from fricjax.design.lmi.conic import _basis, _Conic, _lmi_groups, _unpack
from fricjax.design.lmi.synthesis import (
    _binding_from_duals,
    _check_K,
    _check_solver,
    _cvxpy,
    _cvxpy_problem,
    _finish,
    _solve_cvxpy,
    _synthesize,
)
from fricjax.design.lmi.vertices import Vertices, _check_vertices
from fricjax.errors import ShapeError, SolverError, message

__all__ = ["FeasibilityChecker"]


class _Phase1(NamedTuple):
    status: str  # "feasible" or "undecided"
    x: np.ndarray  # last iterate (the strictly feasible point when "feasible")
    s: float  # its shift: max eig of every block F_b(x) < s
    lower: float  # lower bound on the optimal shift (-inf if none)
    newton: int  # Newton steps taken
    dual: np.ndarray | None  # reserved (None)


def _phase1(F0, Gk, x0, *, mu=20.0, max_newton=60, gap_tol=1e-10) -> _Phase1:
    """Phase-I barrier method for ``exists x: F_b(x) = F0_b + sum_k x_k Gk_kb < 0`` (all b).

    Solves ``min s s.t. F_b(x) <= s I`` by the primal log-det barrier (Boyd & Vandenberghe
    11.3, 11.6): ``f_t(x, s) = t s - sum_b log det(s I - F_b(x))``, damped Newton with
    backtracking, ``t <- mu t`` after each centering. Stops as soon as ``s < 0`` (a strictly
    feasible point: ``F_b(x) < s I < 0``, beyond float64 resolution). Every other outcome
    (``max_newton`` steps, the central-path bound ``s - (nu + sqrt(nu)) / t > 0``, the optimum
    within ``gap_tol`` of 0) is "undecided": it never claims infeasibility (the caller asks
    clarabel). ``F0 (nb, N, N)``, ``Gk (nv, nb, N, N)`` symmetric; numpy only.
    """
    nv = Gk.shape[0]
    nb, N = F0.shape[0], F0.shape[-1]
    nu_b = float(nb * N)
    eye = np.eye(N)
    Gf = Gk.reshape(nv, -1)

    def F(x):
        return F0 + (x @ Gf).reshape(nb, N, N)

    x = np.asarray(x0, float).copy()
    lmax = float(np.linalg.eigvalsh(F(x))[:, -1].max())
    if lmax < 0:
        return _Phase1("feasible", x, lmax, -np.inf, 0, None)
    s = lmax + max(0.1 * abs(lmax), 1e-9)
    t = nu_b / max(s, 1e-12)
    z = np.append(x, s)

    def logdet(S):
        try:
            L = np.linalg.cholesky(S)
        except np.linalg.LinAlgError:
            return None
        return 2.0 * float(np.sum(np.log(np.diagonal(L, axis1=-2, axis2=-1))))

    def S_of(z):
        return z[-1] * eye - F(z[:-1])

    S = S_of(z)
    ld = logdet(S)
    steps = 0
    lower = -np.inf
    centred = False
    while steps < max_newton:
        # centering at t
        while True:
            W = np.linalg.inv(S)
            M = np.empty((nv + 1, nb, N, N))
            M[:nv] = -(W[None] @ Gk)  # W dS/dx_k, dS/dx_k = -G_k
            M[nv] = W  # W dS/ds
            Mf = M.reshape(nv + 1, -1)
            H = Mf @ np.swapaxes(M, -1, -2).reshape(nv + 1, -1).T
            grad = -np.trace(M, axis1=-2, axis2=-1).sum(axis=1)
            grad[-1] += t
            d = 1.0 / np.sqrt(np.maximum(np.diag(H), 1e-300))  # Jacobi scaling
            try:
                dz = -d * np.linalg.solve(H * d[:, None] * d[None, :], d * grad)
            except np.linalg.LinAlgError:
                return _Phase1("undecided", z[:-1], float(z[-1]), lower, steps, None)
            lam2 = float(-grad @ dz)
            steps += 1
            f0 = t * z[-1] - ld
            a = 1.0
            while a > 1e-12:
                zn = z + a * dz
                Sn = S_of(zn)
                ldn = logdet(Sn)
                if ldn is not None and t * zn[-1] - ldn <= f0 - 0.25 * a * lam2:
                    break
                a *= 0.5
            else:
                return _Phase1("undecided", z[:-1], float(z[-1]), lower, steps, None)
            z, S, ld = zn, Sn, ldn
            # strictly feasible beyond what a re-check in float64 can resolve
            if z[-1] < -1e3 * N * _EPS * float(np.max(np.abs(S))):
                return _Phase1("feasible", z[:-1], float(z[-1]), lower, steps, None)
            centred = lam2 < 1e-8
            if centred or steps >= max_newton:
                break
        if not centred:
            break
        gap = (nu_b + math.sqrt(nu_b)) / t
        # central-path bound s* >= s - gap: reported, but not trusted as an infeasibility
        # certificate (on the badly scaled loop models it was wrong when the centring test
        # passed on an inexact Newton step), so the caller hands such cases to clarabel
        lower = max(lower, float(z[-1]) - gap)
        if lower > 0:
            return _Phase1("undecided", z[:-1], float(z[-1]), lower, steps, None)
        if gap < gap_tol * max(1.0, abs(float(z[-1]))):
            break
        t *= mu
    return _Phase1("undecided", z[:-1], float(z[-1]), lower, steps, None)


#: The fast path looks for ``P <= P_CAP_OVER_MARGIN * margin * I`` (with ``P >= margin I``:
#: condition number <= 1e12), so that ``K = Y P^-1`` re-checks in float64; an infeasible answer
#: whose certificate leans on that cap is undecided and goes to the slow path.
P_CAP_OVER_MARGIN = 1e12


class _Barrier:
    """Fast fixed-gamma feasibility: the LMI data of :func:`_lmi_groups` padded into one stack
    ``(nb, N, N)`` (padding: a constant ``-1`` on the diagonal, inactive since every shift
    ``s`` of interest is > -1) and :func:`_phase1`. Synthesis (``K=None``: find ``P, Y``) or
    analysis of a given ``K`` (find ``P``). The last point found is the next start (a tuner's
    candidates are close to each other, so it is often feasible already: zero Newton steps).
    """

    def __init__(self, sizes, st: _Settings):
        self.sizes, self.st = sizes, st
        self.p_cap = P_CAP_OVER_MARGIN * st.margin
        self._last = {}

    def data(self, v: Vertices, K=None):
        m, n, nu, nw, p = self.sizes
        basis = _basis(n, nu, True, K, self.st.gain_max is not None)
        groups = _lmi_groups(v, self.st, basis, self.st.gamma**2, self.p_cap)
        N = max(G.shape[-1] for _, G, _ in groups)
        nb = sum(G.shape[1] for _, G, _ in groups)
        F0 = np.zeros((nb, N, N))
        Gk = np.zeros((basis[1], nb, N, N))
        self.vertex_of_block = np.full(nb, -1)
        pidx = self.st.pole_index(m)
        row = 0
        for kind, G, marg in groups:
            k, Nb = G.shape[1], G.shape[-1]
            F0[row : row + k, :Nb, :Nb] = G[0] + marg * np.eye(Nb)  # F = G + margin I < s I
            Gk[:, row : row + k, :Nb, :Nb] = G[1:] - G[0]
            if Nb < N:
                F0[row : row + k, Nb:, Nb:] = -np.eye(N - Nb)
            if kind in ("brl", "pole"):
                self.vertex_of_block[row : row + k] = np.arange(m) if kind == "brl" else pidx
            if kind == "cap":
                self.vertex_of_block[row : row + k] = -2
            row += k
        return basis, F0, Gk

    def remember(self, P, K, analysis: bool):
        """Start the next run from the certificate ``(P, Y = K P)``."""
        iu = np.triu_indices(self.sizes[1])
        x = P[iu] if analysis else np.concatenate([P[iu], (K @ P).ravel()])
        if self.st.gain_max is not None:  # c between lambda_max(K P K^T) and P's floor
            lo = float(np.linalg.eigvalsh(K @ P @ K.T)[-1])
            d = 1.0 / np.asarray(self.st.gain_max)
            hi = float(np.linalg.eigvalsh(P / np.outer(d, d))[0])
            x = np.append(x, math.sqrt(lo * hi) if 0 < lo <= hi else lo)
        self._last["analysis" if analysis else "synthesis"] = x

    def solve(self, v: Vertices, K=None):
        m, n, nu, nw, p = self.sizes
        basis, F0, Gk = self.data(v, K)
        key = "analysis" if K is not None else "synthesis"
        x0 = self._last.get(key)
        if x0 is None:
            P0 = np.eye(n)
            x0 = np.concatenate([P0[basis[0]], np.zeros(basis[1] - len(basis[0][0]))])
            if self.st.gain_max is not None:
                x0[-1] = 1.0  # c
        sol = _phase1(F0, Gk, x0)
        if sol.status == "feasible":
            self._last[key] = sol.x
        P, Y = _unpack(sol.x, basis[0], n, nu, K)
        return sol, P, Y


class FeasibilityChecker:
    """Fast repeated LMI checks for vertex sets of one fixed size (the tuner's inner loop).

    Built once for ``(m, n, nu, nw, p)`` and the settings of :func:`synthesize`. Backends:

    * ``"barrier"`` (default when ``gamma`` is given): the conic data are the numpy LMI
      functions evaluated at the basis vectors (batched over vertices, ~1 ms), solved by a
      dedicated phase-I log-det barrier method (:func:`_phase1`, ~10 unknowns) that stops at
      the first strictly feasible point and starts from the last point found;
    * ``"direct"`` (default when ``gamma`` is None, i.e. minimizing gamma): the same data
      handed to clarabel directly;
    * ``"cvxpy"``: a DPP cvxpy problem built once with ``cp.Parameter`` vertex data.

    :meth:`check` ``(vertices, K=None)``: with ``K`` the analysis of that gain (find ``P``
    only: a candidate's own gains), otherwise synthesis (find ``P`` and ``Y``). Every feasible
    answer is re-checked by ``eigvalsh`` of every LMI at the returned point (``full_verify=True``
    adds the Hamiltonian H-infinity norms of :func:`verify`); a barrier answer that is
    undecided (optimum within 1e-10 of the boundary) or fails the check, and a clarabel answer
    that is inaccurate or fails it, is redone by the slow path :func:`synthesize` (CLARABEL then
    SCS) when ``fallback``.
    """

    def __init__(
        self,
        template: Vertices,
        *,
        gamma: float | None = None,
        max_pole: float | None = 3000.0,
        gain_bound=None,
        margin: float = 1e-6,
        backend: str = "auto",
        fallback: bool = True,
        pole_vertices=None,
        full_verify: bool = False,
    ):
        v = _check_vertices(template)
        _check_solver("CLARABEL")
        m, n, nu, nw, p = v.sizes
        self.st = _check_settings(gamma, max_pole, gain_bound, margin, pole_vertices, m, n)
        self.max_pole, self.gain_bound = self.st.max_pole, self.st.gain_bound
        self.gamma, self.margin, self.sizes, self.fallback = gamma, float(margin), v.sizes, fallback
        self.full_verify = bool(full_verify)
        if backend == "auto":
            backend = "direct"
        if backend not in ("barrier", "direct", "cvxpy"):
            raise SolverError(
                message("backend", "'auto', 'barrier', 'direct' or 'cvxpy'", backend, "pass 'auto'")
            )
        if backend == "barrier" and gamma is None:
            raise SolverError(
                message(
                    "backend",
                    "'direct' or 'cvxpy' when minimizing gamma",
                    "'barrier' with gamma=None",
                    "give gamma for the barrier (feasibility) backend",
                )
            )
        self.backend = backend
        self._conics = {}
        if backend == "barrier":
            self._barrier = _Barrier(v.sizes, self.st)
        elif backend == "cvxpy":
            cp = _cvxpy()
            self._pA = [cp.Parameter((n, n)) for _ in range(m)]
            self._pB1 = [cp.Parameter((n, nw)) for _ in range(m)]
            self._pB2 = [cp.Parameter((n, nu)) for _ in range(m)]
            self._pC1, self._pD2 = cp.Parameter((p, n)), cp.Parameter((p, nu))
            gsq = None if gamma is None else float(gamma) ** 2
            self._prob, self._P, self._Y, self._g, self._brl, self._pole = _cvxpy_problem(
                (self._pA, self._pB1, self._pB2, self._pC1, self._pD2, v.D1),
                n,
                nu,
                nw,
                p,
                gamma_sq=gsq,
                st=self.st,
            )
            self._D1 = v.D1

    def _conic(self, K):
        key = None if K is None else K.tobytes()
        if key not in self._conics:
            if len(self._conics) > 8:
                self._conics.clear()
            self._conics[key] = _Conic(self.sizes, self.st, K)
        return self._conics[key]

    def check(self, vertices: Vertices, K=None) -> HinfResult:
        """Feasibility (or min gamma) of the LMIs for ``vertices``; a verified HinfResult.

        ``K (nu, n)``: certify that gain (analysis, find ``P``); None: synthesize ``K``.
        """
        v = _check_vertices(vertices)
        if v.sizes != self.sizes:
            raise ShapeError(
                message(
                    "vertices",
                    f"sizes (m, n, nu, nw, p) = {self.sizes}",
                    v.sizes,
                    "build one FeasibilityChecker per problem size",
                )
            )
        m, n, nu, nw, p = self.sizes
        K = _check_K(K, nu, n)
        if self.backend == "cvxpy" and K is not None:
            raise SolverError(
                message("K", "None with backend='cvxpy'", "a gain", "use backend='auto'")
            )
        if self.backend == "cvxpy" and not np.array_equal(v.D1, self._D1):
            raise ShapeError(message("D1", "the template's D1", "a different D1", "rebuild"))
        st = self.st
        gsq = None if self.gamma is None else float(self.gamma) ** 2
        info = ""
        if self.backend == "barrier":
            sol, P, Y = self._barrier.solve(v, K)
            tag = "barrier"
            info = f"barrier: {sol.status} after {sol.newton} Newton steps"
            status, g, binding = sol.status, gsq, ()
            if sol.status == "feasible":
                status = "optimal"
        elif self.backend == "direct":
            sol = self._conic(K).solve(v, gsq)
            status, P, Y, g, binding = sol.status, sol.P, sol.Y, sol.g, sol.binding
            tag = "CLARABEL(direct)"
        else:
            for i in range(m):
                self._pA[i].value, self._pB1[i].value, self._pB2[i].value = v.A[i], v.B1[i], v.B2[i]
            self._pC1.value, self._pD2.value = v.C1, v.D2
            status, _ = _solve_cvxpy(self._prob, "CLARABEL")
            status = {"optimal": "optimal", "infeasible": "infeasible"}.get(status, "inaccurate")
            P, Y = self._P.value, self._Y.value
            g = (
                gsq
                if gsq is not None
                else (None if self._g.value is None else float(self._g.value))
            )
            binding = _binding_from_duals(self._brl, self._pole, m) if status == "optimal" else ()
            tag = "CLARABEL(cvxpy-param)"
        if status == "infeasible":
            why = info or "clarabel primal infeasibility certificate"
            return _nan_result(n, nu, "infeasible", tag, st, binding, np.nan, why)
        if status == "optimal" and P is not None:
            P = 0.5 * (P + P.T)
            Kr = Y @ np.linalg.inv(P) if K is None else K
            gam = float(self.gamma) if self.gamma is not None else math.sqrt(max(g, 0.0))
            res = _result(Kr, P, gam, "unverified", tag, st, binding, False, info)
            res = _finish(res, v, st, hinf=self.full_verify)
            if res.verified:
                return res
        if not self.fallback:
            return _nan_result(
                n, nu, "unverified", tag, st, binding, np.nan, f"fast path: {status}"
            )
        res = _synthesize(v, st, "CLARABEL", K)
        if self.backend == "barrier" and res.verified:  # the next barrier run starts here
            self._barrier.remember(res.P, res.K, K is not None)
        return res

    def check_many(self, batch: Sequence[Vertices], K=None) -> list[HinfResult]:
        """:meth:`check` for each vertex set of ``batch`` (same sizes), in order, each
        starting from the previous certificate; ``K`` None, one ``(nu, n)`` gain for all, or a
        sequence of gains (one per vertex set). A list of results."""
        if K is None or np.ndim(K) <= 2 and not isinstance(K, (list, tuple)):
            Ks = [K] * len(batch)
        else:
            Ks = list(K)
            if len(Ks) != len(batch):
                raise ShapeError(
                    message("K", f"{len(batch)} gains (one per vertex set)", len(Ks), "match them")
                )
        return [self.check(v, k) for v, k in zip(batch, Ks)]
