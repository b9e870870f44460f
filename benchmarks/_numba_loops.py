"""Reference loops of fricjax's closed loop (PD on a two-mass LuGre joint), for the benchmark.

The same per-period sequence as :func:`fricjax.simulate.simulate` (quantized encoder, filtered
backward-difference velocity, PD, one-sample delay, torque limit, amplifier noise, current lag,
``substeps`` explicit-midpoint plant sub-steps with the exact-exponential LuGre state), written
three ways on plain float64 arithmetic:

* :func:`numpy_loop`: a Python loop over control periods, NumPy arrays over the batch;
* :func:`numba_single`: one trajectory, ``@njit``;
* :func:`numba_batch`: the batch loop inside the time loop (contiguous, vectorizable), with
  ``prange`` over one chunk of the batch per core.

Noise comes in as the same pre-generated ``(B, n)`` array fricjax draws, so the trajectories agree
to rounding. Only the built-in joint's structure is covered (LuGre + Stribeck, two-mass, ripple);
the per-sample parameters come from :func:`joint_table`.
"""

from __future__ import annotations

import math

import numba
import numpy as np

#: Column order of :func:`joint_table` (one row of constants per plant).
FIELDS = (
    "J",
    "Jl",
    "k",
    "c",
    "bias",
    "ripple_amp",
    "ripple_period",
    "limit",
    "delay",
    "lag",
    "cpr",
    "cutoff",
    "sigma0",
    "sigma1",
    "fv",
    "fc_pos",
    "fc_neg",
    "fs_pos",
    "fs_neg",
    "vs",
    "delta",
)
_I = {f: i for i, f in enumerate(FIELDS)}


def joint_table(joints) -> np.ndarray:
    """``(B, len(FIELDS))`` float64 table of the constants of a list of built-in-style joints."""
    rows = []
    for j in joints:
        fr, st, tr, se = j.friction, j.friction.stribeck, j.transmission, j.sensor
        rows.append(
            [
                j.inertia,
                tr.link_inertia,
                tr.stiffness,
                tr.damping,
                j.bias,
                j.ripple_amplitude,
                j.ripple_period,
                j.torque_limit,
                j.delay,
                j.current_lag,
                se.counts_per_rev,
                se.velocity_cutoff,
                fr.sigma0,
                fr.sigma1,
                st.fv,
                st.fc_pos,
                st.fc_neg,
                st.fs_pos,
                st.fs_neg,
                st.vs,
                st.delta,
            ]
        )
    return np.asarray(rows, dtype=np.float64)


# ---------------------------------------------------------------------------------------------
# Scalar kernel shared by the numba loops (the NumPy loop spells the same formulas on arrays).


@numba.njit(inline="always", fastmath=False)
def _phi1(x):
    if x < 1e-4:
        return 1.0 - x / 2.0 + x * x / 6.0
    return -math.expm1(-x) / x


@numba.njit(inline="always", fastmath=False)
def _phi2(x):
    if x < 1e-2:
        x2 = x * x
        return 0.5 - x / 6.0 + x2 / 24.0 - x2 * x / 120.0 + x2 * x2 / 720.0
    return (x + math.expm1(-x)) / (x * x)


@numba.njit(inline="always", fastmath=False)
def _rate(P, v):
    """LuGre ``a(v) = sigma0 |v| / g(v)`` (fricjax.friction._rate)."""
    if v >= 0:
        fc, fs = P[15], P[17]
    else:
        fc, fs = P[16], P[18]
    ax = abs(v / P[19])
    pw = ax ** P[20] if ax > 0 else 0.0
    return P[12] * abs(v) / (fc + (fs - fc) * math.exp(-pw))


@numba.njit(inline="always", fastmath=False)
def _exp_step(z, v, a, dt):
    x = a * dt
    r = v - a * z
    return z + r * dt * _phi1(x), z + r * dt * _phi2(x)


@numba.njit(inline="always", fastmath=False)
def _lugre(P, z, v, dt):
    """(z_new, F_avg) of LuGre over dt at velocity v (fricjax.friction.friction_step)."""
    z_new, z_avg = _exp_step(z, v, _rate(P, v), dt)
    return z_new, P[12] * z_avg + P[13] * (z_new - z) / dt + P[14] * v


@numba.njit(inline="always", fastmath=False)
def _lugre_ramp(P, z, v0, v1, dt):
    """fricjax.friction.friction_step_ramp: split at a reversal inside the step."""
    if v0 * v1 < 0:
        theta = v0 / (v0 - v1)
        u1, u2 = 0.5 * v0, 0.5 * v1
        z1, za1 = _exp_step(z, u1, _rate(P, u1), theta * dt)
        z2, za2 = _exp_step(z1, u2, _rate(P, u2), (1.0 - theta) * dt)
        z_avg = theta * za1 + (1.0 - theta) * za2
        v_avg = theta * u1 + (1.0 - theta) * u2
    else:  # the second part has zero length: fricjax's arithmetic gives exactly this
        vm = 0.5 * (v0 + v1)
        z2, z_avg = _exp_step(z, vm, _rate(P, vm), dt)
        v_avg = vm
    return z2, P[12] * z_avg + P[13] * (z2 - z) / dt + P[14] * v_avg


@numba.njit(inline="always", fastmath=False)
def _acc(P, q, qd, ql, qdl, f, tau):
    ripple = P[5] * math.sin(2 * math.pi * q / P[6])
    load = tau - f - P[4] - ripple
    spring = P[2] * (q - ql) + P[3] * (qd - qdl)
    return (load - spring) / P[0], spring / P[1]


@numba.njit(inline="always", fastmath=False)
def _substep(P, q, qd, z, ql, qdl, tau, dt):
    h = 0.5 * dt
    _, fh = _lugre(P, z, qd, h)
    am, al = _acc(P, q, qd, ql, qdl, fh, tau)
    mq, mqd, mql, mqdl = q + h * qd, qd + h * am, ql + h * qdl, qdl + h * al
    z_new, f = _lugre_ramp(P, z, qd, 2.0 * mqd - qd, dt)
    am, al = _acc(P, mq, mqd, mql, mqdl, f, tau)
    return q + dt * mqd, qd + dt * am, z_new, ql + dt * mqdl, qdl + dt * al, f


@numba.njit(inline="always", fastmath=False)
def _quantize(q, cpr):
    res = 2.0 * math.pi / cpr
    if res > 0:
        qq = np.rint(q / res) * res
    else:
        qq = q
    return q + (qq - q)


@numba.njit(inline="always", fastmath=False)
def _period(P, k, st, qr, qdr, qddr, nz, kp, kd, dt, substeps, beta, lag_gain):
    """One control period on the state vector ``st`` = (q, qd, z, ql, qdl, qm_prev, qd_filt,
    tau_prev, tau_lag, diverged_at) in place; returns (q_out, tau_cmd, tau_app, f_mean)."""
    q, qd, z, ql, qdl = st[0], st[1], st[2], st[3], st[4]
    qm = _quantize(q, P[10])
    if k == 0:
        qdm = st[6]
    else:
        qdm = beta * st[6] + (1.0 - beta) * ((qm - st[5]) / dt)
    tau_cmd = -kp * (qm - qr) - kd * (qdm - qdr) + 0.0 * qddr
    tau_sent = st[7] if P[8] > 0.5 else tau_cmd
    tau_app = min(max(tau_sent, -P[7]), P[7]) + nz
    h = dt / substeps
    tm = st[8]
    nq, nqd, nz_, nql, nqdl = q, qd, z, ql, qdl
    fsum = 0.0
    for _ in range(substeps):
        tm = tm + lag_gain * (tau_app - tm)
        nq, nqd, nz_, nql, nqdl, f = _substep(P, nq, nqd, nz_, nql, nqdl, tm, h)
        fsum += f
    bad = not (
        math.isfinite(nq)
        and math.isfinite(nqd)
        and math.isfinite(nz_)
        and abs(nq) < 1e3
        and abs(nqd) < 1e4
    )
    frozen = st[9] >= 0 or bad
    if bad and st[9] < 0:
        st[9] = k
    st[5], st[6] = qm, qdm
    if not frozen:
        st[0], st[1], st[2], st[3], st[4] = nq, nqd, nz_, nql, nqdl
        st[7], st[8] = tau_cmd, tm
    return q, tau_cmd, tau_app, fsum / substeps


@numba.njit(inline="always")
def _init(P, st, q0, qd0):
    st[0], st[1], st[2], st[3], st[4] = q0, qd0, 0.0, q0, qd0
    st[5], st[6], st[7], st[8], st[9] = _quantize(q0, P[10]), qd0, 0.0, 0.0, -1.0


@numba.njit(inline="always")
def _gains(P, dt, substeps):
    beta = math.exp(-2.0 * math.pi * P[11] * dt)
    h = dt / substeps
    lag_gain = -math.expm1(-h / P[9]) if P[9] > 0 else 1.0
    return beta, lag_gain


@numba.njit(fastmath=False, cache=False)
def numba_single(P, ref_q, ref_qd, ref_qdd, noise, kp, kd, dt, substeps):
    """One trajectory; ``P`` one row of :func:`joint_table`; returns ``q`` ``(n,)``."""
    n = ref_q.shape[0]
    st = np.empty(10)
    _init(P, st, ref_q[0], ref_qd[0])
    beta, lag_gain = _gains(P, dt, substeps)
    q_out = np.empty(n)
    for k in range(n):
        q_out[k], _, _, _ = _period(
            P,
            k,
            st,
            ref_q[k],
            ref_qd[k],
            ref_qdd[k],
            noise[k],
            kp,
            kd,
            dt,
            substeps,
            beta,
            lag_gain,
        )
    return q_out


@numba.njit(parallel=True, fastmath=False, cache=False)
def numba_batch(Ptab, ref_q, ref_qd, ref_qdd, noise, kp, kd, dt, substeps, n_chunks):
    """``B`` trajectories: ``prange`` over ``n_chunks`` chunks of the batch, and within a chunk
    the batch loop inside the time loop. Returns ``q`` ``(B, n)``."""
    B = Ptab.shape[0]
    n = ref_q.shape[0]
    q_out = np.empty((B, n))
    size = (B + n_chunks - 1) // n_chunks
    for c in numba.prange(n_chunks):
        lo = c * size
        hi = min(B, lo + size)
        st = np.empty((hi - lo, 10))
        coef = np.empty((hi - lo, 2))
        for b in range(lo, hi):
            _init(Ptab[b], st[b - lo], ref_q[0], ref_qd[0])
            coef[b - lo, 0], coef[b - lo, 1] = _gains(Ptab[b], dt, substeps)
        for k in range(n):
            for b in range(lo, hi):
                q_out[b, k], _, _, _ = _period(
                    Ptab[b],
                    k,
                    st[b - lo],
                    ref_q[k],
                    ref_qd[k],
                    ref_qdd[k],
                    noise[b, k],
                    kp,
                    kd,
                    dt,
                    substeps,
                    coef[b - lo, 0],
                    coef[b - lo, 1],
                )
    return q_out


@numba.njit(parallel=True, fastmath=False, cache=False)
def numba_batch_outer(Ptab, ref_q, ref_qd, ref_qdd, noise, kp, kd, dt, substeps):
    """``B`` trajectories, ``prange`` over the batch with each time loop inside (for comparison
    with :func:`numba_batch`)."""
    B = Ptab.shape[0]
    n = ref_q.shape[0]
    q_out = np.empty((B, n))
    for b in numba.prange(B):
        q_out[b] = numba_single(Ptab[b], ref_q, ref_qd, ref_qdd, noise[b], kp, kd, dt, substeps)
    return q_out


# ---------------------------------------------------------------------------------------------
# Plain NumPy: the time loop in Python, the batch as arrays.


def _np_phi1(x):
    small = x < 1e-4
    xs = np.where(small, 1.0, x)
    return np.where(small, 1.0 - x / 2.0 + x * x / 6.0, -np.expm1(-xs) / xs)


def _np_phi2(x):
    small = x < 1e-2
    xs = np.where(small, 1.0, x)
    x2 = x * x
    series = 0.5 - x / 6.0 + x2 / 24.0 - x2 * x / 120.0 + x2 * x2 / 720.0
    return np.where(small, series, (xs + np.expm1(-xs)) / (xs * xs))


def _np_rate(P, v):
    pos = v >= 0
    fc = np.where(pos, P["fc_pos"], P["fc_neg"])
    fs = np.where(pos, P["fs_pos"], P["fs_neg"])
    ax = np.abs(v / P["vs"])
    pw = np.where(ax > 0, np.where(ax > 0, ax, 1.0) ** P["delta"], 0.0)
    return P["sigma0"] * np.abs(v) / (fc + (fs - fc) * np.exp(-pw))


def _np_exp_step(z, v, a, dt):
    x = a * dt
    r = v - a * z
    return z + r * dt * _np_phi1(x), z + r * dt * _np_phi2(x)


def _np_force(P, z, z_new, z_avg, v, dt):
    return P["sigma0"] * z_avg + P["sigma1"] * (z_new - z) / dt + P["fv"] * v


def _np_lugre(P, z, v, dt):
    z_new, z_avg = _np_exp_step(z, v, _np_rate(P, v), dt)
    return z_new, _np_force(P, z, z_new, z_avg, v, dt)


def _np_lugre_ramp(P, z, v0, v1, dt):
    cross = v0 * v1 < 0
    theta = np.where(cross, v0 / np.where(cross, v0 - v1, 1.0), 1.0)
    vm = 0.5 * (v0 + v1)
    u1 = np.where(cross, 0.5 * v0, vm)
    u2 = np.where(cross, 0.5 * v1, 0.0)
    z1, za1 = _np_exp_step(z, u1, _np_rate(P, u1), theta * dt)
    z2, za2 = _np_exp_step(z1, u2, _np_rate(P, u2), (1.0 - theta) * dt)
    z_avg = theta * za1 + (1.0 - theta) * za2
    return z2, _np_force(P, z, z2, z_avg, theta * u1 + (1.0 - theta) * u2, dt)


def _np_acc(P, q, qd, ql, qdl, f, tau):
    ripple = P["ripple_amp"] * np.sin(2 * np.pi * q / P["ripple_period"])
    spring = P["k"] * (q - ql) + P["c"] * (qd - qdl)
    return (tau - f - P["bias"] - ripple - spring) / P["J"], spring / P["Jl"]


def numpy_loop(Ptab, ref_q, ref_qd, ref_qdd, noise, kp, kd, dt, substeps, n_steps=None):
    """The closed loop for ``B`` plants over the first ``n_steps`` periods; returns ``q`` ``(B,
    n_steps)``. Divergence freezing is omitted (the benchmark's runs stay finite)."""
    P = {f: Ptab[:, i] for f, i in _I.items()}
    n = ref_q.shape[0] if n_steps is None else n_steps
    B = Ptab.shape[0]
    q, qd = np.full(B, ref_q[0]), np.full(B, ref_qd[0])
    z, ql, qdl = np.zeros(B), q.copy(), qd.copy()
    res = 2.0 * np.pi / P["cpr"]
    qm_prev = q + (np.rint(q / res) * res - q)
    qd_filt, tau_prev, tm = np.full(B, ref_qd[0]), np.zeros(B), np.zeros(B)
    beta = np.exp(-2.0 * np.pi * P["cutoff"] * dt)
    h = dt / substeps
    lag_gain = np.where(P["lag"] > 0, -np.expm1(-h / np.where(P["lag"] > 0, P["lag"], 1.0)), 1.0)
    out = np.empty((B, n))
    for k in range(n):
        out[:, k] = q
        qm = q + (np.rint(q / res) * res - q)
        if k > 0:
            qd_filt = beta * qd_filt + (1.0 - beta) * ((qm - qm_prev) / dt)
        tau_cmd = -kp * (qm - ref_q[k]) - kd * (qd_filt - ref_qd[k]) + 0.0 * ref_qdd[k]
        tau_sent = np.where(P["delay"] > 0.5, tau_prev, tau_cmd)
        tau_app = np.clip(tau_sent, -P["limit"], P["limit"]) + noise[:, k]
        for _ in range(substeps):
            tm = tm + lag_gain * (tau_app - tm)
            hh = 0.5 * h
            _, fh = _np_lugre(P, z, qd, hh)
            am, al = _np_acc(P, q, qd, ql, qdl, fh, tm)
            mq, mqd, mql, mqdl = q + hh * qd, qd + hh * am, ql + hh * qdl, qdl + hh * al
            z, f = _np_lugre_ramp(P, z, qd, 2.0 * mqd - qd, h)
            am, al = _np_acc(P, mq, mqd, mql, mqdl, f, tm)
            q, qd, ql, qdl = q + h * mqd, qd + h * am, ql + h * mqdl, qdl + h * al
        qm_prev, tau_prev = qm, tau_cmd
    return out
