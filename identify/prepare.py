"""Preparing a log for identification (offline, so zero-phase).

* :func:`prepare`: 4th-order Butterworth ``filtfilt`` of position (and effort, "parallel
  filtering"), central differences for velocity and acceleration.
* :func:`find_constant_velocity`: constant-velocity segments (Stribeck data).
* :func:`find_reversals`: velocity reversals and the presliding windows around them (Dahl data).
* :func:`segment_stats`: per segment, the mean velocity (chord ``dq/dt``, free of quantization
  noise), the mean friction ``tau - J qdd - bias`` and its spread.

Units follow the log: rad, rad/s, rad/s^2, N m (or m, m/s, m/s^2, N for a prismatic drive).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from fricjax.errors import DataError, ParameterError, message

from .filters import butter_sos, detrend_linear, sosfiltfilt, welch
from .log import Log


class Prepared(NamedTuple):
    """Filtered signals, each ``(n,)``: ``q, qd, qdd, tau`` (filtered), ``tau_raw``; ``dt`` [s];
    ``cutoff`` [Hz]; ``noise_q`` the position noise std (raw minus filtered); ``kind``."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    tau_raw: np.ndarray
    q_raw: np.ndarray
    dt: float
    cutoff: float
    noise_q: float
    kind: str
    velocity_source: str


class Segment(NamedTuple):
    """A constant-velocity segment: samples ``start:stop``; ``velocity`` the chord velocity
    [rad/s] (m/s for a prismatic axis)."""

    start: int
    stop: int
    velocity: float


class Reversal(NamedTuple):
    """A velocity reversal at sample ``index``; the Dahl window is ``start:stop``."""

    index: int
    start: int
    stop: int


class StribeckData(NamedTuple):
    """Per-segment Stribeck data, each ``(k,)``: mean velocity, mean friction, friction std,
    sample count, start and end time."""

    velocity: np.ndarray
    friction: np.ndarray
    spread: np.ndarray
    n: np.ndarray
    t0: np.ndarray
    t1: np.ndarray


def butter_filtfilt(x, dt: float, cutoff: float, order: int = 4):
    """Zero-phase Butterworth low-pass of ``x`` (``(n,)``) at ``cutoff`` Hz, sampling ``dt`` s."""
    nyq = 0.5 / dt
    if not (0 < cutoff < nyq):
        raise ParameterError(
            message(
                "cutoff",
                f"a frequency in (0, {nyq:g}) Hz (Nyquist)",
                cutoff,
                "pass a lower --cutoff",
            )
        )
    if order % 2:  # odd orders: scipy's design (the identification uses order 4)
        from scipy import signal

        sos = signal.butter(order, cutoff / nyq, output="sos")
        padlen = min(len(x) - 1, 3 * (2 * len(sos) + 1) * 10)
        return signal.sosfiltfilt(sos, np.asarray(x, float), padlen=padlen)
    # numpy + BLAS (identify/filters.py): the same filter without importing scipy.signal
    sos = butter_sos(order, cutoff / nyq)
    padlen = min(len(x) - 1, 3 * (2 * len(sos) + 1) * 10)
    return sosfiltfilt(sos, np.asarray(x, float), padlen)


def auto_cutoff(q, dt: float, *, fraction: float = 0.995, factor: float = 8.0) -> float:
    """A low-pass cutoff [Hz] from the motion's bandwidth.

    ``f_b``: the frequency below which ``fraction`` of the velocity's power lies (Welch PSD of the
    differenced, detrended position); the cutoff is ``factor * f_b``, clipped to
    ``[0.5 Hz, fs/5]``. It follows the motion, not the sensor noise, and so stays below the
    lightly excited resonances of a compliant joint; pass ``cutoff`` explicitly when the joint's
    first resonance is known (keep the cutoff below it: the rigid model ``J qdd`` only holds
    there).
    """
    v = detrend_linear(np.diff(np.asarray(q, float)) / dt)
    fs = 1.0 / dt
    nper = int(min(len(v), 4096))
    f, p = welch(v, fs, nper)
    if not np.all(np.isfinite(p)) or p.sum() <= 0:
        return float(min(fs / 5, 10.0))
    c = np.cumsum(p) / p.sum()
    fb = float(f[min(np.searchsorted(c, fraction), len(f) - 1)])
    return float(np.clip(factor * fb, 0.5, fs / 5))


def prepare(log: Log, *, cutoff: float | None = None, velocity_source: str = "q") -> Prepared:
    """Zero-phase filtering and central differences.

    ``cutoff`` [Hz]: the Butterworth cutoff (default :func:`auto_cutoff`). ``velocity_source``:
    ``"q"`` differentiates the filtered position (default; no phase lag), ``"qd"`` filters the
    logged velocity instead (needs a ``qd`` column). ``tau`` is filtered with the same filter so
    that ``tau = J qdd + F(qd) + bias`` holds between filtered signals.
    """
    dt = log.dt
    fc = auto_cutoff(log.q, dt) if cutoff is None else float(cutoff)
    qf = butter_filtfilt(log.q, dt, fc)
    if velocity_source == "qd":
        if log.qd is None:
            raise DataError(
                message(
                    "velocity_source",
                    "a log with a qd column",
                    "no qd column",
                    "use velocity_source='q' or log the velocity",
                )
            )
        qd = butter_filtfilt(log.qd, dt, fc)
    elif velocity_source == "q":
        qd = np.gradient(qf, dt)
    else:
        raise ParameterError(
            message("velocity_source", "'q' or 'qd'", velocity_source, "pass one of them")
        )
    qdd = np.gradient(qd, dt)
    tau = butter_filtfilt(log.tau, dt, fc)
    noise = float(np.std(log.q - qf))
    return Prepared(
        t=log.t,
        q=qf,
        qd=qd,
        qdd=qdd,
        tau=tau,
        tau_raw=np.asarray(log.tau),
        q_raw=np.asarray(log.q),
        dt=dt,
        cutoff=fc,
        noise_q=noise,
        kind=log.kind,
        velocity_source=velocity_source,
    )


def _chord_velocity(q, dt, h):
    n = len(q)
    v = np.full(n, np.nan)
    if n > 2 * h:  # a log shorter than one chord window has no chord velocity
        v[h : n - h] = (q[2 * h :] - q[: n - 2 * h]) / (2 * h * dt)
    return v


def find_constant_velocity(
    prep: Prepared,
    *,
    window: float = 0.1,
    rel_tol: float = 0.25,
    min_duration: float = 0.3,
    v_floor: float | None = None,
) -> list[Segment]:
    """Constant-velocity segments of a prepared log.

    The chord velocity over ``window`` seconds (quantization-free at low speed) is "steady" where
    its change across one window is below ``rel_tol * |v|`` plus 4 noise std; steady runs of one
    sign, longer than ``min_duration`` s after trimming one window at each end, are split until
    their velocity varies by less than ``rel_tol`` (plus noise). ``v_floor``: the smallest speed
    kept (default: 6 noise std of the chord velocity). Returns segments in time order.
    """
    dt = prep.dt
    q = prep.q_raw
    h = max(1, int(round(window / dt / 2)))
    vc = _chord_velocity(q, dt, h)
    sig_q = max(prep.noise_q, 1e-300)
    noise_v = np.sqrt(2.0) * sig_q / (2 * h * dt)
    floor = 6 * noise_v if v_floor is None else float(v_floor)
    dv = np.full_like(vc, np.inf)
    dv[h:-h] = np.abs(vc[2 * h :] - vc[: -2 * h])
    with np.errstate(invalid="ignore"):
        steady = (dv <= rel_tol * np.abs(vc) + 4 * noise_v) & (np.abs(vc) > floor)
    sgn = np.sign(np.nan_to_num(vc))
    min_len = max(3, int(round(min_duration / dt)))
    segs: list[Segment] = []

    def consistent(a, b):
        v = vc[a:b]
        m = np.median(v)
        return np.max(np.abs(v - m)) <= rel_tol * abs(m) + 4 * noise_v

    def add(a, b):
        if b - a < min_len:
            return
        if consistent(a, b):
            vel = (q[b - 1] - q[a]) / ((b - 1 - a) * dt)
            segs.append(Segment(int(a), int(b), float(vel)))
            return
        mid = (a + b) // 2
        add(a, mid)
        add(mid, b)

    i, n = 0, len(q)
    while i < n:
        if not steady[i]:
            i += 1
            continue
        j = i
        while j < n and steady[j] and sgn[j] == sgn[i]:
            j += 1
        add(i + h, j - h)
        i = j
    return segs


def segment_stats(prep: Prepared, segments, inertia: float = 0.0, bias: float = 0.0):
    """:class:`StribeckData` of ``segments``: mean friction ``tau - J qdd - bias`` (raw ``tau``,
    filtered ``qdd``) over each segment, its std, and the chord velocity. ``inertia`` J
    [kg m^2], ``bias`` [N m] (kg, N for a prismatic axis)."""
    vel, fr, sp, nn, t0, t1 = [], [], [], [], [], []
    for s in segments:
        f = prep.tau_raw[s.start : s.stop] - inertia * prep.qdd[s.start : s.stop] - bias
        vel.append(s.velocity)
        fr.append(float(np.mean(f)))
        sp.append(float(np.std(f)))
        nn.append(s.stop - s.start)
        t0.append(float(prep.t[s.start]))
        t1.append(float(prep.t[s.stop - 1]))
    a = [np.asarray(x, float) for x in (vel, fr, sp, nn, t0, t1)]
    return StribeckData(*a)


def find_reversals(prep: Prepared, *, v_min: float | None = None, max_window: float = 0.5):
    """Velocity reversals (sign changes of the filtered velocity between two stretches of motion
    faster than ``v_min``) and their Dahl windows: from the last sample at speed ``v_min``
    before the reversal to the first sample at ``v_min`` after it, or to the next reversal, at most
    ``max_window`` s on each side. ``v_min`` defaults to 10x the velocity noise level.
    """
    dt = prep.dt
    v = prep.qd
    if v_min is None:
        v_min = 10 * _velocity_noise(prep)
    moving = np.abs(v) > v_min
    idx = np.flatnonzero(moving)
    out: list[Reversal] = []
    if len(idx) < 2:
        return out
    sg = np.sign(v[idx])
    change = np.flatnonzero(sg[1:] != sg[:-1])
    wmax = max(2, int(round(max_window / dt)))
    prev_stop = 0
    for c in change:
        a, b = int(idx[c]), int(idx[c + 1])  # last moving before, first moving after
        seg = v[a : b + 1]
        zc = a + int(np.argmin(np.abs(seg)))
        start = max(a - wmax // 10, zc - wmax, prev_stop)
        stop = min(b + 1 + wmax // 10, zc + wmax, len(v))
        if stop - start > 4:
            out.append(Reversal(zc, start, stop))
            prev_stop = zc
    return out


def _velocity_noise(prep: Prepared) -> float:
    """Std of the velocity noise [rad/s]: position noise through the filter's differentiator."""
    return float(prep.noise_q * 2 * np.pi * prep.cutoff / np.sqrt(3.0)) + 1e-300


#: Huber threshold in robust standard deviations (95 % efficiency at Gaussian noise).
HUBER_K = 1.345


def huber_weights(res, k=HUBER_K):
    """IRLS weights of Huber's loss for residuals ``res`` ``(n,)``: 1 within ``k`` robust
    standard deviations (1.4826 MAD; k = 1.345: 95 % efficiency at Gaussian noise), ``k s / |r|``
    beyond, so a torque spike pulls a fit linearly rather than quadratically."""
    return huber_from_scale(res, robust_scale(res), k)


def robust_scale(res) -> float:
    """``1.4826 median(|res - median(res)|) + 1e-300``: the robust standard deviation of the
    residuals ``res`` ``(n,)`` (what :func:`np.median` computes, on one copy partitioned in
    place: the middle order statistic, or the mean of the two middle ones)."""
    a = np.array(res, float).ravel()  # a copy: partitioned and overwritten below
    if not len(a) or np.isnan(a).any():  # np.median's NaN (a partition puts NaNs last)
        return float("nan")
    med = _median_inplace(a)
    np.subtract(a, med, out=a)
    np.abs(a, out=a)
    return 1.4826 * _median_inplace(a) + 1e-300


def huber_from_scale(res, s, k=HUBER_K):
    """Huber IRLS weights of residuals ``res`` given their robust scale ``s`` (a scalar, or one
    per row of a 2-D ``res``: shape ``(rows, 1)``): ``min(1, 1 / a)``, ``a = |res| / (k s)``."""
    a = np.abs(res) / (k * s)
    with np.errstate(divide="ignore"):
        return np.minimum(1.0, 1.0 / a)


def _median_inplace(a) -> float:
    """The median of the 1-D array ``a`` (partitioned in place)."""
    h = len(a) // 2
    if len(a) % 2:
        a.partition(h)
        return float(a[h] / 1.0)
    a.partition([h - 1, h])
    return float((a[h - 1] + a[h]) / 2.0)
