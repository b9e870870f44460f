"""Sampled-data synthesis and certificates on the polytope of the loop the simulator runs.

Vertices (:mod:`fricjax.design.sampled_vertices`): every operating node (the fuzzy nodes) times
every corner of a mismatch box over the sweep's parameters (the joint's uncertainty box,
:mod:`fricjax.uncertainty`: +-20 % stated), each the exact sampled model of
:mod:`fricjax.design.sampled_model` (``x+ = A x + B u + Bw w``, ``y = C x``, ``u = K y``),
duplicates merged. This module synthesizes ``K`` on them: by the
exact search (:func:`synthesize_search`, the default) or by LMIs (:func:`synthesize_sampled`),
whose certificate :func:`fricjax.design.sampled_json.sampled_json` writes.

Synthesis (after de Oliveira, Geromel and Bernussou's extended discrete-time LMIs): in
coordinates where ``y`` are the first two states (error coordinates for the near-identical
positions ``q, q_prev, q_link``, then a diagonal balancing of the scales), a common slack
``G = [[G11, 0], [G21, G22]]`` and ``Yh = [Y1, 0]`` give ``K = Y1 G11^-1`` and, per vertex
``v`` with its own ``P_v``,

* stability with decay ``rho``:  ``[[rho^2 P_v, A_v G + B_v Yh], [*, G + G' - P_v]] > 0``
  (implies ``A_cl P_v A_cl' < rho^2 P_v``);
* on the nominal node models, two H2 bounds (gramians ``P_v >= A_cl P_v A_cl' + Bn Bn'`` of the
  noises, ``Q_v`` of a unit torque disturbance, via ``[[P - Bn Bn', A G + B Yh], [*, G + G' - P]]
  > 0``), ``[[Wd, Cd G + Dd Yh], [*, G + G' - P]] > 0`` for the chatter ``tau_cmd - tau_prev``
  and ``[[We, Ce G], [*, G + G' - Q]] > 0`` for the error;
* the effort constraint ``sum_i w_i Wd_i <= bound^2`` (``w_i`` the reference's time at node
  ``i``): the predicted chatter; the objective ``sum_i w_i We_i``: the error's H2 norm, which
  ``K`` moves.

The corners enter by cutting planes: the LMIs hold on an active set (the nominal nodes, then the
vertices of largest spectral radius), and ``K`` is accepted only when every vertex of the box has
spectral radius below 1. Nonlinear parameters (``k_z``, the DOB cut-off) are searched in an outer
loop (:func:`synthesize_best`).

:func:`fricjax.design.sampled_certificate.certify_sampled` is the fast per-candidate check (cached
open-loop vertices, one batched eigenvalue call). It certifies: every *frozen* node model at
every corner of the box is stable (spectral radius < 1). It does not certify: switching
between nodes (the memberships' motion), the quantization's nonlinearity (modelled as white
noise), saturation, or parameter values between the corners (the box's interior is not convex
in these matrices).

Over 500 lines: two syntheses of the same problem (the exact search and the LMI form) share its
coordinates, figures and JSON.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from fricjax.controllers import registry
from fricjax.design.common_lyapunov import DEFAULT_MARGIN, common_lyapunov
from fricjax.design.diagnosis import conflicting_nodes, corner_conflicts, node_reason
from fricjax.design.sampled_certificate import (  # noqa: F401 (re-exported)
    _CACHE,  # noqa: F401
    CertResult,
    certify_sampled,
)
from fricjax.design.sampled_model import KINDS, node_weights
from fricjax.design.sampled_vertices import (  # noqa: F401 (re-exported: the sampled design's names)
    _PLANTS,
    Transformed,
    VertexSet,
    _hat_closed,
    _scales,
    build_vertices,
    closed_loops,
    controller_lti,
    default_nodes,
    gain_grid,
    gain_ranges,
    log_grid,
    spectral_radii,
    subset,
    transform,
    unstabilizable_nodes,
)
from fricjax.metrics import default_chatter_bound

#: Default decay bound of the LMIs' stability condition (spectral radius).
RHO_MAX = 0.9995


# --- synthesis -----------------------------------------------------------------------------


class SampledResult(NamedTuple):
    """Outcome of :func:`synthesize_sampled`.

    ``K (1, 2)`` on ``y = (e, v)`` (NaN if none), ``gains`` the controller's gains with it,
    ``status`` ("optimal", "infeasible", "solver_error", "not_certified"), ``binding`` the
    constraint that binds or fails, ``rho`` the spectral radius of every vertex, ``P`` one
    Lyapunov certificate per active vertex (natural coordinates) and ``active`` their indices,
    ``predicted_chatter`` [N m] and ``predicted_error`` (H2 of a unit torque disturbance to the
    error [rad per N m]), ``vertices`` the :class:`VertexSet`.
    """

    K: np.ndarray
    gains: Any
    status: str
    binding: str
    rho: np.ndarray
    P: list
    active: list
    predicted_chatter: float
    predicted_error: float
    vertices: VertexSet
    info: dict


def _solve(tv: Transformed, vs: VertexSet, active, w, bound, rho, solver, eps=1e-7):
    import cvxpy as cp

    n = tv.A.shape[1]
    G11 = cp.Variable((2, 2))
    G21 = cp.Variable((n - 2, 2))
    G22 = cp.Variable((n - 2, n - 2))
    G = cp.bmat([[G11, np.zeros((2, n - 2))], [G21, G22]])
    Y1 = cp.Variable((1, 2))
    Yh = cp.hstack([Y1, np.zeros((1, n - 2))])
    cons, Ps, tags = [], {}, []
    I2 = np.eye(2 * n)
    chat_terms, err_terms = [], []
    wmap = {float(x): float(wi) for x, wi in zip(sorted(set(vs.node.tolist())), w)}
    Bn = tv.Bw[:, :, :2]
    Bd = tv.Bw[:, :, 2:]

    def sym(M):
        return 0.5 * (M + M.T)

    for v in active:
        P = cp.Variable((n, n), symmetric=True)
        Ps[v] = P
        AG = tv.A[v] @ G + tv.B[v] @ Yh
        if vs.nominal[v]:
            M = cp.bmat([[P - Bn[v] @ Bn[v].T, AG], [AG.T, G + G.T - P]])
            cons.append(sym(M) >> eps * I2)
            tags.append(("chatter gramian", v))
            Q = cp.Variable((n, n), symmetric=True)
            M2 = cp.bmat([[Q - Bd[v] @ Bd[v].T, AG], [AG.T, G + G.T - Q]])
            cons.append(sym(M2) >> eps * I2)
            tags.append(("error gramian", v))
            Wd = cp.Variable((1, 1))
            We = cp.Variable((1, 1))
            Zd = tv.Cd[v] @ G + tv.Dd[v] @ Yh
            cons.append(sym(cp.bmat([[Wd, Zd], [Zd.T, G + G.T - P]])) >> 0)
            tags.append(("chatter output", v))
            Ze = tv.Ce[v] @ G
            cons.append(sym(cp.bmat([[We, Ze], [Ze.T, G + G.T - Q]])) >> 0)
            tags.append(("error output", v))
            wi = wmap[float(vs.node[v])]
            chat_terms.append(wi * Wd[0, 0])
            err_terms.append(wi * We[0, 0])
        M = cp.bmat([[rho**2 * P, AG], [AG.T, G + G.T - P]])
        cons.append(sym(M) >> eps * I2)
        tags.append(("stability", v))
    chat = cp.sum(cp.hstack(chat_terms))
    err = cp.sum(cp.hstack(err_terms))
    csc = bound**2 / tv.cw[0] ** 2
    cons.append(chat <= csc)
    tags.append(("chatter bound", -1))
    # bounded slack keeps the problem compact (G is determined up to scale only through P)
    cons.append(cp.norm(G11, "fro") <= 1e6)
    tags.append(("slack bound", -1))
    prob = cp.Problem(cp.Minimize(err), cons)
    try:
        prob.solve(solver=solver)
    except cp.error.SolverError as e:
        return None, "solver_error", str(e).splitlines()[0][:200], None
    if prob.status not in ("optimal", "optimal_inaccurate"):
        # which constraint binds: drop the chatter bound and see whether it becomes feasible
        return None, prob.status, "unknown", None
    K = Y1.value @ np.linalg.inv(G11.value)
    Pn = {v: Ps[v].value for v in active}
    return (
        K,
        prob.status,
        "",
        (
            Pn,
            float(chat.value) * tv.cw[0] ** 2,
            float(err.value) * tv.cw[2] ** 2,
        ),
    )


def _binding(tv, vs, active, w, bound, rho, solver):
    """The constraint that makes an infeasible request so: re-solve without each in turn."""
    K, st, _, _ = _solve(tv, vs, active, w, 1e3, rho, solver)
    if K is not None:
        return "chatter bound (the effort constraint)"
    nom = [v for v in active if vs.nominal[v]]
    K, st, _, _ = _solve(tv, vs, nom, w, 1e3, rho, solver)
    if K is not None:
        return "stability of the box corners"
    for v in nom:
        K, st, _, _ = _solve(tv, vs, [v], w, 1e3, rho, solver)
        if K is None:
            return f"stability of node v = {float(vs.node[v]):g} rad/s (nominal)"
    return "stability of the nominal nodes together (no common K)"


def synthesize_sampled(
    kind: str,
    gains,
    joint,
    box=None,
    *,
    dt: float = 1e-3,
    chatter_bound: float | None = None,
    nodes=None,
    weights=None,
    rho: float = RHO_MAX,
    rounds: int = 8,
    add_per_round: int = 6,
    solver: str = "CLARABEL",
    vertices: VertexSet | None = None,
) -> SampledResult:
    """``K`` minimizing the error's H2 norm under the chatter bound, stable on every vertex.

    ``gains`` fixes everything but ``K`` (e.g. ``k_z``, the DOB cut-off and nominal model);
    ``chatter_bound`` [N m] defaults to :func:`fricjax.metrics.default_chatter_bound`;
    ``weights`` (one per node) to :func:`fricjax.design.sampled_model.node_weights`.
    """

    vs = (
        build_vertices(kind, gains, joint, box, dt=dt, nodes=nodes)
        if vertices is None
        else vertices
    )
    bound = default_chatter_bound(joint) if chatter_bound is None else float(chatter_bound)
    unodes = sorted(set(vs.node.tolist()))
    if weights is None:
        w = node_weights(
            unodes, membership=getattr(getattr(gains, "fuzzy", None), "membership", None)
        )
    else:
        w = np.asarray(weights, float)
    tv = transform(vs)
    scale_y = tv.s[:2]
    active = list(np.flatnonzero(vs.nominal))
    info = {"rounds": 0, "n_vertices": int(len(vs.node)), "n_states": len(vs.names)}
    last = None
    for r in range(rounds):
        Kh, st, err, extra = _solve(tv, vs, active, w, bound, rho, solver)
        info["rounds"] = r + 1
        if Kh is None:
            binding = (
                err if st == "solver_error" else _binding(tv, vs, active, w, bound, rho, solver)
            )
            nanK = np.full((1, 2), np.nan)
            return SampledResult(
                nanK,
                None,
                "solver_error" if st == "solver_error" else "infeasible",
                binding,
                np.full(len(vs.node), np.nan),
                [],
                active,
                math.nan,
                math.nan,
                vs,
                info,
            )
        K = Kh / scale_y[None, :]  # u = Kh y_hat = Kh y / s_y
        rhos = spectral_radii(vs, K)
        last = (K, extra, rhos)
        bad = [int(i) for i in np.argsort(-rhos) if rhos[i] >= rho and i not in active]
        if not bad:
            break
        active += bad[:add_per_round]
    K, (Pn, chat, err), rhos = last
    ok = bool(np.all(rhos < 1.0))
    # certificates in natural coordinates: x_hat = S^-1 T x, so P_x = T^-1 S P S T^-T
    Ti = np.linalg.inv(tv.T)
    Ps = [Ti @ (tv.s[:, None] * Pn[v] * tv.s[None, :]) @ Ti.T for v in active]
    g = KINDS[kind].from_K(gains, K)
    return SampledResult(
        K,
        g,
        "optimal" if ok else "not_certified",
        "" if ok else f"spectral radius {rhos.max():.6f} at vertex {int(np.argmax(rhos))}",
        rhos,
        Ps,
        [int(a) for a in active],
        math.sqrt(max(chat, 0.0)),
        math.sqrt(max(err, 0.0)),
        vs,
        info,
    )


def outer_grid(kind: str, gains) -> list:
    """The outer loop's candidates: the registry's ``outer`` of ``kind``
    (:mod:`fricjax.controllers.registry`; ``k_z`` of the proposed controller, the cut-off of a
    DOB or fuzzy_ff over a log grid); a kind without one (PD) has none."""

    outer = registry.get(kind).outer
    return [gains] if outer is None else outer[1](gains)


def synthesize_best(kind: str, gains, joint, box=None, *, candidates=None, method="search", **kw):
    """:func:`synthesize_search` (or ``method="lmi"``: :func:`synthesize_sampled`) for every
    outer candidate (:func:`outer_grid`: ``k_z`` or the DOB cut-off); returns ``(best, all)``.

    The candidates compete in groups by how many nodes no gain stabilizes even alone
    (``info["unstabilizable_alone"]``), the fewest first: a node that one candidate can
    stabilize is given up at another only when no candidate of the fewer is certified (an
    unseen compliant joint's DOB: certified at no cut-off with ``v = 0`` in, at one without it;
    the node is then printed as left out, with its reason), and never for a certificate of fewer
    than half the nodes (a DOB whose 80 Hz cut-off destabilizes every moving node would
    otherwise be "certified" on ``v = 0`` alone, and diverge). Within a group the certified
    result that leaves out the fewest nodes in all (conflicts included), then of least predicted
    error; else the failure of least predicted chatter among the fewest (its binding says what
    to relax: :func:`fricjax.design.nearest.nearest_feasible`)."""
    cands = outer_grid(kind, gains) if candidates is None else candidates
    fn = synthesize_search if method == "search" else synthesize_sampled
    results = [fn(kind, g, joint, box, **kw) for g in cands]
    alone = [len(r.info.get("unstabilizable_alone", ())) for r in results]
    n_nodes = max((_n_nodes(r) for r in results), default=0)
    left = lambda r: len(r.info.get("unstabilizable_nodes", {}))  # noqa: E731
    for n in sorted(set(alone)):  # the fewest first; never a certificate of a minority of nodes
        if n > 0 and 2 * n > n_nodes:
            break
        ok = [r for r, k in zip(results, alone) if k == n and r.status == "optimal"]
        if ok:
            return min(ok, key=lambda r: (left(r), r.predicted_error)), results
    fewest = [r for r, k in zip(results, alone) if k == min(alone)]
    return min(fewest, key=chatter_or_inf), results  # the failure nearest to an answer


def _n_nodes(r: SampledResult) -> int:
    """The number of operating nodes a search ``r`` started from (kept and left out)."""
    kept = set(np.asarray(r.vertices.node).tolist()) if r.vertices is not None else set()
    return len(kept | {float(v) for v in r.info.get("unstabilizable_nodes", {})})


def chatter_or_inf(r: SampledResult) -> float:
    """``r``'s predicted chatter [N m], ``inf`` where it has none (the sort key of how near a
    failed search is to an answer)."""
    c = r.predicted_chatter
    return c if math.isfinite(c) else math.inf


# --- exact search over K (the default synthesis) ------------------------------------------


def gramians(A, Q, tol: float = 1e-15, max_doublings: int = 60):
    """``X = A X A' + Q`` for stacks ``A (m, n, n)`` (every spectral radius < 1; any leading
    shape) and ``Q`` of the same shape by Smith's doubling: ``X <- X + A X A'``, ``A <- A A``, until
    ``A^(2^k)`` is below ``tol`` relative (about ``log2(35 / (1 - rho))`` steps: 17 at
    ``rho = 0.9995``), every matrix of the stack at once."""
    X = np.array(Q, float)
    Ak = np.array(A, float)
    for _ in range(max_doublings):
        X = X + Ak @ X @ np.swapaxes(Ak, -1, -2)
        Ak = Ak @ Ak
        if np.max(np.abs(Ak)) < tol:
            break
    return X


def h2_figures(tv: Transformed, vs: VertexSet, Ks, w, idx):
    """``(chatter (k,), error (k,))`` predicted at each ``Ks (k, 1, 2)`` over the vertices
    ``idx``, weighted by ``w`` per node: ``chatter = sqrt(sum_i w_i ||noise -> tau_cmd -
    tau_prev||_2^2)`` [N m], ``error = sqrt(sum_i w_i ||unit torque -> e||_2^2)``; ``inf``
    where a vertex has spectral radius >= :data:`RHO_MAX`. The gramians of every (K, vertex)
    are computed together (:func:`gramians`)."""
    Ks = np.asarray(Ks, float).reshape(-1, 1, 2)
    idx = np.asarray(idx)
    Acl = _hat_closed(tv, Ks, idx)  # (k, m, n, n)
    k, m, n = Acl.shape[:3]
    ch, er = np.full(k, math.inf), np.full(k, math.inf)
    good = np.flatnonzero(np.max(np.abs(np.linalg.eigvals(Acl)), axis=(-1, -2)) < RHO_MAX)
    if good.size == 0:
        return ch, er
    wmap = {float(x): float(wi) for x, wi in zip(sorted(set(vs.node.tolist())), w)}
    wv = np.array([wmap[float(vs.node[v])] for v in idx])
    Bn = tv.Bw[idx][:, :, :2] * tv.cw[0]
    Bd = tv.Bw[idx][:, :, 2:] * tv.cw[2]
    A = Acl[good]
    X = gramians(A, np.broadcast_to(Bn @ np.swapaxes(Bn, 1, 2), A.shape))
    Xd = gramians(A, np.broadcast_to(Bd @ np.swapaxes(Bd, 1, 2), A.shape))
    Cz = np.broadcast_to(tv.Cd[idx][:, 0], (good.size, m, n)).copy()  # Cd + Dd K on y
    Cz[..., :2] += tv.Dd[idx][None, :, 0, :1] * (Ks[good] * tv.s[:2])
    Ce = tv.Ce[idx][:, 0]
    c = np.einsum("bvi,bvij,bvj->bv", Cz, X, Cz)
    e = np.einsum("vi,bvij,vj->bv", Ce, Xd, Ce)
    ch[good] = np.sqrt(np.maximum(c @ wv, 0.0))
    er[good] = np.sqrt(np.maximum(e @ wv, 0.0))
    return ch, er


def _search(tv, vs, w, bound, grid, common=False):
    """Best ``(kp, kd)`` on a log grid: least error, chatter <= bound, stable at every vertex
    (with ``common``: and one common Lyapunov matrix for all of them, :func:`_first_common`).
    Returns ``(K, chatter, error, binding)``."""
    nom = np.flatnonzero(vs.nominal)
    Ks = gain_grid(grid[0], grid[1])
    rho_nom = np.max(np.abs(np.linalg.eigvals(_hat_closed(tv, Ks, nom))), axis=(-1, -2))
    stable = np.flatnonzero(rho_nom < 1.0)
    if stable.size == 0:
        return None, math.nan, math.nan, "stability of the nominal nodes (no K on the grid)"
    chs, ers = h2_figures(tv, vs, Ks[stable], w, nom)
    figs = [(i, c, e) for i, c, e in zip(stable, chs, ers) if math.isfinite(e) and e > 0]
    if not figs:
        return None, math.nan, math.nan, f"stability with decay {RHO_MAX} of the nominal nodes"
    feas = sorted([f for f in figs if f[1] <= bound], key=lambda f: f[2])
    if not feas:
        best = min(f[1] for f in figs)
        return None, best, math.nan, f"chatter bound (least predicted chatter {best:.3g} N m)"
    # the box corners of the candidates in ascending error, in doubling batches, until one is
    # stable at every vertex; the vertices that failed a candidate are checked first (cutting
    # planes: the same few corners reject most candidates, one small eigenvalue call each)
    Kf = np.stack([Ks[i] for i, _, _ in feas[:200]])
    if common:
        i, why = _first_common(tv, nom, Kf)
        if i is None:
            return None, feas[0][1], feas[0][2], why
    else:
        i = _first_stable(tv, Kf)
    if i is not None:
        _, ch, er = feas[i]
        return Kf[i], ch, er, ""
    return None, feas[0][1], feas[0][2], "stability of the box corners"


#: Candidates (in ascending predicted error) :func:`_first_common` tries before giving up.
COMMON_CANDIDATES = 12


def _first_common(tv: Transformed, nom, Ks, limit: int = COMMON_CANDIDATES):
    """``(index, reason)``: the first ``K`` of ``Ks (k, 1, 2)`` (at most ``limit`` tried) whose
    closed loops share one Lyapunov matrix (:func:`fricjax.design.common_lyapunov.common_lyapunov`):
    first on the nominal node models ``nom`` alone (a few small solves), then, stable at every
    vertex, on the whole polytope. ``(None, reason)`` if none does."""

    def balanced(A, idx):
        d = _scales(A, idx)
        return A / d[None, :, None] * d[None, None, :]

    n_nom = 0
    for i in range(min(limit, len(Ks))):
        An = _hat_closed(tv, Ks[i], nom)[0]
        if common_lyapunov(balanced(An, np.arange(len(nom))), DEFAULT_MARGIN).status != "feasible":
            continue
        n_nom += 1
        A = _hat_closed(tv, Ks[i])[0]
        if np.max(np.abs(np.linalg.eigvals(A))) >= 1.0:
            continue
        if common_lyapunov(balanced(A, nom), DEFAULT_MARGIN).status == "feasible":
            return i, ""
    where = "the box's vertices" if n_nom else "the nominal node models alone"
    return None, (
        f"common Lyapunov matrix: none for the {min(limit, len(Ks))} best candidates on {where}"
    )


def _first_stable(tv: Transformed, Ks) -> int | None:
    """Index of the first ``K`` of ``Ks (k, 1, 2)`` whose closed loop is stable at every vertex
    of ``tv`` (module docstring of :func:`_search`), or None."""
    hard = np.zeros(0, int)
    lo, size = 0, 1
    while lo < len(Ks):
        part = np.arange(lo, min(lo + size, len(Ks)))
        if hard.size:  # the vertices that rejected earlier candidates first
            rh = np.max(np.abs(np.linalg.eigvals(_hat_closed(tv, Ks[part], hard))), axis=-1)
            part = part[np.all(rh < 1.0, axis=1)]
        if part.size:
            rho = np.max(np.abs(np.linalg.eigvals(_hat_closed(tv, Ks[part]))), axis=-1)
            ok = np.flatnonzero(np.all(rho < 1.0, axis=1))
            if ok.size:
                return int(part[ok[0]])
            hard = np.union1d(hard, np.argmax(rho, axis=1))
        lo, size = lo + size, min(2 * size, 32)
    return None


def most_stable_gain(kind: str, gains, joint, box=None, *, dt=1e-3, nodes=None, points=25):
    """``(K (1, 2) or None, margin)``: of the log grid of :func:`gain_ranges`, the ``K = (-kp,
    -kd)`` stable at every vertex of the box whose nominal nodes are the most stable (the
    candidates in descending nominal margin, the box corners checked in doubling batches);
    ``margin = 1 - max spectral radius`` over the box. A certified point to start a search from
    when no ``K`` meets a synthesis's chatter bound."""
    vs = build_vertices(kind, gains, joint, box, dt=dt, nodes=nodes)
    tv = transform(vs)
    Ks = gain_grid(*(log_grid(r, points) for r in gain_ranges(joint)))
    nom = np.flatnonzero(vs.nominal)
    rho_nom = np.max(np.abs(np.linalg.eigvals(_hat_closed(tv, Ks, nom))), axis=(-1, -2))
    order = np.array([i for i in np.argsort(rho_nom, kind="stable") if rho_nom[i] < 1.0], int)
    i = _first_stable(tv, Ks[order]) if order.size else None
    if i is None:
        return None, math.nan
    K = Ks[order[i]]
    rho = np.max(np.abs(np.linalg.eigvals(_hat_closed(tv, K)[0])))
    return K.reshape(1, 2), float(1.0 - rho)


def _kept_weights(unodes, left_out, weights, membership):
    """The node weights of the nodes ``unodes`` kept once ``left_out`` are left out: the
    memberships' own (:func:`node_weights`) or the caller's ``weights`` (one per node of
    ``unodes`` and ``left_out`` together, sorted) less the left-out ones."""
    if weights is None:
        return node_weights(unodes, membership=membership)
    every = sorted(set(unodes) | set(left_out))
    return np.asarray([wi for x, wi in zip(every, weights) if x not in left_out])


def _infeasible(vs, binding: str, info: dict, chatter=math.nan, error=math.nan) -> SampledResult:
    """The :class:`SampledResult` of a request without an answer (``binding`` says why)."""
    nan = np.full(len(vs.node), np.nan)
    return SampledResult(
        np.full((1, 2), np.nan), None, "infeasible", binding, nan, [], [], chatter, error, vs, info
    )


class _Search(NamedTuple):
    """What the exact search works on: the vertices ``vs`` (the kept nodes' only), their
    balanced coordinates ``tv`` and the nominal nodes' weights ``w``."""

    vs: VertexSet
    tv: Transformed
    w: np.ndarray


def _leave_out(s: _Search, left: dict, weights, membership) -> _Search:
    """``s`` without the nodes ``left`` (all those left out so far, ``{node: radius}``)."""
    vs = subset(s.vs, ~np.isin(s.vs.node, list(left)))
    unodes = sorted(set(vs.node.tolist()))
    return _Search(vs, transform(vs), _kept_weights(unodes, left, weights, membership))


def _certified(kind, gains, s: _Search, K, chat, err, info) -> SampledResult:
    """The answer for ``K``: every vertex's spectral radius, and one Lyapunov matrix per vertex
    in the closed loop balanced again (the feedback adds entries the open-loop balancing did
    not see, so that ``P - A P A^T`` is well conditioned)."""
    from scipy.linalg import solve_discrete_lyapunov

    Acl = _hat_closed(s.tv, K)[0]
    rhos = np.max(np.abs(np.linalg.eigvals(Acl)), axis=-1)
    d = _scales(Acl, np.flatnonzero(s.vs.nominal))
    Acl = Acl / d[None, :, None] * d[None, None, :]
    Ps = [solve_discrete_lyapunov(A, np.eye(A.shape[0]), method="direct") for A in Acl]
    g = KINDS[kind].from_K(gains, K)
    info = {**info, "coordinates": {"T": s.tv.T, "s": s.tv.s * d}, "A_cl_hat": Acl}
    idx = list(range(len(s.vs.node)))
    return SampledResult(K.reshape(1, 2), g, "optimal", "", rhos, Ps, idx, chat, err, s.vs, info)


def synthesize_search(
    kind: str,
    gains,
    joint,
    box=None,
    *,
    dt: float = 1e-3,
    chatter_bound: float | None = None,
    nodes=None,
    weights=None,
    vertices: VertexSet | None = None,
    kp_range=None,
    kd_range=None,
    points: int = 25,
    refine: int = 3,
    exclude: bool = True,
    common: bool = False,
) -> SampledResult:
    """The default synthesis: ``K = (-kp, -kd)`` minimizing the predicted error (H2 of a unit
    torque disturbance, weighted over the nominal nodes) under the predicted chatter bound,
    with every vertex of the box stable -- by exact evaluation (discrete Lyapunov equations and
    eigenvalues) on a log grid of ``points^2`` gains, refined ``refine`` times around the best.

    A node whose frozen model no gain of the range stabilizes, or that no gain stabilizes
    together with the others (:mod:`fricjax.design.diagnosis`), is dropped from the request and
    listed in ``info["unstabilizable_nodes"]`` with the reason in ``info["left_out"]``
    (``exclude=True``), or makes it infeasible. No LMI conservatism: the certificate is the
    spectral radius of every vertex and one Lyapunov matrix per vertex
    (:func:`fricjax.design.sampled_json.sampled_json`). With ``common``, a candidate is
    accepted only if one Lyapunov matrix holds at every vertex (:func:`_first_common`: the best
    :data:`COMMON_CANDIDATES` by predicted error are tried), else "infeasible".

    ``dt`` [s], ``nodes`` ``(n,)`` [rad/s], ``chatter_bound`` [N m], ``kp_range`` [N m/rad],
    ``kd_range`` [N m s/rad] (default :func:`gain_ranges` of the joint)."""

    vs = (
        vertices
        if vertices is not None
        else build_vertices(kind, gains, joint, box, dt=dt, nodes=nodes)
    )
    bound = default_chatter_bound(joint) if chatter_bound is None else float(chatter_bound)
    kp_def, kd_def = gain_ranges(joint)
    kp_range = kp_def if kp_range is None else kp_range
    kd_range = kd_def if kd_range is None else kd_range
    mem = getattr(getattr(gains, "fuzzy", None), "membership", None)
    unodes = sorted(set(vs.node.tolist()))
    w = node_weights(unodes, membership=mem) if weights is None else np.asarray(weights, float)
    s = _Search(vs, transform(vs), w)
    info = {"n_vertices": int(len(vs.node)), "n_states": len(vs.names), "chatter_bound": bound}
    bad = unstabilizable_nodes(vs, s.tv, kp_range, kd_range, points)
    info["unstabilizable_alone"] = sorted(bad)  # no gain stabilizes them even alone
    if exclude:  # nodes each stabilizable, but not by one K together with the others
        bad = {**bad, **conflicting_nodes(vs, s.tv, kp_range, kd_range, points, skip=bad)}
    info["unstabilizable_nodes"] = bad
    info["left_out"] = {str(v): node_reason(vs, s.tv, v, kp_range, kd_range, points) for v in bad}
    if bad and not exclude:
        worst = max(bad, key=bad.get)
        return _infeasible(
            vs,
            f"stability of node v = {worst:g} rad/s: no K (kp, kd) in the search range makes "
            f"its frozen model stable (least spectral radius {bad[worst]:.5f})",
            info,
        )
    if bad:
        s = _leave_out(s, bad, weights, mem)
    lo = np.log10([kp_range[0], kd_range[0]])
    hi = np.log10([kp_range[1], kd_range[1]])
    K, retried, r = None, not exclude, 0
    while r <= refine:
        grid = [np.logspace(lo[d], hi[d], points) for d in range(2)]
        Kr, ch, er, binding = _search(s.tv, s.vs, s.w, bound, grid, common)
        if Kr is None and K is None and not retried and binding.endswith("box corners"):
            # no gain is stable at every corner: leave out the nodes whose corners conflict
            # with the others' (:func:`corner_conflicts`) and search again, once
            retried = True
            extra = corner_conflicts(s.vs, s.tv, kp_range, kd_range, points)
            if extra and len(extra) < len(set(s.vs.node.tolist())):
                info["left_out"].update({str(v): why for v, (_, why) in extra.items()})
                bad = {**bad, **{v: r0 for v, (r0, _) in extra.items()}}
                info["unstabilizable_nodes"] = bad
                s = _leave_out(s, bad, weights, mem)
                continue
        r += 1
        if Kr is None:
            if K is None:
                return _infeasible(s.vs, binding, info, ch, er)
            break
        K, chat, err = Kr, ch, er
        c = np.log10(-K.ravel())
        step = (hi - lo) / (points - 1)
        lo, hi = c - 2 * step, c + 2 * step
        info["refinements"] = r - 1
    return _certified(kind, gains, s, K, chat, err, info)


def certify_gains(
    kind: str, gains, joint, box=None, *, dt: float = 1e-3, exclude=(), nodes=None
) -> SampledResult:
    """The sampled certificate of given ``gains`` (a tuned controller's, say), in the form of a
    synthesis result (:func:`fricjax.design.sampled_json.sampled_json` writes it, and
    :func:`fricjax.plainjson.verify_sampled` re-checks it with numpy): every vertex (each node
    of the joint less ``exclude`` [rad/s] x each corner of ``box``) of the sampled loop under
    ``K = to_K(gains)``, its spectral radius and one Lyapunov matrix per vertex, with the
    predicted chatter [N m] and error of :func:`h2_figures`. ``status`` "optimal" when every
    vertex has spectral radius < 1, else "not_certified" (no matrices; ``binding`` names the
    worst vertex). ``nodes`` the operating nodes [rad/s] (default :func:`default_nodes`)."""
    left = {float(v) for v in exclude}
    nodes = default_nodes(joint, gains) if nodes is None else nodes
    nodes = [v for v in nodes if float(v) not in left]
    vs = build_vertices(kind, gains, joint, box, dt=dt, nodes=nodes)
    mem = getattr(getattr(gains, "fuzzy", None), "membership", None)
    s = _Search(vs, transform(vs), node_weights(sorted(set(vs.node.tolist())), membership=mem))
    K = np.asarray(KINDS[kind].to_K(gains), float).reshape(1, 2)
    info = {"n_vertices": int(len(vs.node)), "n_states": len(vs.names)}
    info["unstabilizable_nodes"] = {v: math.nan for v in sorted(left)}
    rho = spectral_radii(vs, K[None])[0]
    if not np.all(rho < 1.0):
        k = int(np.argmax(rho))
        why = f"vertex {k} (node {vs.node[k]:g}) has spectral radius {rho[k]:.6g} >= 1"
        return _infeasible(vs, why, info)._replace(status="not_certified", rho=rho)
    ch, er = h2_figures(s.tv, vs, K[None], s.w, np.flatnonzero(vs.nominal))
    return _certified(kind, gains, s, K, float(ch[0]), float(er[0]), info)
