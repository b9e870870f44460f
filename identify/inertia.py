"""Inertia, bias and sliding friction from the whole log: robust inverse dynamics with the
cutoff and the model chosen by cross-validation (issue 17).

Model, per filtered sample (4th-order Butterworth ``filtfilt`` at ``c`` Hz of ``q`` and ``tau``,
central differences)::

    tau = J qdd + fv v + fc sign(v) + bias  [+ ds_pos e(v) pos(v) - ds_neg e(v) neg(v)],
    e(v) = exp(-(|v|/vs)^delta)        (the "stribeck" candidates; (vs, delta) on a grid)

Rows: every sample moving faster than 10x the velocity noise at that cutoff, except those
within half a filter period (``0.5/c`` s) of a velocity sign change (where ``sign`` of the
filtered velocity is not the filtered ``sign``) and the first and last ``1.5/c`` s (filter
edges: a torque spike at the first sample, a step of the reference velocity, is smeared
differently through ``q`` and ``tau`` there), decimated to ``5 c`` samples per second.

* Robust: iteratively reweighted least squares with Huber weights (``k = 1.345`` MAD units):
  torque spikes get a small weight instead of pulling ``J``.
* Errors in variables: the acceleration of a quantized, noisy position is noisy, and least
  squares shrinks ``J`` by ``1 / (1 + noise variance / signal variance)``. The position noise
  ``sigma_q`` (white, from the band above ``fs/5``) through the filter and the two differences
  gives the noise variance of ``qdd`` and ``v`` at every cutoff (:func:`noise_gains`); the normal
  equations are corrected for it (bias-compensated least squares) and cutoffs where the
  correction exceeds ``max_attenuation`` are not used.
* Choice: every candidate (cutoff x model class, plus the plain IDIM-LS of :func:`idim_ls` at
  the validation cutoff) is fitted on ``k - 1`` of ``k`` contiguous time blocks and predicts
  the torque of the held-out block, all at one validation cutoff (the highest admissible one:
  the richest acceleration content with negligible regressor noise); the criterion is the
  held-out RMS error with the largest 1% of residuals trimmed. Among the candidates within
  that criterion's own noise (or 1%) of the lowest, the one that determines ``J`` best is
  chosen (:func:`fricjax.identify.choice.prefer_identified`), with the cutoffs where ``J``
  leaves its plateau over the cutoffs excluded and a compliance found from ``J``'s drift
  (:func:`fit_inertia`). Every candidate's figures are reported.
* Identifiability: the standard error of ``J`` (robust sandwich-free estimate
  ``s^2 (X'WX)^-1`` with the effective sample count of the correlated residual), its 95%
  half-width, the condition number of the column-normalized regressor, and a warning when the
  half-width exceeds ``warn_rel`` of ``J`` (the log does not excite the inertia).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from fricjax.errors import DataError, ParameterError, message

from ._blas import single_threaded
from .choice import (
    choose_order,
    find_compliance,
    off_plateau,
    order_name,
    paired_noise,
    prefer_identified,
)
from .log import Log
from .prepare import butter_filtfilt, huber_from_scale, huber_weights, robust_scale


class InertiaFit(NamedTuple):
    """Result of :func:`fit_inertia` (SI units of the log)."""

    inertia: float  # J [kg m^2]
    bias: float  # [N m]
    fc: float  # symmetric Coulomb level [N m] (of the chosen model: with "stribeck" the
    fv: float  # viscous [N m s/rad]            level above the Stribeck term)
    cutoff: float  # [Hz] of the chosen candidate
    model: str  # "coulomb-viscous" | "stribeck" | "idim-ls"
    validation_rmse: float  # held-out criterion of the chosen candidate [N m]
    validation_cutoff: float  # [Hz]
    idim: dict  # the IDIM-LS baseline: inertia, fv, fc, offset, cutoff, validation_rmse
    candidates: list  # per candidate: cutoff, model, inertia, validation_rmse, attenuation
    identifiability: dict  # inertia_std, inertia_halfwidth, relative, condition, rows, n_eff
    warnings: list
    load: dict | None = None  # position-dependent load (:func:`load_dict`), None: none fitted
    compliance: dict | None = None  # what the J-versus-cutoff drift showed (None: not looked)


def position_noise(q, dt: float) -> float:
    """Std [rad] of the white position noise (quantization, encoder noise): the power of ``q``
    above ``fs/5`` (where no motion is), scaled to the whole band."""
    fs = 1.0 / dt
    hf = butter_filtfilt(q, dt, fs / 5)
    r = np.asarray(q, float) - hf
    return float(np.std(r) / np.sqrt(1 - 0.4)) + 1e-300


def noise_gains(dt: float, cutoff: float, n: int = 4096):
    """Noise gains ``(g_v, g_a)`` of filtered velocity and acceleration: a white position noise
    of std ``s`` gives ``v`` noise of std ``g_v s`` and ``qdd`` noise ``g_a s`` through
    ``filtfilt`` + central differences (from the chain's impulse response)."""
    d = np.zeros(n)
    d[n // 2] = 1.0
    h = butter_filtfilt(d, dt, cutoff)
    hv = np.gradient(h, dt)
    ha = np.gradient(hv, dt)
    return float(np.sqrt(np.sum(hv**2))), float(np.sqrt(np.sum(ha**2)))


class _Rows(NamedTuple):
    idx: np.ndarray
    qdd: np.ndarray
    v: np.ndarray
    tau: np.ndarray
    var_v: float
    var_a: float
    cutoff: float
    q: np.ndarray  # filtered position at the rows [rad]


def parse_load(text) -> int | None:
    """``--load``: ``"auto"`` -> None (chosen by held-out error), ``"none"`` -> 0, ``"gravity"``
    -> 1, ``"fourier:N"`` -> ``N`` (harmonics 1..N of one revolution, N in 1..36)."""

    if text is None or text == "auto":
        return None
    if isinstance(text, int) and not isinstance(text, bool) and 0 <= text <= 36:
        return int(text)
    t = str(text).strip()
    if t in ("none", "gravity"):
        return 0 if t == "none" else 1
    if t.startswith("fourier:") and t[8:].isdigit() and 1 <= int(t[8:]) <= 36:
        return int(t[8:])
    raise ParameterError(
        message("load", "auto, none, gravity or fourier:N (N in 1..36)", text, "pass one of them")
    )


def load_columns(q, order: int):
    """Regressor columns of a position-dependent load of ``order`` harmonics, ``(n, 2 order)``:
    ``sin(k q), cos(k q)`` for ``k = 1..order`` (``order = 1``: gravity ``m g l sin(q + q0)``
    = ``m g l cos q0 sin q + m g l sin q0 cos q``)."""
    q = np.asarray(q, float)
    cols = []
    for k in range(1, order + 1):
        cols += [np.sin(k * q), np.cos(k * q)]
    return np.stack(cols, axis=1) if cols else np.zeros((len(q), 0))


def load_torque(load: dict | None, q):
    """The load torque ``sum_k a_k sin(k q) + b_k cos(k q)`` [N m] of a params ``"load"`` block
    at positions ``q`` (shape of ``q``; 0 for None or ``model: "none"``)."""
    q = np.asarray(q, float)
    out = np.zeros_like(q)
    if not load:
        return out
    for k, (a, b) in enumerate(zip(load.get("sin", []), load.get("cos", [])), start=1):
        out = out + a * np.sin(k * q) + b * np.cos(k * q)
    return out


def load_dict(order: int, coef, chosen_by: str, scores: dict) -> dict:
    """The params ``"load"`` block of ``order`` harmonics with coefficients ``coef`` =
    ``[a_1, b_1, a_2, b_2, ...]``: ``model``, ``order``, ``sin``, ``cos``, the first
    harmonic's amplitude ``mgl`` [N m] and phase ``q0`` [rad] (``mgl sin(q + q0)``)."""
    a = [float(x) for x in coef[0::2]]
    b = [float(x) for x in coef[1::2]]
    model = "none" if order == 0 else "gravity" if order == 1 else "fourier"
    out = {"model": model, "order": int(order), "sin": a, "cos": b}
    if order >= 1:
        out["mgl"] = float(np.hypot(a[0], b[0]))
        out["q0"] = float(np.arctan2(b[0], a[0]))
    out["chosen_by"] = chosen_by
    out["heldout_rmse"] = scores
    return out


def _signals(log: Log, cutoff: float, sigma_q: float):
    dt = log.dt
    qf = butter_filtfilt(log.q, dt, cutoff)
    qd = np.gradient(qf, dt)
    qdd = np.gradient(qd, dt)
    tf = butter_filtfilt(log.tau, dt, cutoff)
    gv, ga = noise_gains(dt, cutoff)
    return qf, qd, qdd, tf, (gv * sigma_q) ** 2, (ga * sigma_q) ** 2


def _rows(log: Log, cutoff: float, sigma_q: float) -> _Rows:
    dt = log.dt
    n = len(log.q)
    qf, qd, qdd, tf, var_v, var_a = _signals(log, cutoff, sigma_q)
    v_min = 10 * np.sqrt(var_v)
    m = np.abs(qd) > v_min
    sg = np.sign(qd)
    h = int(np.ceil(0.5 / (cutoff * dt)))
    ch = np.flatnonzero(sg[1:] != sg[:-1])
    if len(ch):
        near = np.zeros(n + 1, int)
        np.add.at(near, np.clip(ch - h, 0, n), 1)
        np.add.at(near, np.clip(ch + h + 1, 0, n), -1)
        m &= np.cumsum(near)[:n] == 0
    edge = int(np.ceil(1.5 / (cutoff * dt)))
    m[:edge] = False
    m[n - edge :] = False
    k = max(1, int(np.floor(1.0 / dt / (5 * cutoff))))
    idx = np.flatnonzero(m)[::k]
    return _Rows(idx, qdd[idx], qd[idx], tf[idx], var_v, var_a, cutoff, qf[idx])


def _design(r: _Rows, model: str, shape=None, order: int = 0):
    """Columns ``[qdd, v, sign v, 1, (Stribeck pos, neg), (sin k q, cos k q for k <= order)]``."""
    v = r.v
    cols = [r.qdd, v, np.sign(v), np.ones_like(v)]
    if model == "stribeck":
        vs, delta = shape
        e = _flush(np.exp(-((np.abs(v) / vs) ** delta)))
        cols += [(v > 0) * e, -1.0 * (v < 0) * e]
    X = np.stack(cols, axis=1)
    return np.concatenate([X, load_columns(r.q, order)], axis=1) if order else X


def _flush(x):
    """``x`` with its subnormal entries (below 2.2e-308 in magnitude) set to 0: arithmetic on
    them is ~100x slower (a Stribeck column far beyond ``vs``), and as 0 they change no sum."""
    return np.where(np.abs(x) < np.finfo(float).tiny, 0.0, x)


def _solve(X, y, w, noise_diag):
    """Weighted least squares with the normal equations corrected for regressor noise
    (``noise_diag``: per-column noise variance); falls back to plain WLS if the corrected
    matrix is not positive definite."""
    Xw = X * w[:, None]
    A = X.T @ Xw
    b = Xw.T @ y
    Ac = A - np.sum(w) * np.diag(noise_diag)
    try:
        np.linalg.cholesky(Ac)
        return np.linalg.solve(Ac, b)
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(X * np.sqrt(w)[:, None], y * np.sqrt(w), rcond=None)[0]


def _fit(X, y, noise_diag, robust=True, iters=30):
    w = np.ones(len(y))
    th = _solve(X, y, w, noise_diag)
    if robust:
        for _ in range(iters):
            wn = huber_weights(y - X @ th)
            th = _solve(X, y, wn, noise_diag)
            if np.max(np.abs(wn - w)) < 1e-3:
                w = wn
                break
            w = wn
    return th, w


def _fit_subsets(X, y, masks, noise_diag, iters=30):
    """:func:`_fit` (robust) on each row subset ``masks[f]`` (``(F, n)`` bool) at once: the
    cross-validation folds and the full-data fit of one candidate as one batch. Each subset's
    IRLS stops at its own convergence, as :func:`_fit` does. Returns ``(theta (F, p), weights
    (F, n))`` (weights 0 outside the subset).

    The normal equations of subset ``f`` with Huber weights ``w`` are those of its unit
    weights less the rows the weights pull down: ``X' W X = G_f - X_u' diag(1 - w_u) X_u``
    with ``G_f = X' M_f X`` formed once and ``u`` the rows with ``w < 1`` (a fraction of the
    rows: those beyond ``k`` robust standard deviations), so an iteration costs a product
    over those rows, not over all of them. The results equal :func:`_fit`'s to rounding
    (tests/test_identify_speed.py); a candidate whose regressor is ill-conditioned (a Fourier
    load of order 3 on a short stroke: condition ~1e8) moves by ~1e-7 relative under any
    change of the summation order, this one included."""
    M = np.asarray(masks, bool)
    n, p = X.shape
    # entries below sqrt(tiny) ~ 1.5e-154 (a Stribeck column far beyond vs) as 0: their
    # products are subnormal, ~100x slower, and as 0 they change no sum here
    X = np.where(np.abs(X) < _SQRT_TINY, 0.0, X)
    Mf = M.astype(float)
    rows = [np.flatnonzero(m) for m in M]
    XT = np.ascontiguousarray(X.T)
    G = np.stack([(XT * m) @ X for m in Mf])  # (F, p, p): the unit-weight normal equations
    g = Mf @ (X * y[:, None])  # (F, p)
    D = np.diag(noise_diag)

    def solve(W, sub):  # the subsets sub with weights W (len(sub), n)
        A, b = G[sub], g[sub]  # copies (fancy indexing)
        for j, f in enumerate(sub):
            # the rows the weights pull down (a NaN weight too: it reaches the solve as before)
            u = np.flatnonzero(~(W[j] >= Mf[f]))
            if len(u):
                Xu = X[u]
                Xc = Xu * (Mf[f, u] - W[j, u])[:, None]
                A[j] -= Xc.T @ Xu
                b[j] -= Xc.T @ y[u]
        Ac = A - np.sum(W, axis=1)[:, None, None] * D[None]
        try:
            np.linalg.cholesky(Ac)
            return np.linalg.solve(Ac, b[..., None])[..., 0]
        except np.linalg.LinAlgError:  # a subset is not positive definite: each on its own
            return np.stack([_solve(X[M[f]], y[M[f]], w[M[f]], noise_diag) for w, f in zip(W, sub)])

    w = Mf.copy()
    active = np.ones(len(M), bool)
    th = solve(w, np.arange(len(M)))
    for _ in range(iters):
        ia = np.flatnonzero(active)
        R = y[None, :] - th[ia] @ XT
        # each subset's robust scale from its own rows, the weights of all rows at once
        s = np.array([robust_scale(R[j, rows[f]]) for j, f in enumerate(ia)])
        wn = huber_from_scale(R, s[:, None]) * Mf[ia]
        th[ia] = solve(wn, ia)
        conv = np.max(np.abs(wn - w[ia]), axis=1) < 1e-3
        w[ia] = wn
        active[ia[conv]] = False
        if not np.any(active):
            break
    return th, w


_SQRT_TINY = float(np.sqrt(np.finfo(float).tiny))


def _noise_diag(r: _Rows, ncol):
    d = np.zeros(ncol)
    d[0], d[1] = r.var_a, r.var_v
    return d


def _best_shape(r: _Rows):
    """The Stribeck shape ``(vs, delta)`` of the grid (15 log-spaced ``vs`` over the rows'
    speeds x ``delta`` in {0.5, 1, 2}) whose linear least-squares fit of ``tau`` on
    ``[qdd, v, sign v, 1, e+, e-]`` leaves the least squared residual. All shapes at once: the
    residual of the two Stribeck columns after projecting out the four others (their QR), a
    2 x 2 solve per shape (the same least-squares residual as a fit of all six columns)."""
    av = np.abs(r.v)
    lo, hi = np.percentile(av, 1), np.percentile(av, 99)
    shapes = [(vs, d) for vs in np.geomspace(max(lo / 3, 1e-9), hi, 15) for d in (0.5, 1.0, 2.0)]
    vs = np.array([x[0] for x in shapes])[:, None]
    de = np.array([x[1] for x in shapes])[:, None]
    Q, _ = np.linalg.qr(_design(r, "coulomb-viscous"))
    y = r.tau - Q @ (Q.T @ r.tau)
    e = _flush(np.exp(-((av[None, :] / vs) ** de)))  # (shapes, n)
    E = np.stack([(r.v > 0) * e, -1.0 * (r.v < 0) * e], axis=-1)  # (shapes, n, 2)
    E = E - Q[None] @ (Q.T[None] @ E)
    A = np.swapaxes(E, 1, 2) @ E
    b = np.swapaxes(E, 1, 2) @ y
    coef = np.linalg.pinv(A, hermitian=True) @ b[..., None]
    res = y[None, :] - (E @ coef)[..., 0]
    cost = np.sum(res * res, axis=1)
    return shapes[int(np.argmin(cost))]


def _trimmed_rms(res, trim=0.01):
    a = np.sort(np.abs(res))
    keep = a[: max(1, int(np.ceil(len(a) * (1 - trim))))]
    return float(np.sqrt(np.mean(keep**2)))


@single_threaded
def fit_inertia(
    log: Log,
    *,
    cutoffs=None,
    folds: int = 5,
    max_attenuation: float = 0.02,
    warn_rel: float = 0.1,
    max_cutoff: float | None = None,
    load=None,
    detect_compliance: bool = True,
    drift_tol: float = 0.04,
    tie_rel: float = 0.01,
) -> InertiaFit:
    """Inertia, bias, Coulomb and viscous friction of ``log`` by cross-validated robust inverse
    dynamics (see the module docstring). ``cutoffs`` [Hz]: candidate filter cutoffs (default 8
    log-spaced from 2 Hz to ``fs/5``); ``folds``: contiguous validation blocks;
    ``max_attenuation``: the largest errors-in-variables correction of ``J`` (noise variance /
    signal variance of ``qdd``) a candidate cutoff may need; ``warn_rel``: relative 95%
    half-width of ``J`` above which a warning says the log does not excite the inertia;
    ``max_cutoff`` [Hz]: the highest cutoff (identify passes a quarter of the joint's first
    resonance when it is known: above it the rigid model ``J qdd`` does not hold, a motor-side
    encoder sees the motor inertia alone).

    ``load``: the position-dependent load's harmonic order (:func:`parse_load`: 0 none, 1
    gravity ``m g l sin(q + q0)``, N a Fourier series ``sum_k a_k sin kq + b_k cos kq``), or
    None to choose among 0..3 (revolute; 0 for a prismatic axis) by the held-out criterion:
    the lowest order whose best candidate is within 1% of the best of all.

    ``tie_rel``: candidates of that order whose criterion is within ``tie_rel`` of its best
    are ties (:func:`prefer_identified`): on a rigid joint the one whose ``J`` the rows pin
    down best (the smallest relative 95% half-width), on a compliant one the lowest cutoff
    whose ``J`` half-width is at most ``drift_tol`` (its bias grows with the cutoff).

    ``detect_compliance``: look at ``J`` of the chosen model over the cutoffs: a rigid
    joint's ``J`` does not depend on the cutoff once the filter passes the motion; a
    compliant one's rises towards its antiresonance (a motor-side encoder: the link lags). The
    plateau is the pair of adjacent cutoffs where ``J`` changes least (:func:`plateau`).
    Below it, cutoffs where ``J`` leaves the plateau by more than ``drift_tol`` attenuate the
    motion (the filtered ``sign v`` of the torque is not ``sign`` of the filtered velocity
    over a longer stretch, and the acceleration content is cut): they are not chosen. Above
    it (with no ``max_cutoff``), the first cutoff where ``J`` leaves the plateau marks the
    compliance (``compliance``), and the whole fit is redone with the cutoffs capped below it
    (``max_cutoff`` = the cap: the candidates on a finer grid up to the cap, and the held-out
    criterion at the cap; at a validation cutoff above the resonance every rigid candidate
    misses the same resonant torque, and their criteria differ by noise)."""
    # memo: what the compliance refit's pass shares with the first (the rows, Stribeck shapes
    # and fold fits of a cutoff both passes hold), computed once
    kw = dict(folds=folds, max_attenuation=max_attenuation, warn_rel=warn_rel, load=load,
              drift_tol=drift_tol if detect_compliance else None, tie_rel=tie_rel,
              memo={})  # fmt: skip
    fit = _fit_pass(log, cutoffs, max_cutoff, **kw)
    if not detect_compliance or max_cutoff is not None or fit.model == "idim-ls":
        return fit
    best = next(d for d in fit.candidates if d.get("chosen"))
    comp = find_compliance(fit.candidates, best, drift_tol)
    if comp is None:
        return fit
    fit = _fit_pass(log, cutoffs, comp["cap_hz"], compliant=True, **kw)
    return fit._replace(compliance=comp)


def _fit_pass(log: Log, cutoffs, max_cutoff, *, folds, max_attenuation, warn_rel, load,
              drift_tol, tie_rel, compliant=False, memo=None) -> InertiaFit:  # fmt: skip
    """One pass of :func:`fit_inertia` over the cutoffs up to ``max_cutoff`` (no compliance
    search; ``drift_tol`` None: no off-plateau exclusion; ``compliant``: the ties' rule of a
    compliant joint; ``memo``: a dict of the rows, shapes and fold fits already computed on
    this log, filled in)."""
    memo = {} if memo is None else memo
    from .dynamic import effective_samples

    fs = 1.0 / log.dt
    if cutoffs is None:
        top = fs / 5 if max_cutoff is None else min(fs / 5, float(max_cutoff))
        cutoffs = np.geomspace(min(2.0, top / 2), top, 8)
    elif max_cutoff is not None:
        cutoffs = [c for c in cutoffs if c <= max_cutoff * (1 + 1e-9)] or [float(max_cutoff)]
    load = parse_load(load)
    orders = ([0, 1, 2, 3] if log.kind == "revolute" else [0]) if load is None else [int(load)]
    rows, atten, ok, warnings = _candidate_rows(log, cutoffs, max_attenuation, memo)
    c_val = max(ok)
    rv = rows[c_val]
    edges = np.linspace(log.t[0], log.t[-1] + 1e-12, folds + 1)

    def block(t):
        return np.clip(np.searchsorted(edges, t, side="right") - 1, 0, folds - 1)

    for c in ok:
        if ("shape", c) not in memo:
            memo["shape", c] = _best_shape(rows[c])
    shapes = {c: memo["shape", c] for c in ok}
    cands, fits, heldout = _cross_validate(
        log, rows, rv, ok, orders, shapes, atten, block, folds, memo
    )
    idim, idim_d, res = _idim_baseline(log, rv, edges, block(log.t[rv.idx]), folds, c_val)
    heldout.append(res)
    cands.append({"cutoff": float(c_val), "model": "idim-ls", "load_order": 0,
                  "validation_rmse": idim_d["validation_rmse"],
                  "attenuation": float(atten[c_val])})  # fmt: skip
    fits.append((np.array([idim.inertia, idim.fv, idim.fc, idim.offset]), np.ones(len(rv.tau))))
    for d, (th, _) in zip(cands, fits):  # every candidate's full-data estimate
        d["inertia"] = float(th[0])

    def design(i):  # the rows, regressor and full-data fit of candidate i
        d = cands[i]
        if d["model"] == "idim-ls":
            return rv, _design(rv, "coulomb-viscous"), *fits[i]
        r = rows[d["cutoff"]]
        return r, _design(r, d["model"], shapes.get(d["cutoff"]), d["load_order"]), *fits[i]

    def ident(i):
        r, X, th, w = design(i)
        return _identifiability(X, r.tau - X @ th, w, float(th[0]), effective_samples)

    order, best, scores = choose_order(cands, orders)
    off = set()
    if drift_tol is not None and best["model"] != "idim-ls":
        off = off_plateau(cands, best, drift_tol)
        if off:  # cutoffs that attenuate the motion or see a compliance: not chosen
            order, best, scores = choose_order([d for d in cands if d["cutoff"] not in off], orders)
    hw_max = drift_tol if compliant and drift_tol is not None else None
    ib = next(i for i, d in enumerate(cands) if d is best)

    def noise(i):  # the criterion's own noise between candidate i and the best
        return paired_noise(heldout[i], heldout[ib], effective_samples)

    i = prefer_identified(cands, order, best, tie_rel, ident, noise, off, hw_max)
    best = cands[i]
    best["chosen"] = True
    r, X, th, w = design(i)
    J, fv, fc, b = (float(x) for x in th[:4])
    idf = ident(i)
    load_d = None
    if order or load is not None:
        how = "given (--load)" if load is not None else "lowest held-out error (within 1%)"
        coef = th[X.shape[1] - 2 * order :] if order else []
        load_d = load_dict(order, coef, how, {order_name(o): scores[o] for o in orders})
    if idf["relative"] > warn_rel or not np.isfinite(idf["relative"]):
        warnings.append(
            f"inertia: the log hardly excites J (95% half-width {idf['relative']:.0%} of "
            f"J = {J:.4g}); add accelerations (a velocity step, fast ramps, a chirp)"
        )
    return InertiaFit(J, b, fc, fv, float(best["cutoff"]), best["model"],
                      float(best["validation_rmse"]), float(c_val), idim_d, cands, idf,
                      warnings, load_d, None)  # fmt: skip


def _cross_validate(log: Log, rows, rv, ok, orders, shapes, atten, block, folds: int, memo):
    """``(candidates, full fits)``: every cutoff x load order x friction model scored by its
    held-out criterion on the validation rows ``rv`` (the folds and the full fit as one batch,
    :func:`_fit_subsets`, kept in ``memo`` for another pass over the same cutoff), with its
    full-data fit ``(theta, weights)``."""
    b_val = block(log.t[rv.idx])

    def cv(c, model, order):
        r = rows[c]
        X = _design(r, model, shapes.get(c), order)
        b_tr = block(log.t[r.idx])
        Xv = _design(rv, model, shapes.get(c), order)
        folds_ok = [
            f for f in range(folds) if np.sum(b_tr != f) >= X.shape[1] + 5 and np.any(b_val == f)
        ]
        key = ("fit", c, model, order, tuple(folds_ok))
        if key not in memo:
            masks = [b_tr != f for f in folds_ok] + [np.ones(len(r.tau), bool)]
            memo[key] = _fit_subsets(X, r.tau, masks, _noise_diag(r, X.shape[1]))
        th, w = memo[key]
        res = [rv.tau[b_val == f] - Xv[b_val == f] @ th[i] for i, f in enumerate(folds_ok)]
        res = np.concatenate(res) if res else np.zeros(0)
        score = _trimmed_rms(res) if len(res) else np.inf
        return score, (th[-1], w[-1]), res

    cands, full_fits, heldout = [], [], []
    for c in ok:
        for order in orders:
            for model in ("coulomb-viscous", "stribeck"):
                score, fit, res = cv(c, model, order)
                full_fits.append(fit)
                heldout.append(res)
                cands.append(
                    {"cutoff": c, "model": model, "load_order": order,
                     "validation_rmse": score, "attenuation": float(atten[c])}
                )  # fmt: skip
    return cands, full_fits, heldout


def _candidate_rows(log: Log, cutoffs, max_attenuation: float, memo=None):
    """``(rows, atten, ok, warnings)``: the regression rows of every cutoff [Hz] with motion
    both ways, their errors-in-variables attenuation (noise / signal variance of ``qdd``), the
    cutoffs within ``max_attenuation`` (else the least attenuated one, with a warning).
    ``memo``: a dict of rows already computed on this log (filled in)."""
    memo = {} if memo is None else memo
    if "sigma_q" not in memo:
        memo["sigma_q"] = position_noise(log.q, log.dt)
    sigma_q = memo["sigma_q"]
    rows, atten = {}, {}
    for c in cutoffs:
        if ("rows", float(c)) not in memo:
            memo["rows", float(c)] = _rows(log, float(c), sigma_q)
        r = memo["rows", float(c)]
        if len(r.idx) < 20 or np.sum(r.v > 0) < 3 or np.sum(r.v < 0) < 3:
            continue
        var_sig = float(np.var(r.qdd)) - r.var_a
        atten[float(c)] = r.var_a / max(var_sig, 1e-300) if var_sig > 0 else np.inf
        rows[float(c)] = r
    if not rows:
        raise DataError(
            "log: too little motion in both directions to fit the inertia (need samples "
            "moving at positive and negative velocity); log motion in both directions"
        )
    ok = [c for c in rows if atten[c] <= max_attenuation]
    warnings = []
    if not ok:
        ok = [min(rows, key=lambda c: atten[c])]
        warnings.append(
            f"inertia: the acceleration is noisy at every cutoff (noise/signal variance "
            f"{atten[ok[0]]:.2g} at {ok[0]:.3g} Hz); J may be low. Log a faster encoder or "
            "more acceleration"
        )
    return rows, atten, ok, warnings


def _idim_baseline(log: Log, rv, edges, b_val, folds: int, c_val: float):
    """``(IdimResult, dict)``: the IDIM-LS baseline (plain OLS on every decimated sample, no
    row selection) at the validation cutoff ``c_val`` [Hz], scored on the same held-out blocks
    as the candidates (each block's fit from the other blocks' log)."""
    from .static import idim_ls

    idim = idim_ls(log, cutoff=c_val)
    res = []
    Xv = _design(rv, "coulomb-viscous")
    for f in range(folds):
        lg = _block_log(log, edges, f)
        va = b_val == f
        if lg is None or not np.any(va):
            continue
        r_f = idim_ls(lg, cutoff=c_val)
        th = np.array([r_f.inertia, r_f.fv, r_f.fc, r_f.offset])
        res.append(rv.tau[va] - Xv[va] @ th)
    res = np.concatenate(res) if res else np.zeros(0)
    idim_val = _trimmed_rms(res) if len(res) else np.inf
    d = {"inertia": idim.inertia, "fv": idim.fv, "fc": idim.fc, "offset": idim.offset,
         "cutoff": float(c_val), "validation_rmse": idim_val}  # fmt: skip
    return idim, d, res


def _block_log(log: Log, edges, f):
    """The log without time block ``f`` (the two remaining pieces joined in time is wrong for
    a filter, so the longer piece is kept and the other dropped when ``f`` is interior)."""
    t = log.t
    i0, i1 = np.searchsorted(t, [edges[f], edges[f + 1]])
    pieces = [(0, i0), (i1, len(t))]
    a, b = max(pieces, key=lambda p: p[1] - p[0])
    if b - a < 50:
        return None
    return log._replace(t=t[a:b], q=log.q[a:b], tau=log.tau[a:b], qd=None)


def _identifiability(X, res, w, J, effective_samples):
    """Standard error of ``J`` (column 0), its 95% half-width and the condition number of the
    column-normalized weighted regressor."""
    sw = np.sqrt(w)
    Xw = X * sw[:, None]
    norms = np.linalg.norm(Xw, axis=0)
    norms[norms == 0] = 1.0
    cond = float(np.linalg.cond(Xw / norms))
    n = len(res)
    n_eff = effective_samples(res * sw)
    s2 = float(np.sum(w * res**2) / max(np.sum(w) - X.shape[1], 1.0))
    try:
        cov = s2 * np.linalg.inv(Xw.T @ Xw) * (n / max(n_eff, 1.0))
        std = float(np.sqrt(max(cov[0, 0], 0.0)))
    except np.linalg.LinAlgError:
        std = float("inf")
    return {
        "inertia_std": std,
        "inertia_halfwidth": 1.96 * std,
        "relative": 1.96 * std / abs(J) if J != 0 else float("inf"),
        "condition": cond,
        "rows": int(n),
        "n_eff": float(n_eff),
    }
