"""What the LMI solvers share: results (``HinfResult``, ``VerifyReport``), settings, and the LMI
blocks (bounded real lemma, pole disk, gain bound) written once for synthesis, verification and
the fast checker.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from fricjax.errors import ParameterError, ShapeError, message

__all__ = ["HinfResult", "VerifyReport"]


_SOLVERS = ("CLARABEL", "SCS")


_EPS = np.finfo(float).eps


# ----------------------------------------------------------------------------------------------
# Results
# ----------------------------------------------------------------------------------------------


class HinfResult(NamedTuple):
    """Outcome of a synthesis or feasibility check.

    ``K (nu, n)`` the gain of ``u = K x`` (NaN when none was found); ``P (n, n)`` the Lyapunov
    matrix of the ``(P, Y)`` form (NaN when none); ``gamma`` the certified level (best level found
    for an infeasible fixed-gamma problem, NaN if none); ``status`` one of ``"optimal"``,
    ``"feasible"`` (both verified), ``"infeasible"``, ``"unverified"`` (the solver returned a
    point that failed :func:`verify`), ``"solver_error"``; ``solver`` the solver that produced
    it; ``margin`` the strictness margin used; ``binding`` sorted vertex indices whose LMI is
    active at the optimum (non-zero dual) or part of the infeasibility certificate;
    ``verified`` whether :func:`verify` passed; ``max_pole`` (rad/s, inf if none) and
    ``gain_bound`` (inf if none) the implementability constraints imposed; ``info`` a one-line
    reason; ``pole_vertices`` the vertices the pole disk applies to (None: all);
    ``gain_max`` the per-state gain scales of the ellipsoidal gain bound
    ``sum_j (K_kj / gain_max_j)^2 <= 1`` (None: no bound; a scalar ``gain_bound`` k is the
    same with ``gain_max = (k, ..., k)``).
    """

    K: np.ndarray
    P: np.ndarray
    gamma: float
    status: str
    solver: str
    margin: float
    binding: tuple
    verified: bool
    max_pole: float = math.inf
    gain_bound: float = math.inf
    info: str = ""
    pole_vertices: tuple | None = None
    gain_max: tuple | None = None


class VerifyReport(NamedTuple):
    """Independent check of a certificate (numpy only).

    ``lmi_max_eig (m,)`` largest eigenvalue of each bounded-real LMI at ``(P, Y = K P, gamma)``;
    ``pole_lmi_max_eig (m,)`` the same for the pole-disk LMI (``-inf`` when no disk);
    ``p_min_eig`` smallest eigenvalue of ``P``; ``hinf (m,)`` the H-infinity norm of each
    closed-loop vertex (inf if unstable); ``pole_radius (m,)`` largest ``|eig(A_i + B2_i K)|``
    in rad/s; ``max_real (m,)`` largest real part; ``gain_norm`` ``||K||_2``; ``ok`` all checks
    pass; ``reasons`` the failed checks, one string each.
    """

    lmi_max_eig: np.ndarray
    pole_lmi_max_eig: np.ndarray
    p_min_eig: float
    hinf: np.ndarray
    pole_radius: np.ndarray
    max_real: np.ndarray
    gain_norm: float
    ok: bool
    reasons: tuple


class _Settings(NamedTuple):
    """Validated constraint settings shared by every path (slow, direct, fast, verify)."""

    gamma: float | None  # None: minimize gamma
    max_pole: float  # disk radius [rad/s], inf: none
    pole_vertices: tuple | None  # vertices the disk applies to, None: all
    gain_bound: float  # scalar ||K||_2 bound as given, inf if none or per-state
    gain_max: np.ndarray | None  # (n,) per-state gain scales, None: no gain bound
    margin: float

    def pole_index(self, m: int) -> np.ndarray:
        """Indices of the vertices that carry the pole-disk LMI (empty when no disk)."""
        if math.isinf(self.max_pole):
            return np.zeros(0, int)
        if self.pole_vertices is None:
            return np.arange(m)
        return np.asarray(self.pole_vertices, int)

    def kwargs(self) -> dict:
        """Keyword arguments of :func:`synthesize` that rebuild these settings."""
        gb = None
        if self.gain_max is not None:
            gb = self.gain_bound if math.isfinite(self.gain_bound) else self.gain_max
        return dict(
            gamma=self.gamma,
            max_pole=None if math.isinf(self.max_pole) else self.max_pole,
            pole_vertices=self.pole_vertices,
            gain_bound=gb,
            margin=self.margin,
        )


def _check_settings(gamma, max_pole, gain_bound, margin, pole_vertices, m, n) -> _Settings:
    if gamma is not None and not (np.isfinite(gamma) and gamma > 0):
        raise ParameterError(message("gamma", "a positive level or None", gamma, "pass gamma > 0"))
    mp = math.inf if max_pole is None else float(max_pole)
    if not mp > 0:
        raise ParameterError(
            message("max_pole", "a positive radius in rad/s or None", max_pole, "e.g. 3000.0")
        )
    pv = None
    if pole_vertices is not None:
        pv = tuple(sorted({int(i) for i in np.asarray(pole_vertices, int).ravel()}))
        if any(i < 0 or i >= m for i in pv):
            raise ShapeError(
                message(
                    "pole_vertices",
                    f"vertex indices in [0, {m})",
                    list(pv),
                    "pass indices of the vertices that carry the disk",
                )
            )
    gb, gmax = math.inf, None
    if gain_bound is not None:
        arr = np.asarray(gain_bound, float)
        if arr.ndim == 0:
            gb = float(arr)
            arr = np.full(n, gb)
        if arr.shape != (n,) or not np.all(np.isfinite(arr) & (arr > 0)):
            raise ParameterError(
                message(
                    "gain_bound",
                    f"a positive bound or {n} positive per-state gain scales",
                    np.asarray(gain_bound).tolist(),
                    "e.g. 1e4 or (k_z_max, k_p_max, k_d_max)",
                )
            )
        gmax = arr
    if not (np.isfinite(margin) and margin > 0):
        raise ParameterError(message("margin", "a small positive number", margin, "e.g. 1e-6"))
    g = None if gamma is None else float(gamma)
    return _Settings(g, mp, pv, gb, gmax, float(margin))


def _result(K, P, gamma, status, solver, st, binding, verified, info) -> HinfResult:
    return HinfResult(
        K,
        P,
        float(gamma),
        status,
        solver,
        float(st.margin),
        tuple(int(i) for i in binding),
        bool(verified),
        float(st.max_pole),
        float(st.gain_bound),
        info,
        st.pole_vertices,
        None if st.gain_max is None else tuple(float(x) for x in st.gain_max),
    )


def _nan_result(n, nu, status, solver, st, binding, gamma, info) -> HinfResult:
    nan_k, nan_p = np.full((nu, n), np.nan), np.full((n, n), np.nan)
    return _result(nan_k, nan_p, gamma, status, solver, st, binding, False, info)


def _settings_of(result: HinfResult, n: int) -> _Settings:
    gmax = None if result.gain_max is None else np.asarray(result.gain_max, float)
    if gmax is None and math.isfinite(result.gain_bound):
        gmax = np.full(n, float(result.gain_bound))
    return _Settings(
        None,
        float(result.max_pole),
        result.pole_vertices,
        float(result.gain_bound),
        gmax,
        float(result.margin),
    )


# ----------------------------------------------------------------------------------------------
# Numpy evaluation of the LMIs (shared by verify, verify_json and the direct conic builder)
# ----------------------------------------------------------------------------------------------


def _brl_blocks(A, B1, B2, C1, D2, D1, P, Y, g):
    """Bounded-real LMI matrices ``(m, N, N)``, ``N = n + nw + p``, at ``P``, ``Y``, ``g``.

    ``P`` ``(..., n, n)`` and ``Y`` ``(..., nu, n)`` may carry leading batch axes (broadcast
    against the vertex axis placed last-but-two); ``g`` broadcasts likewise.
    """
    M = A @ P + B2 @ Y
    top = M + np.swapaxes(M, -1, -2)
    CP = C1 @ P + D2 @ Y
    shape = np.broadcast_shapes(top.shape[:-2], CP.shape[:-2], np.shape(g))
    m_n = top.shape[-1]
    nw, p = B1.shape[-1], C1.shape[0]
    N = m_n + nw + p
    out = np.zeros(shape + (N, N))
    out[..., :m_n, :m_n] = top
    out[..., :m_n, m_n : m_n + nw] = B1
    out[..., m_n : m_n + nw, :m_n] = np.swapaxes(B1, -1, -2)
    out[..., :m_n, m_n + nw :] = np.swapaxes(CP, -1, -2)
    out[..., m_n + nw :, :m_n] = CP
    out[..., m_n : m_n + nw, m_n : m_n + nw] = -np.eye(nw)
    out[..., m_n : m_n + nw, m_n + nw :] = D1.T
    out[..., m_n + nw :, m_n : m_n + nw] = D1
    out[..., m_n + nw :, m_n + nw :] = -np.asarray(g)[..., None, None] * np.eye(p)
    return out


def _pole_blocks(A, B2, P, Y, r):
    """Pole-disk LMI ``[[-r P, A P + B2 Y], [*, -r P]]`` ``(..., 2n, 2n)``; ``< 0`` <=> disk."""
    M = A @ P + B2 @ Y
    n = M.shape[-1]
    shape = np.broadcast_shapes(M.shape[:-2], np.shape(P)[:-2])
    out = np.zeros(shape + (2 * n, 2 * n))
    out[..., :n, :n] = -r * P
    out[..., n:, n:] = -r * P
    out[..., :n, n:] = M
    out[..., n:, :n] = np.swapaxes(M, -1, -2)
    return out


def _gain_blocks(P, Y, kmax, c):
    """Gain-bound LMIs as matrices that must be ``<= 0``: ``-[[c I, Y], [Y^T, P]]`` and
    ``c diag(kmax^-2) - P`` (``c > 0`` a free scalar variable, so that the bound does not fix
    the scale of ``P``). Together: ``c K diag(kmax^-2) K^T <= K P K^T <= c I``, i.e.
    ``||K diag(1/kmax)||_2 <= 1`` (per input row: ``sum_j (K_kj / kmax_j)^2 <= 1``)."""
    nu, n = Y.shape[-2:]
    shape = np.broadcast_shapes(Y.shape[:-2], P.shape[:-2])
    c = np.asarray(c, float)[..., None, None]
    g1 = np.zeros(shape + (nu + n, nu + n))
    g1[..., :nu, :nu] = -c * np.eye(nu)
    g1[..., :nu, nu:] = -Y
    g1[..., nu:, :nu] = -np.swapaxes(Y, -1, -2)
    g1[..., nu:, nu:] = -P
    g2 = c * np.diag(1.0 / np.asarray(kmax, float) ** 2) - P
    return g1, np.broadcast_to(g2, shape + (n, n))
