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

from functools import cache, partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from fricjax.errors import ParameterError, message
from fricjax.friction import exp_step
from fricjax.fuzzy import FuzzyParams, Triangular, fuzzy_steady_state, memberships

from ._programs import traced_once
from .padding import bucket, pad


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


class DynamicFit(NamedTuple):
    """Fitted fuzzy model and its fit on the driving data."""

    fuzzy: FuzzyParams
    levels: np.ndarray  # (n,) node levels F_i [N m] (nan at the zero node)
    loss: float  # mean squared residual [N m^2]
    loss_start: float  # at the eq. 8 start
    iterations: int
    method: str
    d0_halfwidth: float = float("nan")  # 95% confidence half-width of d0 [N m s/rad]


class FuzzyProblem(NamedTuple):
    """The data of the dynamic fit (a pytree of arrays: one compiled residual serves every
    problem of the same padded shapes). The unknowns ``u`` are the entries ``idx`` of the full
    vector ``[log(F_i / F_i0) for each node, log(d0 / d00)]``; the others are held at 0."""

    nodes: jax.Array  # (n,) node velocities
    nz: jax.Array  # (n,) bool: nonzero node
    lv0: jax.Array  # (n,) start levels F_i0 (1 at the zero node)
    anc: jax.Array  # (n,) hard steady-state anchor (1 where none / at the zero node)
    v: jax.Array  # (M,) driving velocity, zero-padded
    dts: jax.Array  # (M - 1,) steps [s]
    target: jax.Array  # (M,) measured friction, zero-padded
    sw: jax.Array  # (M,) sqrt(weight / total weight), 0 on the padding
    z0: jax.Array  # () start of the friction state
    sigma0: jax.Array  # ()
    d00: jax.Array  # () start viscous term
    vk: jax.Array  # (K,) Stribeck data velocity (K may be 0)
    fk: jax.Array  # (K,) Stribeck data friction
    swk: jax.Array  # (K,) sqrt(weight / total weight)
    idx: jax.Array  # (p,) int: the free entries of the full parameter vector


def fuzzy_problem(
    nodes, levels0, d00, sigma0, v, dt, target, weight, membership, steady=None, anchor=None
):
    """The :class:`FuzzyProblem` of :func:`fit_fuzzy` and its static configuration
    ``(membership, hard)`` (``hard``: the levels follow ``anchor``); ``idx`` is left empty
    (set it with ``_replace``). Samples are zero-padded to :func:`bucket` lengths."""
    nodes = np.asarray(nodes, float)
    nz = np.abs(nodes) > 0
    levels0 = np.asarray(levels0, float)
    v = np.asarray(v, float)
    target = np.asarray(target, float)
    weight = np.asarray(weight, float)
    m = len(v)
    M = bucket(m)
    wtot = float(np.sum(weight)) + (float(np.sum(steady[2])) if steady is not None else 0.0)
    # start of the friction state: the measured friction at the first sample, within the levels
    zmax = float(np.max(levels0[nz])) / sigma0
    z0 = float(np.clip((target[0] - d00 * v[0]) / sigma0, -zmax, zmax))
    dts = np.broadcast_to(np.asarray(dt, float), (m - 1,))
    if steady is None:
        vk = fk = swk = np.zeros(0)
    else:
        vk, fk, wk = (np.asarray(x, float) for x in steady)
        K = max(8, 2 ** int(np.ceil(np.log2(max(len(vk), 1)))))
        # zero-padded (v = 0, F = 0, no weight): the model's steady state is 0 there
        vk, fk, swk = pad(vk, K), pad(fk, K), pad(np.sqrt(wk / wtot), K)
    anc = np.ones_like(nodes) if anchor is None else np.where(nz, anchor, 1.0)
    # numpy leaves: jit takes them as they are (jnp.asarray would compile a program per shape)
    pr = FuzzyProblem(
        *(
            np.asarray(x)
            for x in (
                nodes,
                nz,
                np.where(nz, levels0, 1.0),
                anc,
                pad(v, M),
                pad(dts, M - 1, float(dts[-1]) if len(dts) else 1.0),
                pad(target, M),
                pad(np.sqrt(weight / wtot), M),
                z0,
                float(sigma0),
                float(d00),
                vk,
                fk,
                swk,
                np.zeros(0, int),
            )
        )
    )
    return pr, (membership, anchor is not None)


def _fuzzy_params(pr: FuzzyProblem, u, cfg, xp=jnp):
    """``(FuzzyParams, levels (n,))`` at the free parameters ``u`` ``(p,)`` (``xp``:
    jax.numpy inside the compiled residual, numpy for the result)."""
    membership, hard = cfg
    n = pr.nodes.shape[0]
    if xp is np:
        full = np.zeros(n + 1)
        full[np.asarray(pr.idx)] = u
    else:
        full = jnp.zeros(n + 1, u.dtype).at[pr.idx].set(u)
    d0 = pr.d00 * xp.exp(full[-1])
    an = xp.abs(pr.nodes)
    if hard:
        # hard steady-state constraint: sign(v_i) F_i + d0 v_i = +-anchor_i at every node,
        # whatever d0 is (kept positive: eq. 8 needs F_i > 0)
        lev = xp.maximum(pr.anc - d0 * an, 1e-3 * pr.anc)
    else:
        lev = pr.lv0 * xp.exp(full[:n])
    alpha = xp.where(pr.nz, -pr.sigma0 * an / lev, 0.0)
    return FuzzyParams(pr.nodes, alpha, pr.sigma0, d0, membership), lev


def _residual(u, pr: FuzzyProblem, cfg):
    """Weighted residual of the dynamic fit: eq. 9 simulated over the log against the measured
    friction, then the Stribeck data against the model's steady state; ``(M + K,)``."""

    p, _ = _fuzzy_params(pr, u, cfg)
    r = pr.sw * (simulate_fuzzy(p, pr.v, pr.dts, pr.z0) - pr.target)
    rs = pr.swk * (fuzzy_steady_state(p, pr.vk) - pr.fk)
    return jnp.concatenate([r, rs])


@traced_once(static_argnames="cfg")
def _lm_lin(u, pr, cfg):
    """Residual, cost, Gauss-Newton matrix and gradient at ``u`` (forward-mode Jacobian: one
    tangent per free parameter)."""

    def push(t):  # one tangent; the primal comes with it (the residual traced once)
        return jax.jvp(lambda x: _residual(x, pr, cfg), (u,), (t,))

    r, Jm = jax.vmap(push, out_axes=(None, 1))(jnp.eye(u.shape[0], dtype=u.dtype))
    return r, r @ r, Jm.T @ Jm, Jm.T @ r


@partial(jax.jit, static_argnames="cfg")
def _lm_cost(u, pr, cfg):
    r = _residual(u, pr, cfg)
    return r @ r


def _lm_solve(H, g, lam):
    """The damped Gauss-Newton step (numpy: a few parameters, no compile)."""
    d = np.diag(H)
    return np.linalg.solve(H + lam * np.diag(np.maximum(d, 1e-12 * np.max(d))), -g)


@cache
def _fuzzy_loss(cfg):
    """``(u, pr) -> sum of squared residuals`` for ``cfg`` (one function per configuration,
    so the jitted optimizer is compiled once for it)."""

    def loss(u, pr):
        r = _residual(u, pr, cfg)
        return r @ r

    return loss


@traced_once(static_argnames="membership")
def _simulate_jit(nodes, alpha, sigma0, d0, v, dt, z0, membership):
    return simulate_fuzzy(FuzzyParams(nodes, alpha, sigma0, d0, membership), v, dt, z0)


def simulate_fuzzy_np(p: FuzzyParams, v, dt, z0=0.0) -> np.ndarray:
    """:func:`simulate_fuzzy` as one compiled call (zero-padded to a :func:`bucket` length, so
    one program serves logs of similar lengths), numpy in and out: ``F`` ``(n,)`` [N m]."""
    v = np.asarray(v, float)
    m = len(v)
    M = bucket(m)
    dts = np.broadcast_to(np.asarray(dt, float), (m - 1,))
    f = _simulate_jit(
        np.asarray(p.nodes, float),
        np.asarray(p.alpha, float),
        np.asarray(p.sigma0, float),
        np.asarray(p.d0, float),
        pad(v, M),
        pad(dts, M - 1, float(dts[-1]) if len(dts) else 1.0),
        np.asarray(z0, float),
        p.membership,
    )
    return np.asarray(f)[:m]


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

    Only the free parameters are unknowns of the compiled residual (the Jacobian has one
    column per free parameter: with the hard constraint and ``d0`` held, none is fitted and
    the covariance of ``d0`` takes one tangent).
    """
    if method not in ("lm", "lbfgs"):
        raise ParameterError(message("method", "'lm' or 'lbfgs'", method, "pass one of them"))
    membership = Triangular() if membership is None else membership
    nodes = np.asarray(nodes, float)
    levels0 = np.asarray(levels0, float)
    m = len(v)
    weight = np.ones(m) if weight is None else np.asarray(weight, float)
    d00 = max(float(d0), 1e-12)
    pr, cfg = fuzzy_problem(
        nodes, levels0, d00, float(sigma0), v, dt, target, weight, membership, steady, anchor
    )
    n = len(nodes)
    mask = np.abs(nodes) > 0
    levels_free = mask & (anchor is None)
    idx_fit = np.flatnonzero(np.append(levels_free, fit_d0))
    # Gauss-Newton covariance with d0 free even where it was held (its confidence there)
    idx_cov = np.flatnonzero(np.append(levels_free, True))
    u_fit = np.zeros(len(idx_fit))
    loss_start = None
    it = 0
    if len(idx_fit):
        pr_fit = pr._replace(idx=idx_fit)
        if method == "lm":
            u_fit, it, loss_start = _levenberg_marquardt(pr_fit, cfg, u_fit, maxiter, progress)
        else:
            from .static import minimize_lbfgs

            loss_start = float(_lm_cost(u_fit, pr_fit, cfg))
            u_j, _, it = minimize_lbfgs(
                _fuzzy_loss(cfg), u_fit, data=pr_fit, maxiter=maxiter * 10, progress=progress
            )
            u_fit = np.asarray(u_j)
    full = np.zeros(n + 1)
    full[idx_fit] = np.asarray(u_fit)
    u_cov = full[idx_cov]
    pr_cov = pr._replace(idx=idx_cov)
    r, c, H, _ = _lm_lin(u_cov, pr_cov, cfg)
    loss = float(c)
    if loss_start is None:
        loss_start = loss
    if n_eff is None:
        n_eff = effective_samples(np.asarray(r)[:m])
    ne = float(n_eff)
    # pseudo-inverse: levels of nodes the log never reaches have no information (zero
    # columns); they do not widen d0's interval
    cov = (
        loss
        / max(ne - len(idx_cov), 1.0)
        * np.linalg.pinv(np.asarray(H), rcond=1e-12, hermitian=True)
    )
    var_u = float(cov[-1, -1])  # d0 is the last free parameter
    hw = 1.96 * d00 * float(np.exp(full[-1])) * np.sqrt(var_u) if var_u > 0 else float("inf")
    p, lev = _fuzzy_params(pr_cov, u_cov, cfg, xp=np)
    lev = np.where(mask, lev, np.nan)
    p = FuzzyParams(nodes, np.asarray(p.alpha), float(sigma0), float(p.d0), membership)
    return DynamicFit(p, lev, loss, float(loss_start), it, method, hw)


def _levenberg_marquardt(pr, cfg, u0, maxiter, progress, tol=1e-8):
    """Minimize ``sum(_residual(u, pr, cfg)**2)`` over the free parameters ``u`` ``(p,)``:
    damped Gauss-Newton on the ``jacfwd`` Jacobian (all tangents in one forward pass, no
    stored residuals). Stops at convergence: when an accepted step lowered the cost by less
    than ``tol`` (relative, as scipy's ftol), when the Gauss-Newton model predicts less than
    that for the next step (no evaluation spent on it), or when the step is below ``tol``
    relative to ``u`` (scipy's xtol). The residual is compiled once per ``cfg`` and padded
    shape. Returns ``(u, iterations, cost at u0)``."""
    u = np.asarray(u0, float)
    _, c, H, g = (np.asarray(x) for x in _lm_lin(u, pr, cfg))
    c_start = float(c)
    lam, nu = 1e-3, 2.0
    it = 0
    for it in range(1, maxiter + 1):  # noqa: B007 (the count is returned)
        step = _lm_solve(H, g, lam)
        # predicted decrease of the linearized model for this step
        pred = -float(2 * g @ step + step @ H @ step)
        small = float(np.linalg.norm(step)) <= tol * (tol + float(np.linalg.norm(u)))
        if 0 <= pred <= tol * float(c) or small:
            break
        cn = float(_lm_cost(u + step, pr, cfg))
        if progress is not None:
            progress.update(1)
        if np.isfinite(cn) and cn < c:
            dec = float(c - cn)
            u = u + step
            c_old = c
            _, c, H, g = (np.asarray(x) for x in _lm_lin(u, pr, cfg))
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
    return np.asarray(u), it, c_start


def _sigma0_sim(s0, nodes, lev, d0, dt, V, T):
    """Eq. 9 with the node levels ``lev`` held, stiffness ``s0`` (scalar), over every window
    (rows of ``V``, ``T``, ``(k, L)``): the simulated friction ``(k, L)``."""
    alpha = jnp.where(jnp.abs(nodes) > 0, -s0 * jnp.abs(nodes) / lev, 0.0)
    p = FuzzyParams(nodes, alpha, s0, d0, Triangular())
    zmax = jnp.max(lev) / s0

    def one(vv, tt):
        z0 = jnp.clip((tt[0] - d0 * vv[0]) / s0, -zmax, zmax)
        return simulate_fuzzy(p, vv, dt, z0)

    return jax.vmap(one)(V, T)


@traced_once(static_argnames="n_golden")
def _sigma0_search(grid, nodes, lev, d0, dt, V, T, M, n_golden=20):
    """The whole search of :func:`fit_sigma0` in one compiled program: RMS error on the grid,
    golden section in ``log sigma0`` between the neighbours of the grid's best, the fine
    profile around the optimum ``s``, and the simulated friction at ``s``."""

    def err(s0s):  # (b,) -> (b,)
        f = jax.vmap(lambda s: _sigma0_sim(s, nodes, lev, d0, dt, V, T))(s0s)
        return jnp.sqrt(jnp.sum(M * (f - T) ** 2, axis=(1, 2)) / jnp.sum(M))

    e_grid = err(grid)
    i = jnp.argmin(e_grid)
    n = grid.shape[0]
    lo = jnp.log(grid[jnp.maximum(i - 1, 0)])
    hi = jnp.log(grid[jnp.minimum(i + 1, n - 1)])
    g = (np.sqrt(5) - 1) / 2

    def body(_, ab):
        a, b = ab
        c1, c2 = b - g * (b - a), a + g * (b - a)
        e = err(jnp.exp(jnp.stack([c1, c2])))
        return jnp.where(e[0] < e[1], a, c1), jnp.where(e[0] < e[1], c2, b)

    a, b = jax.lax.fori_loop(0, n_golden, body, (lo, hi))
    s = jnp.exp(0.5 * (a + b))
    # a fine profile around the optimum (1% steps over +-0.3 decade, 10% over +-1.5), so the
    # confidence interval of profile_halfwidth is resolved; the last entry is s itself
    steps = np.concatenate([np.linspace(-0.3, 0.3, 61), np.linspace(-1.5, 1.5, 31)])
    fine = jnp.concatenate([s * 10.0**steps, s[None]])
    return e_grid, fine, err(fine), _sigma0_sim(s, nodes, lev, d0, dt, V, T)


def fit_sigma0(nodes, levels, d0, v, dt, target, windows, *, grid=None, return_residual=False):
    """Presliding stiffness ``sigma0`` [N m/rad] from Dahl data.

    Eq. 9 with the node levels held (``alpha_i = -sigma0 |v_i| / F_i``) is simulated over each
    reversal window ``(start, stop)`` of ``v``/``target`` and ``sigma0`` chosen to minimize the
    squared error: a log-spaced grid (default 1e1..1e8) refined by golden section in
    ``log sigma0``. Returns ``(sigma0, rmse, curve)``; ``curve`` the (grid, rmse) pairs, so a
    flat curve (sigma0 not identifiable at the log's resolution) can be seen. With
    ``return_residual`` also the list of per-window residuals at the optimum (for
    :func:`effective_samples`). One compiled program (the windows zero-padded to
    :func:`bucket` sizes, padding masked out) does the whole search.
    """
    nodes = np.asarray(nodes, float)
    lev = np.where(np.abs(nodes) > 0, levels, 1.0)
    if grid is None:
        grid = np.geomspace(1e1, 1e8, 36)
    grid = np.asarray(grid, float)
    L = bucket(max(b - a for a, b in windows))
    k = len(windows)
    K = max(2 ** int(np.ceil(np.log2(k))), 1)
    V = np.zeros((K, L))
    T = np.zeros((K, L))
    M = np.zeros((K, L))
    for i, (a, b) in enumerate(windows):
        V[i, : b - a] = v[a:b]
        T[i, : b - a] = target[a:b]
        M[i, : b - a] = 1.0
    e_grid, fine, e_fine, F = _sigma0_search(
        *(np.asarray(x, float) for x in (grid, nodes, lev, d0, dt, V, T, M))
    )
    e_grid, fine, e_fine = (np.asarray(x) for x in (e_grid, fine, e_fine))
    s, e_s = float(fine[-1]), float(e_fine[-1])
    curve = [(float(x), float(e)) for x, e in zip(grid, e_grid)]
    curve = sorted(curve + [(float(x), float(e)) for x, e in zip(fine, e_fine)])
    if not return_residual:
        return s, e_s, curve
    R = np.asarray(F) - T
    res = [R[i, : bb - aa] for i, (aa, bb) in enumerate(windows)]
    return s, e_s, curve, res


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
