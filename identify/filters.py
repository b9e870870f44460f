"""Zero-phase Butterworth low-pass, linear detrend and Welch PSD in numpy (+ one BLAS call).

The identification filters every log a few dozen times; these are the computations of
``scipy.signal.butter(N, Wn, output="sos")``, ``sosfiltfilt`` (odd extension), ``detrend`` and
``welch`` (Hann window, half overlap, density scaling), written here because importing
``scipy.signal`` alone takes about 1 s, a fifth of a warm ``fricjax identify`` (issue 28).
They agree with scipy to rounding (tests/test_identify_speed.py: within 1e-12 relative).

Each second-order section ``y[n] = b0 x[n] + b1 x[n-1] + b2 x[n-2] - a1 y[n-1] - a2 y[n-2]``
is run as the forward substitution of a banded lower-triangular system (BLAS ``dtbsv``), the
right-hand side carrying the section's initial state (scipy's transposed direct form II state
``zi``: ``y[0] = b0 x[0] + zi0``, ``y[1] = b0 x[1] + b1 x[0] - a1 y[0] + zi1``).
"""

from __future__ import annotations

import numpy as np


def butter_sos(order: int, wn: float) -> np.ndarray:
    """Digital Butterworth low-pass of even ``order`` as second-order sections ``(order/2, 6)``
    ``[b0, b1, b2, 1, a1, a2]``; ``wn`` the cutoff over the Nyquist frequency, in (0, 1).

    scipy's design: analog prototype poles ``-exp(i pi m / 2N)``, prewarped cutoff
    ``4 tan(pi wn / 2)``, bilinear transform at ``fs = 2`` (all zeros at ``z = -1``), one pole
    pair per section, the pair nearest the unit circle last, the gain in the first section."""
    if order < 2 or order % 2:
        raise ValueError(f"butter_sos: order {order} (an even order >= 2 is implemented)")
    m = np.arange(-order + 1, order, 2)
    p = -np.exp(1j * np.pi * m / (2 * order))
    warped = 2 * 2.0 * np.tan(np.pi * wn / 2.0)
    p = warped * p
    k = warped**order
    fs2 = 4.0
    pz = (fs2 + p) / (fs2 - p)
    k = k * np.real(1.0 / np.prod(fs2 - p))
    upper = pz[pz.imag > 0]
    # scipy pairs the pole nearest the unit circle first and then reverses the order
    upper = upper[np.argsort(-np.abs(1 - np.abs(upper)), kind="stable")]
    sos = np.zeros((order // 2, 6))
    for i, pi_ in enumerate(upper):
        g = k if i == 0 else 1.0
        sos[i, :3] = g * np.array([1.0, 2.0, 1.0])
        sos[i, 3:] = np.real(np.poly([pi_, np.conj(pi_)]))
    return sos


def _section_zi(sos: np.ndarray) -> np.ndarray:
    """Steady-state initial states ``(sections, 2)`` for a unit step (scipy's ``sosfilt_zi``)."""
    zi = np.empty((len(sos), 2))
    scale = 1.0
    for s, (b0, b1, b2, _, a1, a2) in enumerate(sos):
        i_minus_a = np.array([[1.0 + a1, -1.0], [a2, 1.0]])
        zi[s] = scale * np.linalg.solve(i_minus_a, np.array([b1 - a1 * b0, b2 - a2 * b0]))
        scale *= (b0 + b1 + b2) / (1.0 + a1 + a2)
    return zi


def sosfilt(sos: np.ndarray, x: np.ndarray, zi: np.ndarray) -> np.ndarray:
    """The cascade of sections over ``x`` ``(n,)`` from the states ``zi`` ``(sections, 2)``."""
    from scipy.linalg.blas import dtbsv

    y = np.asarray(x, float)
    n = len(y)
    for (b0, b1, b2, _, a1, a2), z in zip(sos, zi):
        rhs = b0 * y
        rhs[1:] += b1 * y[:-1]
        rhs[2:] += b2 * y[:-2]
        rhs[0] += z[0]
        if n > 1:
            rhs[1] += z[1]
        band = np.empty((3, n), order="F")
        band[0], band[1], band[2] = 1.0, a1, a2
        y = dtbsv(2, band, rhs, lower=1)
    return y


def sosfiltfilt(sos: np.ndarray, x, padlen: int) -> np.ndarray:
    """Forward-backward filtering of ``x`` ``(n,)`` with an odd extension of ``padlen``
    samples at each end, each pass started at the steady state of its first sample."""
    x = np.asarray(x, float)
    if len(x) <= padlen:
        raise ValueError(f"sosfiltfilt: {len(x)} samples, need more than padlen = {padlen}")
    if padlen > 0:
        left = 2 * x[0] - x[padlen:0:-1]
        right = 2 * x[-1] - x[-2 : -(padlen + 2) : -1]
        ext = np.concatenate([left, x, right])
    else:
        ext = x
    zi = _section_zi(sos)
    y = sosfilt(sos, ext, zi * ext[0])
    y = sosfilt(sos, y[::-1], zi * y[-1])[::-1]
    return y[padlen : len(y) - padlen] if padlen > 0 else y


def detrend_linear(x) -> np.ndarray:
    """``x`` ``(n,)`` less its least-squares line (scipy's ``detrend(type="linear")``)."""
    x = np.asarray(x, float)
    n = len(x)
    A = np.ones((n, 2))
    A[:, 0] = np.arange(1, n + 1, dtype=float) / n
    coef = np.linalg.lstsq(A, x, rcond=None)[0]
    return x - A @ coef


def welch(x, fs: float, nperseg: int):
    """One-sided power spectral density of ``x`` ``(n,)`` [unit^2/Hz] by Welch's method: Hann
    (periodic) windows of ``nperseg`` samples, half overlap, each segment less its mean,
    averaged periodograms. Returns ``(f (nperseg//2 + 1,) [Hz], Pxx)``."""
    x = np.asarray(x, float)
    nperseg = int(min(nperseg, len(x)))
    win = (0.5 + 0.5 * np.cos(np.linspace(-np.pi, np.pi, nperseg + 1)))[:-1]
    step = nperseg - nperseg // 2
    nseg = (len(x) - nperseg) // step + 1
    idx = np.arange(nseg)[:, None] * step + np.arange(nperseg)[None, :]
    seg = x[idx]
    seg = seg - seg.mean(axis=1, keepdims=True)
    X = np.fft.rfft(seg * win, n=nperseg, axis=1)
    p = (np.conj(X) * X).real / (fs * np.sum(win * win))
    if nperseg % 2:
        p[:, 1:] *= 2
    else:
        p[:, 1:-1] *= 2
    return np.fft.rfftfreq(nperseg, 1.0 / fs), p.mean(axis=0)
