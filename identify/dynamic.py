"""The fuzzy model (paper eq. 9) fitted through its own simulation, driven by logged velocity.

``z' = alpha(v) z + v``, ``F = sigma0 z + d0 v``, ``alpha(v) = sum_i mu_i(v) alpha_i <= 0``,
integrated exactly per sample by :func:`fricjax.friction.exp_step` (``a = -alpha(v) >= 0``) in a
jit-compiled ``lax.scan``. The node levels ``F_i`` (eq. 8: ``alpha_i = -sigma0 |v_i| / F_i``)
are the unknowns (positive, through ``F_i = F_i0 exp(u_i)``), and ``d0 = d00 exp(u_d)``:
levels in N m are well scaled, unlike the rates ``alpha_i`` (1e3..1e6 /s).

The fit minimizes the mean squared difference to the measured friction ``tau - J qdd - bias``
by Levenberg-Marquardt on the forward-mode (``jax.jacfwd``) Jacobian of the residual, or by
optax L-BFGS (``method="lbfgs"``).
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from fricjax.friction import exp_step
from fricjax.fuzzy import FuzzyParams, Triangular, memberships


def auto_nodes(v_lo: float, v_hi: float, per_decade: int = 4, symmetric: bool = True):
    """Node velocities ``(n,)``: 0 and ``+-`` log-spaced speeds from ``v_lo`` to ``v_hi``
    (``per_decade`` nodes per decade, at least 2 per side)."""
    m = max(2, int(np.ceil(per_decade * np.log10(v_hi / v_lo))) + 1)
    pos = np.geomspace(v_lo, v_hi, m)
    return np.concatenate([-pos[::-1], [0.0], pos])


def simulate_fuzzy(p: FuzzyParams, v, dt, z0=0.0):
    """Friction of eq. 9 driven by the velocity samples ``v`` ``(n,)`` [rad/s], ``dt`` [s]
    (scalar or ``(n-1,)`` for irregular steps); the velocity is held at the mean of two samples.
    Returns ``F`` ``(n,)`` [N m] at the sample times."""
    v = jnp.asarray(v)
    vm = 0.5 * (v[1:] + v[:-1])
    dts = jnp.broadcast_to(jnp.asarray(dt, dtype=v.dtype), vm.shape)
    a = -(memberships(p.nodes, vm, p.membership) @ jnp.asarray(p.alpha))

    def body(z, x):
        vk, ak, hk = x
        z1, _ = exp_step(z, vk, ak, hk)
        return z1, z1

    _, zs = jax.lax.scan(body, jnp.asarray(z0, dtype=v.dtype), (vm, a, dts))
    z = jnp.concatenate([jnp.asarray(z0, dtype=v.dtype)[None], zs])
    return p.sigma0 * z + p.d0 * v


class _Masked:
    """``u -> residual(u * free)`` (hashable by identity, for jit's static argument)."""

    def __init__(self, residual, free):
        self.residual, self.free = residual, free

    def __call__(self, u):
        return self.residual(u * self.free)


class DynamicFit(NamedTuple):
    """Fitted fuzzy model and its fit on the driving data."""

    fuzzy: FuzzyParams
    levels: np.ndarray  # (n,) node levels F_i [N m] (nan at the zero node)
    loss: float  # mean squared residual [N m^2]
    loss_start: float  # at the eq. 8 start
    iterations: int
    method: str
    d0_halfwidth: float = float("nan")  # 95% confidence half-width of d0 [N m s/rad]


def _make_residual(
    nodes,
    levels0,
    d00,
    sigma0,
    v,
    dt,
    target,
    weight,
    membership,
    fit_d0,
    steady=None,
    anchor=None,
):
    nodes = jnp.asarray(nodes)
    nz = jnp.asarray(np.abs(np.asarray(nodes)) > 0)
    lv0 = jnp.asarray(np.where(np.asarray(nz), levels0, 1.0))
    v = jnp.asarray(v)
    target = jnp.asarray(target)
    wtot = float(np.sum(weight)) + (float(np.sum(steady[2])) if steady is not None else 0.0)
    sw = jnp.sqrt(jnp.asarray(weight) / wtot)
    # start of the friction state: the measured friction at the first sample, within the levels
    zmax = float(np.max(levels0[np.asarray(nz)])) / sigma0
    z0 = jnp.clip((target[0] - d00 * v[0]) / sigma0, -zmax, zmax)

    anc = None if anchor is None else jnp.asarray(np.where(np.asarray(nz), anchor, 1.0))

    def params(u):
        d0 = d00 * jnp.exp(u[-1])  # u[-1] is masked to 0 when d0 is held
        if anc is None:
            lev = lv0 * jnp.exp(u[: nodes.shape[0]])
        else:
            # hard steady-state constraint: sign(v_i) F_i + d0 v_i = +-anchor_i at every node,
            # whatever d0 is (kept positive: eq. 8 needs F_i > 0)
            lev = jnp.maximum(anc - d0 * jnp.abs(nodes), 1e-3 * anc)
        alpha = jnp.where(nz, -sigma0 * jnp.abs(nodes) / lev, 0.0)
        return FuzzyParams(nodes, alpha, sigma0, d0, membership), lev

    def residual(u):
        p, _ = params(u)
        r = sw * (simulate_fuzzy(p, v, dt, z0) - target)
        if steady is None:
            return r
        from fricjax.fuzzy import fuzzy_steady_state

        vk, fk, wk = (jnp.asarray(x) for x in steady)
        rs = jnp.sqrt(wk / wtot) * (fuzzy_steady_state(p, vk) - fk)
        return jnp.concatenate([r, rs])

    return residual, params


def fit_fuzzy(
    nodes,
    levels0,
    d0,
    sigma0,
    v,
    dt,
    target,
    *,
    weight=None,
    membership=None,
    fit_d0: bool = True,
    steady=None,
    method: str = "lm",
    maxiter: int = 50,
    anchor=None,
    n_eff: float | None = None,
    progress=None,
) -> DynamicFit:
    """Refine the node levels (hence ``alpha_i``) and ``d0`` of eq. 9 against ``target``.

    ``nodes`` ``(n,)`` rad/s, ``levels0`` ``(n,)`` N m the start (eq. 8), ``d0`` the start
    viscous term, ``sigma0`` fixed; ``v`` ``(m,)`` the driving velocity, ``dt`` the step,
    ``target`` ``(m,)`` the measured friction, ``weight`` ``(m,)`` (default ones). ``steady``:
    optional Stribeck data ``(v_k, F_k, w_k)``: segment means whose residual against the model's
    steady state enters with weight ``w_k`` (a segment of ``n`` samples counts ``n`` times),
    anchoring the steady state where the transients do not fit eq. 9 (e.g. LuGre's
    ``sigma1``). ``anchor`` ``(n,)`` [N m]: hard steady-state constraint, the magnitude of the
    target steady-state friction at each node (e.g. the static map); the levels are then
    ``F_i = anchor_i - d0 |v_i|`` so that the steady state of eq. 9 passes through it at every
    node exactly, and only ``d0`` is fitted to the transients. ``method``:
    ``"lm"`` (Levenberg-Marquardt, forward-mode Jacobian) or ``"lbfgs"`` (optax).
    ``n_eff``: the number of independent residual samples (default
    :func:`effective_samples` of the residual at the optimum), for the Gauss-Newton
    confidence half-width of ``d0`` returned in ``d0_halfwidth`` (``1.96 sqrt(cov)``,
    ``cov = loss / (n_eff - p) * H^-1``).
    """
    if method not in ("lm", "lbfgs"):
        from fricjax.errors import ParameterError, message

        raise ParameterError(message("method", "'lm' or 'lbfgs'", method, "pass one of them"))
    membership = Triangular() if membership is None else membership
    nodes = np.asarray(nodes, float)
    levels0 = np.asarray(levels0, float)
    weight = np.ones(len(v)) if weight is None else np.asarray(weight, float)
    d00 = max(float(d0), 1e-12)
    residual, params = _make_residual(
        nodes,
        levels0,
        d00,
        float(sigma0),
        v,
        dt,
        target,
        weight,
        membership,
        fit_d0,
        steady,
        anchor,
    )
    n_u = len(nodes) + 1
    u0 = jnp.zeros(n_u)
    mask = np.abs(nodes) > 0
    free = jnp.asarray(np.append(mask & (anchor is None), fit_d0).astype(float))
    loss_fn = jax.jit(lambda u: jnp.sum(residual(u * free) ** 2))
    loss_start = float(loss_fn(u0))
    if not np.any(np.asarray(free) > 0):  # everything held (hard constraint, d0 held)
        u, it = u0, 0
    elif method == "lm":
        u, it = _levenberg_marquardt(_Masked(residual, free), u0, maxiter, progress)
    elif method == "lbfgs":
        from .static import minimize_lbfgs

        u, _, it = minimize_lbfgs(loss_fn, u0, maxiter=maxiter * 10, progress=progress)
    else:
        from fricjax.errors import ParameterError, message

        raise ParameterError(message("method", "'lm' or 'lbfgs'", method, "pass one of them"))
    u = u * free
    hw = float("nan")
    # Gauss-Newton covariance of u (loss = mean squared residual): loss/(n_eff - p) H^-1,
    # with d0 free even where it was held (its confidence at the held value)
    free_c = jnp.asarray(np.append(mask & (anchor is None), True).astype(float))
    c, H, _ = _lm_lin(_Masked(residual, free_c), u)
    fr = np.flatnonzero(np.asarray(free_c) > 0)
    Hf = np.asarray(H)[np.ix_(fr, fr)]
    if n_eff is None:
        n_eff = effective_samples(np.asarray(residual(u))[: len(v)])
    ne = float(n_eff)
    # pseudo-inverse: levels of nodes the log never reaches have no information (zero
    # columns); they do not widen d0's interval
    cov = float(c) / max(ne - len(fr), 1.0) * np.linalg.pinv(Hf, rcond=1e-12, hermitian=True)
    var_u = float(cov[-1, -1])  # d0 is the last free parameter
    hw = 1.96 * d00 * float(np.exp(u[-1])) * np.sqrt(var_u) if var_u > 0 else float("inf")
    p, lev = params(u)
    lev = np.where(mask, np.asarray(lev), np.nan)
    p = FuzzyParams(
        jnp.asarray(nodes), jnp.asarray(p.alpha), float(sigma0), float(p.d0), membership
    )
    return DynamicFit(p, lev, float(loss_fn(u)), loss_start, it, method, hw)


@partial(jax.jit, static_argnums=0)
def _lm_lin(residual, u):
    r = residual(u)
    Jm = jax.jacfwd(residual)(u)
    return r @ r, Jm.T @ Jm, Jm.T @ r


@partial(jax.jit, static_argnums=0)
def _lm_cost(residual, u):
    r = residual(u)
    return r @ r


@jax.jit
def _lm_solve(H, g, lam):
    d = jnp.diag(H)
    return jnp.linalg.solve(H + lam * jnp.diag(jnp.maximum(d, 1e-12 * jnp.max(d))), -g)


def _levenberg_marquardt(residual, u0, maxiter, progress, tol=1e-8):
    """Minimize ``sum(residual(u)**2)``: damped Gauss-Newton on the ``jacfwd`` Jacobian (all
    tangents in one forward pass, no stored residuals). Stops at convergence: when an accepted
    step lowered the cost by less than ``tol`` (relative, as scipy's ftol), when the
    Gauss-Newton model predicts less than that for the next step (no evaluation spent on it),
    or when the step is below ``tol`` relative to ``u`` (scipy's xtol). ``residual`` is a
    static jit argument: calling again with the same function object reuses the compiled
    code."""
    u = u0
    c, H, g = _lm_lin(residual, u)
    lam, nu = 1e-3, 2.0
    it = 0
    for it in range(1, maxiter + 1):  # noqa: B007 (the count is returned)
        step = _lm_solve(H, g, lam)
        # predicted decrease of the linearized model for this step
        pred = -float(2 * g @ step + step @ H @ step)
        small = float(jnp.linalg.norm(step)) <= tol * (tol + float(jnp.linalg.norm(u)))
        if 0 <= pred <= tol * float(c) or small:
            break
        cn = _lm_cost(residual, u + step)
        if progress is not None:
            progress.update(1)
        if np.isfinite(float(cn)) and cn < c:
            dec = float(c - cn)
            u = u + step
            c_old = c
            c, H, g = _lm_lin(residual, u)
            # Nielsen's damping update from the gain ratio (actual / predicted decrease): no
            # accept-reject oscillation of lam in a curved valley
            rho = dec / pred if pred > 0 else 1.0
            lam = max(lam * max(1 / 3, 1 - (2 * rho - 1) ** 3), 1e-9)
            nu = 2.0
            if dec <= tol * float(c_old):
                break
        else:
            lam *= nu
            nu *= 2
            if lam > 1e8:
                break
    return u, it


def fit_sigma0(nodes, levels, d0, v, dt, target, windows, *, grid=None, return_residual=False):
    """Presliding stiffness ``sigma0`` [N m/rad] from Dahl data.

    Eq. 9 with the node levels held (``alpha_i = -sigma0 |v_i| / F_i``) is simulated over each
    reversal window ``(start, stop)`` of ``v``/``target`` and ``sigma0`` chosen to minimize the
    squared error: a log-spaced grid (default 1e1..1e8) refined by golden section in
    ``log sigma0``. Returns ``(sigma0, rmse, curve)``; ``curve`` the (grid, rmse) pairs, so a
    flat curve (sigma0 not identifiable at the log's resolution) can be seen. With
    ``return_residual`` also the list of per-window residuals at the optimum (for
    :func:`effective_samples`).
    """
    nodes = jnp.asarray(nodes, float)
    lev = np.where(np.abs(np.asarray(nodes)) > 0, levels, 1.0)
    if grid is None:
        grid = np.geomspace(1e1, 1e8, 36)
    L = max(b - a for a, b in windows)
    k = len(windows)
    V = np.zeros((k, L))
    T = np.zeros((k, L))
    M = np.zeros((k, L))
    for i, (a, b) in enumerate(windows):
        V[i, : b - a] = v[a:b]
        T[i, : b - a] = target[a:b]
        M[i, : b - a] = 1.0
    V, T, M = jnp.asarray(V), jnp.asarray(T), jnp.asarray(M)
    lev_j = jnp.asarray(lev)

    def sim(s0):
        alpha = jnp.where(jnp.abs(nodes) > 0, -s0 * jnp.abs(nodes) / lev_j, 0.0)
        p = FuzzyParams(nodes, alpha, s0, d0, Triangular())
        zmax = jnp.max(lev_j) / s0

        def one(vv, tt):
            z0 = jnp.clip((tt[0] - d0 * vv[0]) / s0, -zmax, zmax)
            return simulate_fuzzy(p, vv, dt, z0)

        return jax.vmap(one)(V, T)

    @jax.jit
    def err_j(s0):
        f = sim(s0)
        return jnp.sqrt(jnp.sum(M * (f - T) ** 2) / jnp.sum(M))

    def err(s0):
        return float(err_j(jnp.asarray(s0, float)))

    curve = [(float(s), err(float(s))) for s in grid]
    i = int(np.argmin([c[1] for c in curve]))
    lo = np.log(grid[max(i - 1, 0)])
    hi = np.log(grid[min(i + 1, len(grid) - 1)])
    g = (np.sqrt(5) - 1) / 2
    a, b = lo, hi
    for _ in range(20):
        c1, c2 = b - g * (b - a), a + g * (b - a)
        if err(np.exp(c1)) < err(np.exp(c2)):
            b = c2
        else:
            a = c1
    s = float(np.exp(0.5 * (a + b)))
    # a fine profile around the optimum (1% steps over +-0.3 decade, 10% over +-1.5), so the
    # confidence interval of profile_halfwidth is resolved
    fine = s * 10.0 ** np.concatenate([np.linspace(-0.3, 0.3, 61), np.linspace(-1.5, 1.5, 31)])
    curve = sorted(curve + [(float(x), err(float(x))) for x in fine] + [(s, err(s))])
    if not return_residual:
        return s, err(s), curve
    R = np.asarray(jax.jit(sim)(jnp.asarray(s, float)) - T)
    res = [R[i, : bb - aa] for i, (aa, bb) in enumerate(windows)]
    return s, err(s), curve, res


def effective_samples(residuals) -> float:
    """Effective number of independent samples of a correlated residual: ``N / tau`` with
    ``tau = 1 + 2 sum_k rho_k`` the integrated autocorrelation time (``rho`` pooled over the
    pieces, summed up to the first negative lag, Geyer's initial positive sequence).
    ``residuals``: one ``(n,)`` array or a list of them (e.g. one per window)."""
    if isinstance(residuals, np.ndarray) and residuals.ndim == 1:
        residuals = [residuals]
    parts = [np.asarray(r, float) - np.mean(r) for r in residuals if len(r) > 1]
    if not parts:
        return 1.0
    N = sum(len(r) for r in parts)
    L = min(max(len(r) for r in parts) - 1, 2000)
    acov = np.zeros(L + 1)
    for r in parts:
        n = len(r)
        f = np.fft.rfft(r, 2 * n)
        ac = np.fft.irfft(f * np.conj(f))[: min(n, L + 1)]
        acov[: len(ac)] += ac
    if acov[0] <= 0:
        return float(N)
    rho = acov / acov[0]
    neg = np.flatnonzero(rho[1:] < 0)
    k = int(neg[0]) if len(neg) else L
    tau = 1.0 + 2.0 * float(np.sum(rho[1 : k + 1]))
    return float(np.clip(N / max(tau, 1.0), 1.0, N))


def profile_halfwidth(curve, n_eff: float, *, chi2: float = 3.84):
    """95% profile-likelihood half-width of ``sigma0`` from the error curve of
    :func:`fit_sigma0` (``(sigma0, rmse)`` pairs): the set where the sum of squares
    ``n rmse^2`` stays within ``SSE_min (1 + chi2 / n_eff)`` (``n_eff`` independent samples),
    interpolated in ``log sigma0``. Returns ``(lo, hi, bounded)`` [N m/rad]; ``bounded`` is False
    when the set reaches the end of the curve (a flat curve: not identifiable)."""
    s = np.asarray([c[0] for c in curve], float)
    e = np.asarray([c[1] for c in curve], float) ** 2
    o = np.argsort(s)
    s, e = np.log(s[o]), e[o]
    i = int(np.argmin(e))
    lim = e[i] * (1.0 + chi2 / max(float(n_eff), 1.0))
    inside = e <= lim
    a = i
    while a > 0 and inside[a - 1]:
        a -= 1
    b = i
    while b < len(s) - 1 and inside[b + 1]:
        b += 1
    bounded = a > 0 and b < len(s) - 1

    def cross(j, k):  # between grid j (inside) and k (outside)
        t = (lim - e[j]) / (e[k] - e[j]) if e[k] != e[j] else 0.0
        return float(np.exp(s[j] + t * (s[k] - s[j])))

    lo = cross(a, a - 1) if a > 0 else float(np.exp(s[0]))
    hi = cross(b, b + 1) if b < len(s) - 1 else float(np.exp(s[-1]))
    return lo, hi, bounded


def refine_nodes(nodes, target, steady, *, tol: float = 0.005, max_nodes: int = 64):
    """Insert nodes (log-midpoints) until the steady state of eq. 9 with the levels on
    ``target`` interpolates it within ``tol`` (relative) between every pair of nodes.

    ``nodes`` ``(n,)`` sorted with 0; ``target(v)`` the magnitude of the steady-state friction
    to reproduce (numpy, e.g. the static map); ``steady(nodes, v)`` the model's steady-state
    magnitude at ``v`` with levels on ``target`` at ``nodes``. Checked on 16 log-spaced points
    per interval; returns the refined nodes.
    """
    nodes = np.asarray(nodes, float)
    while len(nodes) < max_nodes:
        pos = nodes[nodes > 0]
        neg = -nodes[nodes < 0][::-1]
        added = []
        for side, sg in ((pos, 1.0), (neg, -1.0)):
            for a, b in zip(side[:-1], side[1:]):
                vv = sg * np.geomspace(a, b, 18)[1:-1]
                err = np.max(np.abs(steady(nodes, vv) / target(vv) - 1))
                if err > tol:
                    added.append(sg * np.sqrt(a * b))
        if not added:
            break
        nodes = np.sort(np.concatenate([nodes, added]))[: max_nodes + len(added)]
    return nodes
