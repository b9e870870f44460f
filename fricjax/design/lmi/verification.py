"""Independent checks of a certificate: ``hinf_norm`` (Hamiltonian bisection) and ``verify``
(eigvalsh of every LMI, P > 0, H-infinity norms of each closed-loop vertex).
"""

from __future__ import annotations

import math

import numpy as np

from fricjax.design.lmi.blocks import (
    _EPS,
    HinfResult,
    VerifyReport,
    _brl_blocks,
    _pole_blocks,
    _settings_of,
)
from fricjax.design.lmi.vertices import Vertices, _check_vertices
from fricjax.errors import ParameterError, ShapeError, message

__all__ = ["verify", "hinf_norm"]


# ----------------------------------------------------------------------------------------------
# H-infinity norm (Boyd-Balakrishnan-Bruinsma Hamiltonian iteration)
# ----------------------------------------------------------------------------------------------


def _sigma_max(A, B, C, D, w):
    n = A.shape[0]
    G = C @ np.linalg.solve(1j * w * np.eye(n) - A, B) + D
    return float(np.linalg.norm(G, 2))


def hinf_norm(A, B, C, D=None, *, rtol: float = 1e-9, max_iter: int = 100) -> float:
    """H-infinity norm ``sup_w sigma_max(C (jwI - A)^-1 B + D)`` of a continuous-time system.

    ``A (n, n)``, ``B (n, nw)``, ``C (p, n)``, ``D (p, nw)`` (zeros if None). Returns ``inf``
    if ``A`` has an eigenvalue with real part >= 0. The iteration (Boyd, Balakrishnan,
    Bruinsma 1989-90) raises a lower bound ``lb`` from the peaks between the imaginary-axis
    eigenvalues of the Hamiltonian at ``(1 + 2 rtol) lb``; the value returned is that upper
    bound, i.e. ``true <= returned <= (1 + 2 rtol) true``. numpy only.
    """
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    C = np.asarray(C, float)
    n = A.shape[0]
    D = np.zeros((C.shape[0], B.shape[1])) if D is None else np.asarray(D, float)
    poles = np.linalg.eigvals(A)
    if n == 0:
        return float(np.linalg.norm(D, 2))
    if np.max(poles.real) >= 0:
        return math.inf
    # start from the gain at 0, at infinity and at each pole's natural frequency
    cands = [0.0] + [abs(p) for p in poles]
    lb = max([float(np.linalg.norm(D, 2))] + [_sigma_max(A, B, C, D, w) for w in cands])
    if lb == 0.0:
        return 0.0
    scale = max(1.0, float(np.max(np.abs(poles))))
    for _ in range(max_iter):
        gam = (1.0 + 2.0 * rtol) * lb
        R = gam**2 * np.eye(D.shape[1]) - D.T @ D
        Ri = np.linalg.inv(R)
        Ah = A + B @ Ri @ D.T @ C
        H = np.block(
            [
                [Ah, B @ Ri @ B.T],
                [-C.T @ (np.eye(C.shape[0]) + D @ Ri @ D.T) @ C, -Ah.T],
            ]
        )
        ev = np.linalg.eigvals(H)
        # imaginary-axis eigenvalues, relative to the system's frequency scale
        om = np.sort(ev.imag[(np.abs(ev.real) <= 1e-8 * scale) & (ev.imag >= 0)])
        if om.size == 0:
            return gam
        mids = [0.5 * (a + b) for a, b in zip(om[:-1], om[1:])] + list(om)
        new = max(_sigma_max(A, B, C, D, w) for w in mids)
        if new <= lb:  # no progress: numerical tangency; lb is already within tolerance
            return gam
        lb = new
    return (1.0 + 2.0 * rtol) * lb


# ----------------------------------------------------------------------------------------------
# Verification
# ----------------------------------------------------------------------------------------------


def _check_P(P, n) -> np.ndarray:
    P = np.asarray(P, float)
    if P.shape != (n, n):
        raise ShapeError(message("P", f"shape ({n}, {n})", f"shape {P.shape}", "pass P (n, n)"))
    asym = float(np.max(np.abs(P - P.T)))
    if asym > 1e-9 * max(1.0, float(np.max(np.abs(P)))):
        raise ParameterError(
            message(
                "P",
                "a symmetric matrix",
                f"max |P - P^T| = {asym:.3g}",
                "pass the Lyapunov matrix itself (symmetrize it if it is only rounding)",
            )
        )
    return 0.5 * (P + P.T)


def _verify_arrays(A, B1, B2, C1, D2, D1, K, P, gamma, margin, st, rtol_hinf, hinf=True):
    """Numpy-only core of :func:`verify` / :func:`verify_json`; returns a :class:`VerifyReport`.

    ``st`` supplies the pole disk (radius, vertices) and the gain scales; ``hinf=False`` skips
    the Hamiltonian norms (the bounded-real LMI checked by ``eigvalsh`` already proves the
    bound; the fast checker uses this, tests run the full check on its answers).
    """
    m, n, _ = A.shape
    K = np.asarray(K, float).reshape(B2.shape[2], n)
    reasons = []
    if not (np.all(np.isfinite(K)) and np.all(np.isfinite(P))):
        reasons.append("no certificate: K or P has NaN/inf")
        nanv = np.full(m, np.nan)
        return VerifyReport(nanv, nanv, np.nan, nanv, nanv, nanv, np.nan, False, tuple(reasons))
    P = _check_P(P, n)
    Y = K @ P
    g = float(gamma) ** 2
    brl = _brl_blocks(A, B1, B2, C1, D2, D1, P, Y, g)
    lmi_max = np.linalg.eigvalsh(brl)[:, -1]
    # strict negativity beyond rounding: eigenvalues of a matrix are only known to
    # ~ N eps ||M||, so "< 0" means "< -(margin + 100 N eps ||M||_2)"
    floor_b = 100 * brl.shape[-1] * _EPS * np.linalg.norm(brl, 2, axis=(1, 2))
    bad = np.flatnonzero(lmi_max > -(margin + floor_b))
    if bad.size:
        reasons.append(f"bounded-real LMI not < -margin at vertices {bad.tolist()}")
    pidx = st.pole_index(m)
    pole_max = np.full(m, -np.inf)
    if pidx.size:
        pole = _pole_blocks(A[pidx], B2[pidx], P, Y, float(st.max_pole))
        pole_max[pidx] = np.linalg.eigvalsh(pole)[:, -1]
        floor_p = 100 * pole.shape[-1] * _EPS * np.linalg.norm(pole, 2, axis=(1, 2))
        bad = pidx[pole_max[pidx] > -(margin + floor_p)]
        if bad.size:
            reasons.append(f"pole-disk LMI not < -margin at vertices {bad.tolist()}")
    p_min = float(np.linalg.eigvalsh(P)[0])
    if p_min <= margin + 100 * n * _EPS * np.linalg.norm(P, 2):
        reasons.append(f"P not > margin*I (min eig {p_min:.3g})")
    Acl = A + B2 @ K
    ev = np.linalg.eigvals(Acl)
    radius = np.max(np.abs(ev), axis=1)
    max_real = np.max(ev.real, axis=1)
    if np.any(max_real >= 0):
        reasons.append(f"unstable closed loop at vertices {np.flatnonzero(max_real >= 0).tolist()}")
    if pidx.size and np.any(radius[pidx] > st.max_pole * (1 + 1e-9)):
        out = pidx[radius[pidx] > st.max_pole * (1 + 1e-9)].tolist()
        reasons.append(f"pole radius > {st.max_pole} rad/s at vertices {out}")
    if hinf:
        Ccl = C1 + D2 @ K
        hn = np.array([hinf_norm(Acl[i], B1[i], Ccl, D1, rtol=rtol_hinf) for i in range(m)])
        if not np.all(hn <= float(gamma) * (1 + 4 * rtol_hinf)):
            reasons.append(f"H-inf norm {np.max(hn):.6g} > gamma {float(gamma):.6g}")
    else:
        hn = np.full(m, np.nan)
    gnorm = float(np.linalg.norm(K, 2))
    if st.gain_max is not None:
        scaled = float(np.linalg.norm(K / np.asarray(st.gain_max, float), 2))
        if scaled > 1 + 1e-9:
            reasons.append(
                f"||K diag(1/gain_max)||_2 = {scaled:.6g} > 1 (gain_max {st.gain_max.tolist()})"
            )
    return VerifyReport(
        lmi_max, pole_max, p_min, hn, radius, max_real, gnorm, not reasons, tuple(reasons)
    )


def verify(
    result: HinfResult,
    vertices: Vertices,
    *,
    margin: float | None = None,
    max_pole: float | None = None,
    gain_bound=None,
) -> VerifyReport:
    """Independent numpy check of ``result``'s certificate on ``vertices``.

    At ``P`` and ``Y = K P`` every bounded-real LMI must have ``eigvalsh`` maximum below
    ``-(margin + 100 N eps ||LMI||_2)`` (strict beyond rounding), likewise the pole-disk LMI on
    the vertices that carry it (``result.pole_vertices``, all if None) when ``max_pole`` is
    finite; ``P`` symmetric (else :class:`ParameterError`) with ``eig(P) > margin``; every
    closed loop ``A_i + B2_i K`` stable, with ``|eig| <= max_pole`` on the disk's vertices;
    the H-infinity norm of ``(A_i + B2_i K, B1_i, C1 + D2 K, D1)`` (Hamiltonian iteration) at
    most ``gamma``; ``||K diag(1/gain_max)||_2 <= 1`` (``||K||_2 <= gain_bound`` for a scalar
    bound). Defaults: ``margin = 0`` (the solver imposes ``result.margin`` so that its own
    residuals, ~1e-8 relative, cannot push the point out; the certificate itself only needs
    strict negativity beyond rounding), ``max_pole`` and ``gain_bound`` from ``result``.
    """
    v = _check_vertices(vertices)
    m, n = v.sizes[:2]
    st = _settings_of(result, n)
    margin = 0.0 if margin is None else float(margin)
    if max_pole is not None:
        st = st._replace(max_pole=float(max_pole))
    if gain_bound is not None:
        gm = np.asarray(gain_bound, float)
        st = st._replace(gain_max=np.broadcast_to(gm, (n,)).astype(float))
    return _verify_arrays(*v, result.K, result.P, result.gamma, margin, st, 1e-9)
