"""Polytopic H-infinity state-feedback synthesis in cvxpy (Clarabel/SCS): ``synthesize``."""

from __future__ import annotations

import math
import warnings

import numpy as np

from fricjax.design.lmi.blocks import (
    _SOLVERS,
    HinfResult,
    _check_settings,
    _nan_result,
    _result,
    _Settings,
)
from fricjax.design.lmi.conic import _Conic
from fricjax.design.lmi.verification import _verify_arrays
from fricjax.design.lmi.vertices import Vertices, _check_vertices, _finite_array
from fricjax.errors import ShapeError, SolverError, message

__all__ = ["synthesize"]


# ----------------------------------------------------------------------------------------------
# cvxpy formulation (the slow, reference path)
# ----------------------------------------------------------------------------------------------


def _cvxpy():
    try:
        import cvxpy as cp
    except ImportError as exc:  # pragma: no cover - cvxpy is a hard dependency
        raise SolverError(
            message("cvxpy", "an installed cvxpy", "ImportError", "pip install cvxpy")
        ) from exc
    return cp


def _check_solver(solver: str) -> str:
    s = str(solver).upper()
    if s not in _SOLVERS:
        raise SolverError(
            message("solver", f"one of {_SOLVERS}", solver, "pass solver='CLARABEL' or 'SCS'")
        )
    cp = _cvxpy()
    if s not in cp.installed_solvers():
        raise SolverError(
            message(
                "solver", f"{s} installed for cvxpy", "not installed", f"pip install {s.lower()}"
            )
        )
    return s


def _solve_cvxpy(prob, solver):
    cp = _cvxpy()
    kwargs = {}
    if solver == "SCS":
        # tight eps as asked of a fallback; capped so a hopeless case cannot hang a caller
        kwargs = dict(eps_abs=1e-9, eps_rel=1e-9, max_iters=50_000, time_limit_secs=30.0)
    try:
        with warnings.catch_warnings():  # "may be inaccurate": handled by status + verify
            warnings.simplefilter("ignore", UserWarning)
            prob.solve(solver=solver, **kwargs)
    except cp.error.SolverError as exc:
        return "solver_error", str(exc).splitlines()[0]
    return prob.status, ""


def _cvxpy_problem(data, n, nu, nw, p, *, gamma_sq, st: _Settings, K=None):
    """Build the LMI problem; ``data`` entries may be numpy constants or ``cp.Parameter``s.

    ``data = (As, B1s, B2s, C1, D2, D1)`` with ``As`` etc. lists over vertices. ``gamma_sq``:
    ``None`` (minimize ``gamma^2``), a number or a parameter. Returns ``(problem, P, Y, g,
    brl_constraints, pole_constraints)`` (``pole_constraints[i]`` None where vertex ``i`` has
    no disk). Products are parameter @ variable only (DPP). ``K`` given: analysis of that gain,
    ``Y = K P`` (only ``P`` is sought).
    """
    cp = _cvxpy()
    As, B1s, B2s, C1, D2, D1 = data
    margin = st.margin
    P = cp.Variable((n, n), symmetric=True, name="P")
    Y = cp.Variable((nu, n), name="Y") if K is None else np.asarray(K, float) @ P
    g = cp.Variable(name="gamma_sq") if gamma_sq is None else gamma_sq
    cons = [P - margin * np.eye(n) >> 0]
    brl, pole = [], []
    disk = set(st.pole_index(len(As)).tolist())
    r = st.max_pole
    for i, (A, B1, B2) in enumerate(zip(As, B1s, B2s)):
        M = A @ P + B2 @ Y
        CP = C1 @ P + D2 @ Y
        L = cp.bmat(
            [
                [M + M.T, B1, CP.T],
                [B1.T, -np.eye(nw), D1.T],
                [CP, D1, -g * np.eye(p)],
            ]
        )
        brl.append(-L - margin * np.eye(n + nw + p) >> 0)
        if i in disk:
            R = cp.bmat([[-r * P, M], [M.T, -r * P]])
            pole.append(-R - margin * np.eye(2 * n) >> 0)
        else:
            pole.append(None)
    cons += brl + [c for c in pole if c is not None]
    if st.gain_max is not None:
        c = cp.Variable(name="gain_scale")
        cons.append(cp.bmat([[c * np.eye(nu), Y], [Y.T, P]]) >> 0)
        cons.append(P - c * np.diag(1.0 / st.gain_max**2) >> 0)
    obj = cp.Minimize(g) if gamma_sq is None else cp.Minimize(0)
    return cp.Problem(obj, cons), P, Y, g, brl, pole


def _binding_from_duals(brl, pole, m, rel=1e-4):
    norms = np.zeros(m)
    for cons in (brl, pole):
        for i, c in enumerate(cons):
            dv = None if c is None else c.dual_value
            if dv is not None:
                norms[i] = max(norms[i], float(np.linalg.norm(dv)))
    top = norms.max(initial=0.0)
    return tuple(np.flatnonzero(norms > rel * top).tolist()) if top > 0 else ()


def synthesize(
    vertices: Vertices,
    *,
    gamma: float | None = None,
    max_pole: float | None = 3000.0,
    gain_bound=None,
    margin: float = 1e-6,
    solver: str = "CLARABEL",
    pole_vertices=None,
    K=None,
) -> HinfResult:
    """Polytopic H-infinity state feedback ``u = K x`` by LMIs (cvxpy, built and solved cold).

    ``gamma=None``: minimize ``gamma^2`` subject to the bounded-real LMI at every vertex (module
    docstring); ``gamma`` given: feasibility at that level. All LMIs are imposed ``<=
    -margin I`` and ``P >= margin I``. ``max_pole`` (rad/s, ``None`` = no disk): every
    closed-loop pole of the vertices ``pole_vertices`` (default all) in ``|s| < max_pole``.
    ``gain_bound``: a scalar ``k`` (``||K||_2 <= k``) or per-state scales ``(n,)``
    (``||K diag(1/gain_bound)||_2 <= 1``), by ``[[c I, Y], [Y^T, P]] >= 0`` and ``P >=
    c diag(gain_bound^-2)`` with a free scalar ``c`` (sufficient, conservative). ``solver``
    is tried first, then the other of CLARABEL / SCS (SCS with eps 1e-9) when it fails, is
    inaccurate or its point does not verify. ``K (nu, n)`` given: analysis of that gain
    (find ``P`` only, ``Y = K P``).
    Returns :class:`HinfResult`; its status is ``"optimal"``/``"feasible"`` only if
    :func:`verify` passed.
    """
    v = _check_vertices(vertices)
    solver = _check_solver(solver)
    m, n, nu, nw, p = v.sizes
    st = _check_settings(gamma, max_pole, gain_bound, margin, pole_vertices, m, n)
    return _synthesize(v, st, solver, _check_K(K, nu, n))


def _check_K(K, nu, n):
    if K is None:
        return None
    K = _finite_array("K", K, (1, 2))
    if K.size != nu * n:
        raise ShapeError(
            message("K", f"shape ({nu}, {n})", f"shape {K.shape}", "one gain row per input")
        )
    return K.reshape(nu, n)


def _synthesize(v: Vertices, st: _Settings, solver: str, K=None) -> HinfResult:
    m, n, nu, nw, p = v.sizes
    data = (list(v.A), list(v.B1), list(v.B2), v.C1, v.D2, v.D1)
    gsq = None if st.gamma is None else st.gamma**2
    order = [solver] + [s for s in _SOLVERS if s != solver and s in _cvxpy().installed_solvers()]
    notes, infeasible_by, last = [], None, None
    for s in order:
        prob, P, Y, g, brl, pole = _cvxpy_problem(data, n, nu, nw, p, gamma_sq=gsq, st=st, K=K)
        status, err = _solve_cvxpy(prob, s)
        notes.append(f"{s}: {status}{' ' + err if err else ''}")
        if status in ("infeasible", "infeasible_inaccurate"):
            infeasible_by = infeasible_by or s
            if status == "infeasible":
                break
            continue
        if status not in ("optimal", "optimal_inaccurate") or P.value is None:
            continue
        Pv = 0.5 * (P.value + P.value.T)
        Kv = Y.value @ np.linalg.inv(Pv) if K is None else K
        gam = st.gamma if st.gamma is not None else math.sqrt(max(float(g.value), 0.0))
        res = _result(
            Kv,
            Pv,
            gam,
            "unverified",
            s,
            st,
            _binding_from_duals(brl, pole, m),
            False,
            "; ".join(notes),
        )
        res = _finish(res, v, st)
        if res.verified:
            return res
        last = res
    if infeasible_by is not None:
        return _infeasible_result(v, st, infeasible_by, notes, K)
    if last is not None:
        return last
    return _nan_result(n, nu, "solver_error", order[-1], st, (), np.nan, "; ".join(notes))


def _finish(res: HinfResult, v: Vertices, st: _Settings, hinf: bool = True) -> HinfResult:
    """Verify ``res``; set status/verified; for a fixed gamma report near-active vertices.

    With a fixed gamma the interior-point answer is central and every dual is ~0, so
    "binding" means primal near-activity instead: LMI maximum eigenvalue above ``-10 margin``.
    """
    rep = _verify_arrays(*v, res.K, res.P, res.gamma, 0.0, st, 1e-9, hinf=hinf)
    if not rep.ok:
        info = (res.info + " | verify: " + "; ".join(rep.reasons)).strip(" |")
        return res._replace(status="unverified", verified=False, info=info)
    binding = res.binding
    fixed = st.gamma is not None
    if fixed:
        near = np.maximum(rep.lmi_max_eig, rep.pole_lmi_max_eig)
        binding = tuple(np.flatnonzero(near > -10 * res.margin).tolist())
    status = "feasible" if fixed else "optimal"
    return res._replace(status=status, verified=True, binding=binding)


def _infeasible_result(v, st: _Settings, solver, notes, K=None):
    """Status "infeasible" with binding vertices from a dual certificate, best gamma if any."""
    m, n, nu, nw, p = v.sizes
    gsq = None if st.gamma is None else st.gamma**2
    binding = _alone_infeasible(v, st, gsq, K)
    how = "infeasible alone"
    if not binding:  # only jointly infeasible: the vertices carrying the dual certificate
        sol = _Conic(v.sizes, st, K).solve(v, gsq)
        binding = sol.binding if sol.status == "infeasible" else ()
        how = "in the dual certificate"
    best = np.nan
    if st.gamma is not None:  # report the best level this polytope admits, if it admits one
        free = _synthesize(v, st._replace(gamma=None), solver, K)
        if free.verified:
            best = free.gamma
    info = "; ".join(notes) + f" | vertices {how}: {list(binding)}"
    return _nan_result(n, nu, "infeasible", solver, st, binding, best, info)


def _alone_infeasible(v, st: _Settings, gamma_sq, K=None) -> tuple:
    """Indices of vertices whose LMIs are infeasible on their own (one tiny solve each)."""
    m = v.sizes[0]
    disk = set(st.pole_index(m).tolist())
    out = []
    for i in range(m):
        vi = Vertices(v.A[i : i + 1], v.B1[i : i + 1], v.B2[i : i + 1], v.C1, v.D2, v.D1)
        sti = st._replace(pole_vertices=(0,) if i in disk else ())
        if _Conic((1,) + v.sizes[1:], sti, K).solve(vi, gamma_sq).status in (
            "infeasible",
            "inaccurate_infeasible",
        ):
            out.append(i)
    return tuple(out)
