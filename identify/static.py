"""Inverse-dynamics fits: the IDIM-LS baseline and the static Stribeck map with optax.

Model (per sample or per constant-velocity segment mean)::

    tau = J qdd + F(qd) + bias,   F(v) = sign(v) g(v) + fv v,
    g(v) = fc + (fs - fc) exp(-(|v|/vs)**delta)    (levels per side of v)

A constant Coulomb asymmetry ``(fc_pos - fc_neg)/2`` is, for every ``v != 0``, the same torque
as a bias, so the two cannot be told apart from sliding data. Convention: with ``bias=None``
(fitted) the Coulomb level is symmetric (``fc_pos == fc_neg``) and the offset goes to ``bias``;
the static levels ``fs_pos, fs_neg`` stay free. With a known ``bias`` (e.g. 0) the Coulomb
levels are fitted per side.
"""

from __future__ import annotations

from functools import cache
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from fricjax.errors import DataError
from fricjax.friction import StribeckParams, stribeck

from ._programs import traced_once
from .log import Log
from .prepare import butter_filtfilt, huber_weights


class IdimResult(NamedTuple):
    """IDIM-LS estimate: ``tau = J qdd + fv qd + fc sign(qd) + offset``, SI units of the log:
    ``inertia`` [kg m^2], ``fv`` [N m s/rad], ``fc``, ``offset``, ``rmse`` [N m], ``r2`` [-],
    ``cutoff`` [Hz] (kg, N s/m, N for a prismatic axis)."""

    inertia: float
    fv: float
    fc: float
    offset: float
    rmse: float
    r2: float
    cutoff: float
    decimation: int


def idim_ls(log: Log, *, cutoff: float, decimation: int | None = None) -> IdimResult:
    """The industrial IDIM-LS baseline (Janot, Gautier et al.).

    ``filtfilt`` 4th-order Butterworth at ``cutoff`` Hz of ``q`` and ``tau`` (parallel filtering),
    central differences for ``qd`` and ``qdd``, decimation by ``decimation`` (default
    ``floor(fs / (5 cutoff))``, at least 1), ordinary least squares on
    ``[qdd, qd, sign(qd), 1]``. Units of the log (SI).
    """
    dt = log.dt
    qf = butter_filtfilt(log.q, dt, cutoff)
    qd = np.gradient(qf, dt)
    qdd = np.gradient(qd, dt)
    tf = butter_filtfilt(log.tau, dt, cutoff)
    k = decimation or max(1, int(np.floor(1.0 / dt / (5 * cutoff))))
    sl = slice(0, None, k)
    X = np.c_[qdd[sl], qd[sl], np.sign(qd[sl]), np.ones_like(qd[sl])]
    y = tf[sl]
    th, *_ = np.linalg.lstsq(X, y, rcond=None)
    r = y - X @ th
    return IdimResult(
        float(th[0]),
        float(th[1]),
        float(th[2]),
        float(th[3]),
        float(np.sqrt(np.mean(r**2))),
        float(1 - np.var(r) / np.var(y)),
        cutoff,
        k,
    )


def idim_predict(res: IdimResult, log: Log, *, cutoff: float | None = None):
    """Effort predicted by an IDIM-LS model on ``log`` (same filter), ``(n,)``; and the filtered
    measured effort ``(n,)``."""
    c = res.cutoff if cutoff is None else cutoff
    qf = butter_filtfilt(log.q, log.dt, c)
    qd = np.gradient(qf, log.dt)
    qdd = np.gradient(qd, log.dt)
    pred = res.inertia * qdd + res.fv * qd + res.fc * np.sign(qd) + res.offset
    return pred, butter_filtfilt(log.tau, log.dt, c)


class Rows(NamedTuple):
    """Regression rows: acceleration, velocity, effort and weight, each ``(m,)``."""

    qdd: np.ndarray
    v: np.ndarray
    tau: np.ndarray
    w: np.ndarray


class StaticFit(NamedTuple):
    """Result of :func:`fit_static`: ``inertia`` [kg m^2], ``bias`` [N m], the Stribeck map, fit
    quality ``rmse`` [N m], ``r2`` [-] (SI units of the log: kg, N for a prismatic axis)."""

    inertia: float
    bias: float
    stribeck: StribeckParams
    rmse: float
    r2: float
    loss: float
    iterations: int
    rows: Rows


def _basis(v, vs, delta):
    """``exp(-(|v|/vs)^delta)`` (without overflow at a large ``delta``; values below the
    smallest normal double as 0)."""
    av = np.abs(np.asarray(v, float)) / float(vs)
    z = float(delta) * np.log(np.maximum(av, 1e-300))
    e = np.where(av > 0, np.exp(-np.exp(np.minimum(z, 700.0))), 1.0)
    # subnormal values (below 2.2e-308) as 0: arithmetic on them is ~100x slower
    return np.where(e < np.finfo(float).tiny, 0.0, e)


def degenerate_stribeck(p: StribeckParams, delta_max: float = 10.0) -> list:
    """Why the Stribeck map ``p`` is degenerate (empty when it is not): a static level below
    its Coulomb level on a side (the dip is upside down) or an exponent ``delta`` above
    ``delta_max`` (a step, the fit ran to its bound). Strings, one per cause."""
    out = []
    for side in ("pos", "neg"):
        fc, fs = getattr(p, f"fc_{side}"), getattr(p, f"fs_{side}")
        if fs < fc:
            out.append(f"fs_{side} {fs:.4g} < fc_{side} {fc:.4g}")
    if p.delta > delta_max:
        out.append(f"Stribeck exponent {p.delta:.3g} > {delta_max:g}")
    return out


def heldout_static_rmse(rows: Rows, p: StribeckParams, bias: float | None, folds: int = 5):
    """Held-out effort RMS of the Stribeck map class with ``p``'s shape ``(vs, delta)`` and of
    Coulomb + viscous on ``rows`` (``bias``: None fitted, else known; weighted linear least
    squares on ``folds`` interleaved folds, each row predicted by the fit without its
    fold): ``(stribeck, coulomb_viscous)`` [N m]. The shape is held (chosen on all rows: the
    Stribeck score is, if anything, optimistic)."""
    fit_bias = bias is None
    y = rows.tau if fit_bias else rows.tau - float(bias)
    k = np.arange(len(y)) % folds
    out = []
    for ws in (True, False):
        X = _linear_design(rows, p.vs, p.delta, fit_bias, ws)
        se, wsum = 0.0, 0.0
        for f in range(folds):
            tr, va = k != f, k == f
            sw = np.sqrt(rows.w[tr])
            th, *_ = np.linalg.lstsq(X[tr] * sw[:, None], y[tr] * sw, rcond=None)
            r = y[va] - X[va] @ th
            se += float(np.sum(rows.w[va] * r * r))
            wsum += float(np.sum(rows.w[va]))
        out.append(float(np.sqrt(se / max(wsum, 1e-300))))
    return tuple(out)


def _linear_design(rows: Rows, vs, delta, fit_bias: bool, with_stribeck: bool = True):
    v = rows.v
    pos = (v > 0).astype(float)
    neg = (v < 0).astype(float)
    e = _basis(v, vs, delta)
    cols = [rows.qdd]
    if fit_bias:
        cols.append(np.sign(v))  # symmetric Coulomb
    else:
        cols += [pos, -neg]
    cols += [pos * e, -neg * e, v] if with_stribeck else [0 * v, 0 * v, v]
    if fit_bias:
        cols.append(np.ones_like(v))
    return np.stack(cols, axis=1)


def _grid_best(rows: Rows, fit_bias: bool, grid_vs, grid_d, y, sw):
    """The ``(vs, delta)`` of the grid whose weighted linear least-squares fit (the columns of
    :func:`_linear_design`, rows weighted by ``sw``) leaves the least squared residual, the
    first in ``vs``-major order on a tie. All shapes at once: the two Stribeck columns'
    residual after projecting out the fixed columns (their QR), a 2 x 2 solve per shape (the
    same least-squares residual as a fit of all columns)."""
    v = rows.v
    pos, neg = (v > 0).astype(float), (v < 0).astype(float)
    X = _linear_design(rows, 1.0, 1.0, fit_bias, True)
    k = 2 if fit_bias else 3  # the Stribeck columns are k, k + 1
    X0 = np.delete(X, [k, k + 1], axis=1) * sw[:, None]
    Q, _ = np.linalg.qr(X0)
    yw = y * sw
    yp = yw - Q @ (Q.T @ yw)
    cost = np.empty((len(grid_vs), len(grid_d)))
    vs = np.asarray(grid_vs, float)
    for j, delta in enumerate(grid_d):
        e = np.stack([_basis(v, x, delta) for x in vs])  # (n_vs, n)
        E = np.stack([pos * e * sw, -neg * e * sw], axis=-1)
        E = E - Q[None] @ (Q.T[None] @ E)
        A = np.swapaxes(E, 1, 2) @ E
        b = np.swapaxes(E, 1, 2) @ yp
        coef = np.linalg.pinv(A, hermitian=True) @ b[..., None]
        res = yp[None, :] - (E @ coef)[..., 0]
        cost[:, j] = np.sum(res * res, axis=1)
    i = int(np.argmin(cost))
    return grid_vs[i // len(grid_d)], grid_d[i % len(grid_d)]


def _unpack_linear(th, vs, delta, fit_bias, bias_value):
    J = th[0]
    if fit_bias:
        fcp = fcn = th[1]
        i = 2
    else:
        fcp, fcn = th[1], th[2]
        i = 3
    dsp, dsn, fv = th[i], th[i + 1], th[i + 2]
    b = th[i + 3] if fit_bias else bias_value
    return J, b, StribeckParams(fcp, fcn, fcp + dsp, fcn + dsn, vs, delta, fv)


def model_effort(J, b, p: StribeckParams, qdd, v):
    """``J qdd + F(v) + b`` with the Stribeck map ``p`` (jax), shape of ``v``."""

    return J * qdd + stribeck(p, v) + b


def fit_static(
    rows: Rows,
    *,
    bias: float | None = None,
    with_stribeck: bool = True,
    maxiter: int = 300,
    robust: bool = False,
    spread=None,
    progress=None,
) -> StaticFit:
    """Fit ``J``, ``bias`` and the Stribeck map to regression ``rows`` (weighted least squares).

    Start: a grid over ``(vs, delta)`` (``vs`` log-spaced over the rows' speed range, ``delta``
    in {0.5, 1, 1.5, 2, 3}) with the model linear in the rest, solved exactly; then optax L-BFGS
    on all parameters through an unconstrained map (``J, fc, fs, vs, delta`` = start x exp(u),
    ``fv`` by softplus, ``bias`` affine). ``bias``: ``None`` to fit it (symmetric Coulomb), or a
    known value (Coulomb per side). ``with_stribeck=False`` fits Coulomb + viscous only
    (``fs = fc``; the IDIM-LS model class, solved by the same optimizer). ``robust``: Huber
    loss (``k = 1.345`` robust-scale units, the scale from the MAD of the start's residual)
    instead of squares, both in the grid (iteratively reweighted) and in L-BFGS, so torque
    spikes do not pull the fit. ``spread``: optional ``(row_index (m,), v (m,))``: for each
    row listed, the model's friction is the mean of ``F`` over its velocity samples ``v``
    instead of ``F(rows.v)`` (a constant-velocity segment whose loop hunts: the mean friction
    of a fluctuating velocity is not the friction at the mean velocity).
    ``progress``: a tqdm bar to advance, or None.
    """
    fit_bias, bias_value = bias is None, 0.0 if bias is None else float(bias)
    av = np.abs(rows.v[rows.v != 0])
    if len(av) < 8 or np.sum(rows.v > 0) < 2 or np.sum(rows.v < 0) < 2:
        raise DataError(
            "log: too little motion in both directions to fit friction (need "
            "samples moving at positive and negative velocity); log motion in both "
            "directions"
        )
    sw = np.sqrt(rows.w)
    y = rows.tau if fit_bias else rows.tau - bias_value
    lo, hi = np.percentile(av, 1), np.percentile(av, 99)
    grid_vs = np.geomspace(max(lo / 3, 1e-12), hi, 25) if with_stribeck else [hi]
    grid_d = (0.5, 1.0, 1.5, 2.0, 3.0) if with_stribeck else (2.0,)

    def design(vs, delta):
        X = _linear_design(rows, vs, delta, fit_bias, with_stribeck)
        if spread is None:
            return X
        ri, sv = spread
        z = np.zeros_like(sv)
        Xs = _linear_design(Rows(z, sv, z, z + 1), vs, delta, fit_bias, with_stribeck)
        sums = np.zeros_like(X)
        np.add.at(sums, ri, Xs)
        cnt = np.bincount(ri, minlength=len(X))
        m = cnt > 0
        X[m, 1:] = sums[m, 1:] / cnt[m, None]
        return X

    def grid(swg):  # the shape of the least weighted squared residual, and its solution
        if spread is None and with_stribeck:
            vs, delta = _grid_best(rows, fit_bias, grid_vs, grid_d, y, swg)
        else:
            best = None
            for vs in grid_vs:
                for delta in grid_d:
                    X = design(vs, delta)
                    th, *_ = np.linalg.lstsq(X * swg[:, None], y * swg, rcond=None)
                    r = (X @ th - y) * swg
                    c = float(r @ r)
                    if best is None or c < best[0]:
                        best = (c, vs, delta)
            _, vs, delta = best
        X = design(vs, delta)
        return np.linalg.lstsq(X * swg[:, None], y * swg, rcond=None)[0], vs, delta

    th, vs0, d0 = grid(sw)
    hub = np.ones_like(sw)
    scale = 1.0
    if robust:
        X = design(vs0, d0)
        for _ in range(20):
            r0 = X @ th - y
            hub_new = huber_weights(r0)
            s2 = np.sqrt(rows.w * hub_new)
            th, *_ = np.linalg.lstsq(X * s2[:, None], y * s2, rcond=None)
            if np.max(np.abs(hub_new - hub)) < 1e-3:
                hub = hub_new
                break
            hub = hub_new
        r0 = X @ th - y
        scale = float(1.4826 * np.median(np.abs(r0 - np.median(r0)))) + 1e-300
        th, vs0, d0 = grid(np.sqrt(rows.w * hub))  # the grid again, with the robust weights
    J0, b0, p0 = _unpack_linear(th, vs0, d0, fit_bias, bias_value)
    # unconstrained map around the start
    scale_f = max(abs(p0.fc_pos), abs(p0.fc_neg), abs(p0.fs_pos), abs(p0.fs_neg), 1e-12)
    pos0 = [
        max(J0, 1e-12),
        max(p0.fc_pos, 1e-3 * scale_f),
        max(p0.fc_neg, 1e-3 * scale_f),
        max(p0.fs_pos, 1e-3 * scale_f),
        max(p0.fs_neg, 1e-3 * scale_f),
        vs0,
        d0,
    ]
    fv_scale = max(abs(p0.fv), scale_f / max(hi, 1e-12) * 1e-2)
    fv_u0 = float(np.log(np.expm1(max(p0.fv, 1e-6 * fv_scale) / fv_scale)))
    b_scale = max(abs(b0), scale_f, 1e-12)
    cfg = (fit_bias, with_stribeck, robust, spread is not None)
    data = _static_data(
        rows, spread, pos0, b0, b_scale, fv_scale, vs0, d0, bias_value, 1.345 * scale
    )
    u0 = np.concatenate([np.zeros(len(pos0)), [fv_u0, 0.0]])
    # with a fitted bias fcp, fcn share one level: both start at the symmetric value (u = 0)
    u, loss_val, it = minimize_lbfgs(
        _static_loss(cfg), u0, data=data, maxiter=maxiter, progress=progress
    )
    J, b, p = _unpack_np(np.asarray(u), data, cfg)
    pred = _effort_np(J, b, p, rows, spread)
    wsum = float(np.sum(rows.w))
    r = pred - rows.tau
    rmse = float(np.sqrt(np.sum(rows.w * r**2) / wsum))
    ym = np.sum(rows.w * rows.tau) / wsum
    r2 = float(1 - np.sum(rows.w * r**2) / np.sum(rows.w * (rows.tau - ym) ** 2))
    return StaticFit(J, b, p, rmse, r2, float(loss_val), it, rows)


class _StaticData(NamedTuple):
    """The data of the static L-BFGS fit (a pytree of arrays, rows padded to a
    :func:`fricjax.identify.padding.bucket` length with zero weight): the start ``base``
    ``(7,)`` of ``J, fc+, fc-, fs+, fs-, vs, delta``, the scales of ``fv`` and ``bias``, the
    Huber threshold ``kh``, the rows, and the hunting segments' velocity samples ``sv`` with
    their row index ``ri`` (empty without)."""

    base: jax.Array
    b0: jax.Array
    b_scale: jax.Array
    fv_scale: jax.Array
    vs0: jax.Array
    d0: jax.Array
    bias_value: jax.Array
    kh: jax.Array
    wsum: jax.Array
    qdd: jax.Array
    v: jax.Array
    tau: jax.Array
    w: jax.Array
    ri: jax.Array
    sv: jax.Array
    has: jax.Array
    cnt: jax.Array


def _static_data(rows, spread, pos0, b0, b_scale, fv_scale, vs0, d0, bias_value, kh):
    from .padding import bucket

    n = len(rows.v)
    N = bucket(n)

    def pad(x, w=False):  # padded rows repeat the first one, with zero weight
        x = np.asarray(x, float)
        return np.concatenate([x, np.zeros(N - n) if w else np.full(N - n, x[0])])

    if spread is None:
        ri, sv = np.zeros(0, int), np.zeros(0)
    else:
        ri, sv = np.asarray(spread[0], int), np.asarray(spread[1], float)
    cnt = np.bincount(ri, minlength=N)
    # numpy leaves: jit takes them as they are (jnp.asarray would compile a program per shape)
    return _StaticData(
        *(np.asarray(x, float) for x in (pos0, b0, b_scale, fv_scale, vs0, d0, bias_value, kh)),
        np.asarray(float(np.sum(rows.w))),
        *(pad(x) for x in (rows.qdd, rows.v, rows.tau)),
        pad(rows.w, w=True),
        ri,
        sv,
        cnt > 0,
        np.maximum(cnt, 1).astype(float),
    )


def _unpack(u, d: _StaticData, cfg, xp=jnp):
    """``(J, bias, StribeckParams)`` at the unconstrained ``u`` (``xp``: jax.numpy or numpy)."""
    fit_bias, with_stribeck = cfg[0], cfg[1]
    x = d.base * xp.exp(u[:7])
    J, fcp, fcn, fsp, fsn, vs, delta = (x[i] for i in range(7))
    if fit_bias:
        fcn = fcp = xp.sqrt(fcp * fcn)
    if not with_stribeck:
        fsp, fsn, vs, delta = fcp, fcn, d.vs0, d.d0
    fv = d.fv_scale * xp.logaddexp(u[7], 0.0)  # softplus
    b = d.b0 + d.b_scale * u[8] if fit_bias else d.bias_value
    return J, b, StribeckParams(fcp, fcn, fsp, fsn, vs, delta, fv)


@cache
def _static_loss(cfg):
    """``(u, data) -> loss`` of the static fit for ``cfg = (fit_bias, with_stribeck, robust,
    spread)``: the weighted mean of squares (or Huber's rho with ``robust``) of the effort
    residual. One function per configuration, so the optimizer is compiled once for it."""

    robust, has_spread = cfg[2], cfg[3]

    def loss(u, d):
        J, b, p = _unpack(u, d, cfg)
        F = stribeck(p, d.v)
        if has_spread:
            Fs = jax.ops.segment_sum(stribeck(p, d.sv), d.ri, num_segments=d.v.shape[0])
            F = jnp.where(d.has, Fs / d.cnt, F)
        r = J * d.qdd + F + b - d.tau
        if robust:  # Huber: quadratic within kh, linear beyond
            a = jnp.abs(r)
            rho = jnp.where(a <= d.kh, r * r, 2 * d.kh * a - d.kh * d.kh)
            return jnp.sum(d.w * rho) / d.wsum
        return jnp.sum(d.w * r * r) / d.wsum

    return loss


def _unpack_np(u, d: _StaticData, cfg):
    J, b, p = _unpack(u, d, cfg, xp=np)
    return float(J), float(b), StribeckParams(*(float(x) for x in p))


def _stribeck_np(p: StribeckParams, v):
    """The static map ``sign(v) g(v) + fv v`` in numpy (no jit compile for a report)."""
    v = np.asarray(v, float)
    pos = v >= 0
    fc = np.where(pos, p.fc_pos, p.fc_neg)
    fs = np.where(pos, p.fs_pos, p.fs_neg)
    return np.sign(v) * (fc + (fs - fc) * _basis(v, p.vs, p.delta)) + p.fv * v


def _effort_np(J, b, p, rows: Rows, spread):
    F = _stribeck_np(p, rows.v)
    if spread is not None:
        ri, sv = spread
        sums = np.bincount(ri, weights=_stribeck_np(p, sv), minlength=len(F))
        cnt = np.bincount(ri, minlength=len(F))
        F = np.where(cnt > 0, sums / np.maximum(cnt, 1), F)
    return J * rows.qdd + F + b


def minimize_lbfgs(loss, u0, *, data=None, maxiter=300, tol=1e-12, progress=None):
    """Minimize a scalar jax ``loss(u, data)`` with optax L-BFGS (zoom line search) from ``u0``.

    The whole loop is one jit-compiled ``lax.while_loop``, compiled once per ``loss`` function
    and shapes (``data`` is a traced argument, not a constant of the program); it stops when
    the loss decreased by less than ``tol`` (relative) over 5 iterations or after ``maxiter``.
    Returns ``(u, loss, iterations)``.
    """
    u, val, k = _lbfgs_run(np.asarray(u0, float), data, loss, int(maxiter), float(tol))
    if progress is not None:
        progress.update(int(k))
    return u, float(val), int(k)


@traced_once(static_argnames=("loss", "maxiter", "tol"))
def _lbfgs_run(u, data, loss, maxiter, tol):
    def lf(x):
        return loss(x, data)

    opt = optax.lbfgs()
    vg = optax.value_and_grad_from_state(lf)

    def strong(tree):  # optax's init leaves weak types that its update makes strong
        return jax.tree_util.tree_map(lambda x: jnp.array(x, dtype=jnp.asarray(x).dtype), tree)

    state = strong(opt.init(u))
    hist0 = jnp.full(6, jnp.inf)

    def cond(c):
        _, _, k, hist = c
        stalled = hist[0] - hist[-1] <= tol * jnp.abs(hist[-1])
        return (k < maxiter) & ~(stalled & (k > 5)) & ((k == 0) | jnp.isfinite(hist[-1]))

    def body(c):
        u, state, k, hist = c
        val, g = vg(u, state=state)
        upd, state = opt.update(g, state, u, value=val, grad=g, value_fn=lf)
        hist = jnp.concatenate([hist[1:], val[None]])
        return optax.apply_updates(u, upd), strong(state), k + 1, hist

    u, _, k, _ = jax.lax.while_loop(cond, body, (u, state, 0, hist0))
    return u, lf(u), k
