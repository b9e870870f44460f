"""Polytopic H-infinity state feedback by LMIs (the LMI below eq. 11 of the paper).

For every vertex ``i`` of a polytope of linear models

    x' = A_i x + B1_i w + B2_i u,     zp = C1 x + D1 w + D2 u,      u = K x

a single Lyapunov matrix ``P > 0`` and a gain ``K = Y P^-1`` are sought with the bounded-real
lemma in the ``(P, Y)`` change of variables (paper, LMI at the bottom of the page):

    [[A_i P + P A_i^T + B2_i Y + Y^T B2_i^T,  B1_i,  P C1^T + Y^T D2^T],
     [B1_i^T,                                 -I,    D1^T             ],
     [C1 P + D2 Y,                            D1,    -gamma^2 I       ]]  <  0,

which certifies ``||C_cl (sI - A_cl)^-1 B1_i + D1||_inf < gamma`` for every vertex and, by
convexity in ``(A, B1, B2)``, for every model of their convex hull (quadratic stability).
With ``D2 = 0`` control costs nothing and minimizing ``gamma`` drives ``|K|`` to infinity
(DESIGN.md point 11); implementability is enforced by a pole disk (``|eig(A_i + B2_i K)| <
max_pole``, Chilali-Gahinet region ``[[-r P, A_i P + B2_i Y], [*, -r P]] < 0``) and optionally a
gain bound (``[[k^2 I, Y], [Y^T, P]] >= 0`` with ``P >= I``, which gives ``||K||_2 <= k``).

Everything is numpy / cvxpy in float64. Every returned certificate is re-checked by
:func:`verify` (``numpy.linalg.eigvalsh`` of each LMI, Hamiltonian H-infinity norms, pole radii);
only verified results carry the status ``"optimal"`` or ``"feasible"``. See ``docs/lmi.md``.

Units: time in s, so ``max_pole`` is in rad/s; the state units are whatever the vertex
matrices use (the paper's ``X = (z_hat, e, e_dot)``: rad, rad, rad/s).
"""

from __future__ import annotations

import itertools
import math
import warnings
from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np

from fricjax.errors import ParameterError, ShapeError, SolverError, message

__all__ = [
    "Vertices",
    "HinfResult",
    "VerifyReport",
    "make_vertices",
    "paper_vertices",
    "box_vertices",
    "synthesize",
    "verify",
    "hinf_norm",
    "FeasibilityChecker",
    "controller_json",
    "verify_json",
]

_SOLVERS = ("CLARABEL", "SCS")
_EPS = np.finfo(float).eps


# ----------------------------------------------------------------------------------------------
# Vertex data
# ----------------------------------------------------------------------------------------------


class Vertices(NamedTuple):
    """Stacked vertex matrices of a polytopic model (float64 numpy arrays).

    ``A (m, n, n)``, ``B1 (m, n, nw)``, ``B2 (m, n, nu)`` per vertex; the performance output
    ``zp = C1 x + D1 w + D2 u`` is shared: ``C1 (p, n)``, ``D1 (p, nw)``, ``D2 (p, nu)``.
    Build it with :func:`make_vertices` (validates) rather than directly.
    """

    A: np.ndarray
    B1: np.ndarray
    B2: np.ndarray
    C1: np.ndarray
    D2: np.ndarray
    D1: np.ndarray

    @property
    def sizes(self) -> tuple[int, int, int, int, int]:
        """``(m, n, nu, nw, p)``: vertices, states, inputs, disturbances, outputs."""
        m, n, _ = self.A.shape
        return m, n, self.B2.shape[2], self.B1.shape[2], self.C1.shape[0]


def _finite_array(name: str, value, ndim_ok: tuple[int, ...]) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ShapeError(
            message(name, "a real numeric array", type(value).__name__, "pass numbers")
        ) from exc
    if arr.ndim not in ndim_ok:
        raise ShapeError(
            message(name, f"an array with ndim in {ndim_ok}", f"shape {arr.shape}", "reshape it")
        )
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0].tolist()
        raise ParameterError(
            message(
                name,
                "finite entries",
                f"{arr[tuple(bad)]} at index {bad} of shape {arr.shape}",
                "remove NaN/inf from the model data",
            )
        )
    return arr


def make_vertices(A, B1, B2, C1, D2=None, D1=None) -> Vertices:
    """Validate and stack vertex data into :class:`Vertices`.

    ``A``: ``(m, n, n)`` or a list of ``(n, n)``; ``B1``: ``(m, n, nw)``, or ``(n, nw)`` / ``(n,)``
    shared by all vertices; ``B2``: ``(m, n, nu)`` or shared ``(n, nu)`` / ``(n,)``; ``C1``: ``(p,
    n)`` or ``(n,)``; ``D2``: ``(p, nu)``, zeros if ``None``; ``D1``: ``(p, nw)``, zeros if
    ``None``. Raises :class:`ShapeError` / :class:`ParameterError` naming the field.
    """
    A = _finite_array("A", A, (2, 3))
    if A.ndim == 2:
        A = A[None]
    m, n, n2 = A.shape
    if n != n2 or n == 0 or m == 0:
        raise ShapeError(
            message("A", "square blocks, shape (m, n, n)", f"shape {A.shape}", "pass A_i (n, n)")
        )

    def stacked(name, value):
        arr = _finite_array(name, value, (1, 2, 3))
        if arr.ndim == 1:
            arr = arr[:, None]
        if arr.ndim == 2:
            arr = np.broadcast_to(arr, (m,) + arr.shape).copy()
        if arr.shape[0] != m or arr.shape[1] != n:
            raise ShapeError(
                message(
                    name,
                    f"shape ({m}, {n}, k) to match A {A.shape}",
                    f"shape {arr.shape}",
                    f"give one ({n}, k) block per vertex",
                )
            )
        return arr

    B1 = stacked("B1", B1)
    B2 = stacked("B2", B2)
    nw, nu = B1.shape[2], B2.shape[2]
    C1 = _finite_array("C1", C1, (1, 2))
    if C1.ndim == 1:
        C1 = C1[None]
    if C1.shape[1] != n:
        raise ShapeError(
            message("C1", f"shape (p, {n})", f"shape {C1.shape}", "one column per state")
        )
    p = C1.shape[0]
    D2 = np.zeros((p, nu)) if D2 is None else _finite_array("D2", D2, (1, 2)).reshape(p, -1)
    D1 = np.zeros((p, nw)) if D1 is None else _finite_array("D1", D1, (1, 2)).reshape(p, -1)
    if D2.shape != (p, nu):
        raise ShapeError(message("D2", f"shape ({p}, {nu})", f"shape {D2.shape}", "fix D2"))
    if D1.shape != (p, nw):
        raise ShapeError(message("D1", f"shape ({p}, {nw})", f"shape {D1.shape}", "fix D1"))
    return Vertices(A, B1, B2, C1, D2, D1)


def _check_vertices(v) -> Vertices:
    if not isinstance(v, Vertices):
        raise ShapeError(
            message("vertices", "a fricjax.lmi.Vertices", type(v).__name__, "use make_vertices")
        )
    return make_vertices(*v)


def box_vertices(
    build: Callable[..., tuple],
    n_models: int,
    box: Sequence[tuple[float, float]],
    C1,
    D2=None,
    D1=None,
) -> Vertices:
    """Vertices ``model x box corner`` for any parametric model.

    ``build(i, *corner) -> (A_i, B1_i, B2_i)`` for local model ``i`` (0 <= i < n_models) at one
    corner of the uncertainty box ``box = [(lo_1, hi_1), ...]``. Vertex ``k`` is model
    ``k // 2**len(box)`` at corner ``k % 2**len(box)`` (corners in ``itertools.product`` order,
    ``lo`` before ``hi``).
    """
    As, B1s, B2s = [], [], []
    for i in range(int(n_models)):
        for corner in itertools.product(*[(float(lo), float(hi)) for lo, hi in box]):
            a, b1, b2 = build(i, *corner)
            As.append(np.asarray(a, float))
            B1s.append(np.asarray(b1, float).reshape(len(a), -1))
            B2s.append(np.asarray(b2, float).reshape(len(a), -1))
    return make_vertices(np.stack(As), np.stack(B1s), np.stack(B2s), C1, D2, D1)


def paper_vertices(alpha, l, kappa, kappa_p, lam, dsigma0_box, dd0_box) -> Vertices:
    """The paper's vertex form (below eq. 11) for every local model times every box corner.

    ``A_i = [[alpha_i, kappa_i, 1], [0, 0, 1], [dsigma0, kappa'_i, dd0]]``, ``B1 = [1, 0, 1]^T``,
    ``B2_i = [l_i, 0, lam]^T``, ``C1 = [0, 1, 0]``, ``D1 = D2 = 0``; state ``(z_hat, e, e_dot)``.
    ``alpha`` (1/s), ``l``: ``(n_models,)``; ``kappa``, ``kappa_p``: scalars or ``(n_models,)``;
    ``lam`` > 0; ``dsigma0_box``, ``dd0_box`` >= 0 are half-widths: ``dsigma0 in
    [-dsigma0_box, dsigma0_box]``, ``dd0 in [-dd0_box, dd0_box]``. Returns ``4 n_models``
    vertices, vertex ``4 i + 2 [dsigma0 > 0] + [dd0 > 0]`` (corners kept even when a box is 0).
    """
    alpha = _finite_array("alpha", alpha, (1,))
    nm = alpha.shape[0]
    l = _finite_array("l", l, (1,))
    if l.shape != (nm,):
        raise ShapeError(
            message("l", f"{nm} values (one per alpha)", f"shape {l.shape}", "one l_i per model")
        )
    kap = np.broadcast_to(_finite_array("kappa", kappa, (0, 1)), (nm,))
    kapp = np.broadcast_to(_finite_array("kappa_p", kappa_p, (0, 1)), (nm,))
    for name, val in (("dsigma0_box", dsigma0_box), ("dd0_box", dd0_box)):
        if not (np.isfinite(val) and val >= 0):
            raise ParameterError(message(name, "a half-width >= 0", val, "pass |box| >= 0"))
    if not (np.isfinite(lam) and lam > 0):
        raise ParameterError(message("lam", "a positive gain", lam, "the paper uses 0.5"))

    def build(i, ds, dd):
        A = np.array([[alpha[i], kap[i], 1.0], [0.0, 0.0, 1.0], [ds, kapp[i], dd]])
        return A, np.array([1.0, 0.0, 1.0]), np.array([l[i], 0.0, lam])

    box = [(-float(dsigma0_box), float(dsigma0_box)), (-float(dd0_box), float(dd0_box))]
    return box_vertices(build, nm, box, np.array([[0.0, 1.0, 0.0]]))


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
    reason.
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


def _nan_result(n, nu, status, solver, margin, binding, gamma, max_pole, gain_bound, info):
    return HinfResult(
        np.full((nu, n), np.nan),
        np.full((n, n), np.nan),
        float(gamma),
        status,
        solver,
        float(margin),
        tuple(int(i) for i in binding),
        False,
        float(max_pole),
        float(gain_bound),
        info,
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


def _gain_block(P, Y, kb):
    """Gain-bound LMI ``[[kb^2 I, Y], [Y^T, P]] >= 0`` as the matrix that must be ``<= 0``."""
    nu, n = Y.shape[-2:]
    shape = np.broadcast_shapes(Y.shape[:-2], P.shape[:-2])
    out = np.zeros(shape + (nu + n, nu + n))
    out[..., :nu, :nu] = -(kb**2) * np.eye(nu)
    out[..., :nu, nu:] = -Y
    out[..., nu:, :nu] = -np.swapaxes(Y, -1, -2)
    out[..., nu:, nu:] = -P
    return out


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


def _verify_arrays(A, B1, B2, C1, D2, D1, K, P, gamma, margin, max_pole, gain_bound, rtol_hinf):
    """Numpy-only core of :func:`verify` / :func:`verify_json`; returns a :class:`VerifyReport`."""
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
    if np.isfinite(max_pole):
        pole = _pole_blocks(A, B2, P, Y, float(max_pole))
        pole_max = np.linalg.eigvalsh(pole)[:, -1]
        floor_p = 100 * pole.shape[-1] * _EPS * np.linalg.norm(pole, 2, axis=(1, 2))
        bad = np.flatnonzero(pole_max > -(margin + floor_p))
        if bad.size:
            reasons.append(f"pole-disk LMI not < -margin at vertices {bad.tolist()}")
    else:
        pole_max = np.full(m, -np.inf)
    p_min = float(np.linalg.eigvalsh(P)[0])
    if p_min <= margin + 100 * n * _EPS * np.linalg.norm(P, 2):
        reasons.append(f"P not > margin*I (min eig {p_min:.3g})")
    Acl = A + B2 @ K
    ev = np.linalg.eigvals(Acl)
    radius = np.max(np.abs(ev), axis=1)
    max_real = np.max(ev.real, axis=1)
    if np.any(max_real >= 0):
        reasons.append(f"unstable closed loop at vertices {np.flatnonzero(max_real >= 0).tolist()}")
    if np.isfinite(max_pole) and np.any(radius > max_pole * (1 + 1e-9)):
        reasons.append(f"pole radius > {max_pole} rad/s at {np.flatnonzero(radius > max_pole)}")
    Ccl = C1 + D2 @ K
    hinf = np.array([hinf_norm(Acl[i], B1[i], Ccl, D1, rtol=rtol_hinf) for i in range(m)])
    if not np.all(hinf <= float(gamma) * (1 + 4 * rtol_hinf)):
        reasons.append(f"H-inf norm {np.max(hinf):.6g} > gamma {float(gamma):.6g}")
    gnorm = float(np.linalg.norm(K, 2))
    if np.isfinite(gain_bound) and gnorm > gain_bound * (1 + 1e-9):
        reasons.append(f"||K||_2 = {gnorm:.6g} > gain_bound {gain_bound:.6g}")
    return VerifyReport(
        lmi_max, pole_max, p_min, hinf, radius, max_real, gnorm, not reasons, tuple(reasons)
    )


def verify(
    result: HinfResult,
    vertices: Vertices,
    *,
    margin: float | None = None,
    max_pole: float | None = None,
    gain_bound: float | None = None,
) -> VerifyReport:
    """Independent numpy check of ``result``'s certificate on ``vertices``.

    At ``P`` and ``Y = K P`` every bounded-real LMI must have ``eigvalsh`` maximum below
    ``-(margin + 100 N eps ||LMI||_2)`` (strict beyond rounding), likewise the pole-disk LMI
    when ``max_pole`` is finite; ``P`` symmetric (else :class:`ParameterError`) with
    ``eig(P) > margin``; every closed loop ``A_i + B2_i K`` stable with ``|eig| <= max_pole``;
    the H-infinity norm of ``(A_i + B2_i K, B1_i, C1 + D2 K, D1)`` (Hamiltonian iteration)
    at most ``gamma``; ``||K||_2 <= gain_bound``. Defaults: ``margin = 0``
    (the solver imposes ``result.margin`` so that its own residuals, ~1e-8 relative, cannot
    push the point out; the certificate itself only needs strict negativity beyond rounding),
    ``max_pole`` and ``gain_bound`` from ``result``.
    """
    v = _check_vertices(vertices)
    margin = 0.0 if margin is None else float(margin)
    max_pole = result.max_pole if max_pole is None else float(max_pole)
    gain_bound = result.gain_bound if gain_bound is None else float(gain_bound)
    return _verify_arrays(*v, result.K, result.P, result.gamma, margin, max_pole, gain_bound, 1e-9)


# ----------------------------------------------------------------------------------------------
# cvxpy formulation (the slow, reference path)
# ----------------------------------------------------------------------------------------------


def _cvxpy():
    try:
        import cvxpy as cp
    except ImportError as exc:  # pragma: no cover - cvxpy is a hard dependency
        raise SolverError(
            message("cvxpy", "an installed cvxpy", "ImportError", "pip install cvxpy")
        ) from exc
    return cp


def _check_solver(solver: str) -> str:
    s = str(solver).upper()
    if s not in _SOLVERS:
        raise SolverError(
            message("solver", f"one of {_SOLVERS}", solver, "pass solver='CLARABEL' or 'SCS'")
        )
    cp = _cvxpy()
    if s not in cp.installed_solvers():
        raise SolverError(
            message(
                "solver", f"{s} installed for cvxpy", "not installed", f"pip install {s.lower()}"
            )
        )
    return s


def _check_settings(gamma, max_pole, gain_bound, margin):
    if gamma is not None and not (np.isfinite(gamma) and gamma > 0):
        raise ParameterError(message("gamma", "a positive level or None", gamma, "pass gamma > 0"))
    mp = math.inf if max_pole is None else float(max_pole)
    if not mp > 0:
        raise ParameterError(
            message("max_pole", "a positive radius in rad/s or None", max_pole, "e.g. 3000.0")
        )
    gb = math.inf if gain_bound is None else float(gain_bound)
    if not gb > 0:
        raise ParameterError(
            message("gain_bound", "a positive bound or None", gain_bound, "e.g. 1e4")
        )
    if not (np.isfinite(margin) and margin > 0):
        raise ParameterError(message("margin", "a small positive number", margin, "e.g. 1e-6"))
    return mp, gb


def _cvxpy_problem(data, n, nu, nw, p, *, gamma_sq, max_pole, gain_bound, margin):
    """Build the LMI problem; ``data`` entries may be numpy constants or ``cp.Parameter``s.

    ``data = (As, B1s, B2s, C1, D2, D1)`` with ``As`` etc. lists over vertices. ``gamma_sq``:
    ``None`` (minimize ``gamma^2``), a number or a parameter. Returns ``(problem, P, Y, g,
    brl_constraints, pole_constraints)``. Products are parameter @ variable only (DPP).
    """
    cp = _cvxpy()
    As, B1s, B2s, C1, D2, D1 = data
    P = cp.Variable((n, n), symmetric=True, name="P")
    Y = cp.Variable((nu, n), name="Y")
    g = cp.Variable(name="gamma_sq") if gamma_sq is None else gamma_sq
    cons = [P - margin * np.eye(n) >> 0]
    brl, pole = [], []
    for A, B1, B2 in zip(As, B1s, B2s):
        M = A @ P + B2 @ Y
        CP = C1 @ P + D2 @ Y
        L = cp.bmat(
            [
                [M + M.T, B1, CP.T],
                [B1.T, -np.eye(nw), D1.T],
                [CP, D1, -g * np.eye(p)],
            ]
        )
        brl.append(-L - margin * np.eye(n + nw + p) >> 0)
        if np.isfinite(max_pole):
            R = cp.bmat([[-max_pole * P, M], [M.T, -max_pole * P]])
            pole.append(-R - margin * np.eye(2 * n) >> 0)
    cons += brl + pole
    if np.isfinite(gain_bound):
        cons.append(cp.bmat([[gain_bound**2 * np.eye(nu), Y], [Y.T, P]]) >> 0)
        cons.append(P - np.eye(n) >> 0)
    obj = cp.Minimize(g) if gamma_sq is None else cp.Minimize(0)
    return cp.Problem(obj, cons), P, Y, g, brl, pole


def _solve_cvxpy(prob, solver):
    cp = _cvxpy()
    kwargs = {}
    if solver == "SCS":
        # tight eps as asked of a fallback; capped so a hopeless case cannot hang a caller
        kwargs = dict(eps_abs=1e-9, eps_rel=1e-9, max_iters=50_000, time_limit_secs=30.0)
    try:
        with warnings.catch_warnings():  # "may be inaccurate": handled by status + verify
            warnings.simplefilter("ignore", UserWarning)
            prob.solve(solver=solver, **kwargs)
    except cp.error.SolverError as exc:
        return "solver_error", str(exc).splitlines()[0]
    return prob.status, ""


def _binding_from_duals(brl, pole, m, rel=1e-4):
    norms = np.zeros(m)
    for cons in (brl, pole):
        for i, c in enumerate(cons):
            dv = c.dual_value
            if dv is not None:
                norms[i] = max(norms[i], float(np.linalg.norm(dv)))
    top = norms.max(initial=0.0)
    return tuple(np.flatnonzero(norms > rel * top).tolist()) if top > 0 else ()


def synthesize(
    vertices: Vertices,
    *,
    gamma: float | None = None,
    max_pole: float | None = 3000.0,
    gain_bound: float | None = None,
    margin: float = 1e-6,
    solver: str = "CLARABEL",
) -> HinfResult:
    """Polytopic H-infinity state feedback ``u = K x`` by LMIs (cvxpy, built and solved cold).

    ``gamma=None``: minimize ``gamma^2`` subject to the bounded-real LMI at every vertex (module
    docstring); ``gamma`` given: feasibility at that level. All LMIs are imposed ``<=
    -margin I`` and ``P >= margin I``. ``max_pole`` (rad/s, ``None`` = no disk): every
    closed-loop pole of every vertex in ``|s| < max_pole``. ``gain_bound``: ``||K||_2 <=
    gain_bound`` via ``[[k^2 I, Y], [Y^T, P]] >= 0`` and ``P >= I`` (conservative).
    ``solver`` is tried first, then the other of CLARABEL / SCS (SCS with eps 1e-9) when it
    fails, is inaccurate or its point does not verify. Returns :class:`HinfResult`; its status
    is ``"optimal"``/``"feasible"`` only if :func:`verify` passed.
    """
    v = _check_vertices(vertices)
    solver = _check_solver(solver)
    max_pole, gain_bound = _check_settings(gamma, max_pole, gain_bound, margin)
    m, n, nu, nw, p = v.sizes
    data = (list(v.A), list(v.B1), list(v.B2), v.C1, v.D2, v.D1)
    gsq = None if gamma is None else float(gamma) ** 2
    order = [solver] + [s for s in _SOLVERS if s != solver and s in _cvxpy().installed_solvers()]
    notes, infeasible_by, last = [], None, None
    for s in order:
        prob, P, Y, g, brl, pole = _cvxpy_problem(
            data,
            n,
            nu,
            nw,
            p,
            gamma_sq=gsq,
            max_pole=max_pole,
            gain_bound=gain_bound,
            margin=margin,
        )
        status, err = _solve_cvxpy(prob, s)
        notes.append(f"{s}: {status}{' ' + err if err else ''}")
        if status in ("infeasible", "infeasible_inaccurate"):
            infeasible_by = infeasible_by or s
            if status == "infeasible":
                break
            continue
        if status not in ("optimal", "optimal_inaccurate") or P.value is None:
            continue
        Pv = 0.5 * (P.value + P.value.T)
        K = Y.value @ np.linalg.inv(Pv)
        gam = float(gamma) if gamma is not None else math.sqrt(max(float(g.value), 0.0))
        res = HinfResult(
            K,
            Pv,
            gam,
            "unverified",
            s,
            float(margin),
            _binding_from_duals(brl, pole, m),
            False,
            max_pole,
            gain_bound,
            "; ".join(notes),
        )
        res = _finish(res, v, gamma is not None)
        if res.verified:
            return res
        last = res
    if infeasible_by is not None:
        return _infeasible_result(v, gamma, max_pole, gain_bound, margin, infeasible_by, notes)
    if last is not None:
        return last
    return _nan_result(
        n,
        nu,
        "solver_error",
        order[-1],
        margin,
        (),
        np.nan,
        max_pole,
        gain_bound,
        "; ".join(notes),
    )


def _finish(res: HinfResult, v: Vertices, fixed_gamma: bool) -> HinfResult:
    """Verify ``res``; set status/verified; for a fixed gamma report near-active vertices.

    With a fixed gamma the interior-point answer is central and every dual is ~0, so
    "binding" means primal near-activity instead: LMI maximum eigenvalue above ``-10 margin``.
    """
    rep = verify(res, v)
    if not rep.ok:
        info = (res.info + " | verify: " + "; ".join(rep.reasons)).strip(" |")
        return res._replace(status="unverified", verified=False, info=info)
    binding = res.binding
    if fixed_gamma:
        near = np.maximum(rep.lmi_max_eig, rep.pole_lmi_max_eig)
        binding = tuple(np.flatnonzero(near > -10 * res.margin).tolist())
    status = "feasible" if fixed_gamma else "optimal"
    return res._replace(status=status, verified=True, binding=binding)


def _infeasible_result(v, gamma, max_pole, gain_bound, margin, solver, notes):
    """Status "infeasible" with binding vertices from a dual certificate, best gamma if any."""
    m, n, nu, nw, p = v.sizes
    gsq = None if gamma is None else float(gamma) ** 2
    binding = _alone_infeasible(v, gsq, max_pole, gain_bound, margin)
    how = "infeasible alone"
    if not binding:  # only jointly infeasible: the vertices carrying the dual certificate
        sol = _Conic(v.sizes, gamma is not None, max_pole, gain_bound, margin).solve(v, gsq)
        binding = sol.binding if sol.status == "infeasible" else ()
        how = "in the dual certificate"
    best = np.nan
    if gamma is not None:  # report the best level this polytope admits, if it admits one
        free = synthesize(
            v,
            gamma=None,
            max_pole=None if math.isinf(max_pole) else max_pole,
            gain_bound=None if math.isinf(gain_bound) else gain_bound,
            margin=margin,
            solver=solver,
        )
        if free.verified:
            best = free.gamma
    info = "; ".join(notes) + f" | vertices {how}: {list(binding)}"
    return _nan_result(
        n, nu, "infeasible", solver, margin, binding, best, max_pole, gain_bound, info
    )


def _alone_infeasible(v, gamma_sq, max_pole, gain_bound, margin) -> tuple:
    """Indices of vertices whose LMIs are infeasible on their own (one tiny solve each)."""
    m = v.sizes[0]
    one = _Conic((1,) + v.sizes[1:], gamma_sq is not None, max_pole, gain_bound, margin)
    out = []
    for i in range(m):
        vi = Vertices(v.A[i : i + 1], v.B1[i : i + 1], v.B2[i : i + 1], v.C1, v.D2, v.D1)
        if one.solve(vi, gamma_sq).status in ("infeasible", "inaccurate_infeasible"):
            out.append(i)
    return tuple(out)


# ----------------------------------------------------------------------------------------------
# Direct conic form (fast path): numpy builds the data, clarabel solves it
# ----------------------------------------------------------------------------------------------


def _svec_index(N):
    """Clarabel's PSDTriangle ordering: upper triangle by columns, off-diagonals times sqrt 2."""
    rows, cols = [], []
    for j in range(N):
        for i in range(j + 1):
            rows.append(i)
            cols.append(j)
    rows, cols = np.array(rows), np.array(cols)
    return rows, cols, np.where(rows == cols, 1.0, math.sqrt(2.0))


class _ConicSolution(NamedTuple):
    status: str  # "optimal", "infeasible", "inaccurate", "error"
    P: np.ndarray
    Y: np.ndarray
    g: float
    binding: tuple
    raw: str


class _Conic:
    """The LMI problem as ``min q^T x  s.t.  A x + s = b, s in PSD cones`` for clarabel.

    Variables ``x = (P upper triangle, Y row-major, [gamma^2])``. Every block ``G(x) <= -mI``
    is affine: ``G(x) = G0 + sum_k x_k G_k``; the ``G_k`` are got by evaluating the numpy LMI
    functions at the basis vectors, all vertices at once, so a new set of vertex matrices
    costs one batched evaluation, no cvxpy canonicalization.
    """

    def __init__(self, sizes, fixed_gamma, max_pole, gain_bound, margin):
        m, n, nu, nw, p = sizes
        self.sizes = sizes
        self.fixed = fixed_gamma
        self.max_pole, self.gain_bound, self.margin = max_pole, gain_bound, margin
        iu = np.triu_indices(n)
        self.iu = iu
        npv, nyv = len(iu[0]), nu * n
        nv = npv + nyv + (0 if fixed_gamma else 1)
        self.nv = nv
        # basis: row 0 = zero (constant term), row k+1 = k-th unit variable
        Pb = np.zeros((nv + 1, n, n))
        Yb = np.zeros((nv + 1, nu, n))
        gb = np.zeros(nv + 1)
        for k, (i, j) in enumerate(zip(*iu)):
            Pb[k + 1, i, j] = Pb[k + 1, j, i] = 1.0
        for k in range(nyv):
            Yb[npv + k + 1].flat[k] = 1.0
        if not fixed_gamma:
            gb[nv] = 1.0
        self.Pb, self.Yb, self.gb = Pb[:, None], Yb[:, None], gb[:, None]
        self.Nb, self.Np = n + nw + p, 2 * n
        self.sv_b, self.sv_p = _svec_index(self.Nb), _svec_index(self.Np)
        self.sv_n, self.sv_g = _svec_index(n), _svec_index(nu + n)
        import clarabel

        self._cl = clarabel
        cones = [clarabel.PSDTriangleConeT(n)]
        for _ in range(m):
            cones.append(clarabel.PSDTriangleConeT(self.Nb))
            if np.isfinite(max_pole):
                cones.append(clarabel.PSDTriangleConeT(self.Np))
        if np.isfinite(gain_bound):
            cones += [clarabel.PSDTriangleConeT(nu + n), clarabel.PSDTriangleConeT(n)]
        self.cones = cones
        st = clarabel.DefaultSettings()
        st.verbose = False
        self.settings = st
        q = np.zeros(nv)
        if not fixed_gamma:
            q[-1] = 1.0
        self.q = q
        from scipy import sparse

        self._sparse = sparse
        self.Pobj = sparse.csc_matrix((nv, nv))

    @staticmethod
    def _svec(G, idx):
        r, c, s = idx
        return G[..., r, c] * s

    def data(self, v: Vertices, gamma_sq):
        """Conic ``(A, b)`` for these vertices (``gamma_sq`` used when gamma is fixed)."""
        m, n, nu, nw, p = self.sizes
        g = self.gb if not self.fixed else np.full_like(self.gb, gamma_sq)
        blocks = []  # each (nv+1, m_or_1, L) svec'd
        Pm = np.broadcast_to(-self.Pb, self.Pb.shape)
        blocks.append(self._svec(Pm[:, 0], self.sv_n)[:, None])  # -P <= -m I
        brl = self._svec(_brl_blocks(*v, self.Pb, self.Yb, g), self.sv_b)
        per_vertex = [brl]
        if np.isfinite(self.max_pole):
            per_vertex.append(
                self._svec(_pole_blocks(v.A, v.B2, self.Pb, self.Yb, self.max_pole), self.sv_p)
            )
        # interleave per vertex: (nv+1, m, Lb + Lp) in cone order
        blocks.append(np.concatenate(per_vertex, axis=-1))
        margins = [np.full(len(self.sv_n[0]), 1.0) * self.margin * (self.sv_n[0] == self.sv_n[1])]
        mb = self.margin * (self.sv_b[0] == self.sv_b[1])
        mv = [mb]
        if np.isfinite(self.max_pole):
            mv.append(self.margin * (self.sv_p[0] == self.sv_p[1]))
        margins.append(np.tile(np.concatenate(mv), m))
        if np.isfinite(self.gain_bound):
            gbk = self._svec(_gain_block(self.Pb[:, 0], self.Yb[:, 0], self.gain_bound), self.sv_g)
            eye = np.eye(n)
            onep = self._svec(eye[None] - self.Pb[:, 0], self.sv_n)
            blocks.append(gbk[:, None])
            blocks.append(onep[:, None])
            margins += [np.zeros(gbk.shape[-1]), np.zeros(onep.shape[-1])]
        G = np.concatenate([b.reshape(b.shape[0], -1) for b in blocks], axis=1)  # (nv+1, rows)
        G0 = G[0]
        Gk = G[1:] - G0  # linear part
        b = -G0 - np.concatenate(margins)
        return self._sparse.csc_matrix(Gk.T), b

    def solve(self, v: Vertices, gamma_sq=None) -> _ConicSolution:
        m, n, nu, nw, p = self.sizes
        A, b = self.data(v, gamma_sq)
        try:
            s = self._cl.DefaultSolver(self.Pobj, self.q, A, b, self.cones, self.settings)
            sol = s.solve()
        except Exception as exc:  # clarabel panics surface as generic exceptions
            return _ConicSolution("error", None, None, np.nan, (), str(exc).splitlines()[0])
        raw = str(sol.status)
        x = np.asarray(sol.x)
        z = np.asarray(sol.z)
        almost = "Almost" in raw
        if raw.endswith("Solved") and not almost:
            status = "optimal"
        elif "PrimalInfeasible" in raw:
            status = "inaccurate_infeasible" if almost else "infeasible"
        else:
            status = "inaccurate" if almost else "error"
        binding = self._binding(z, m)
        if status in ("optimal", "inaccurate"):
            P = np.zeros((n, n))
            P[self.iu] = x[: len(self.iu[0])]
            P = P + np.triu(P, 1).T
            npv = len(self.iu[0])
            Y = x[npv : npv + nu * n].reshape(nu, n)
            g = float(gamma_sq) if self.fixed else float(x[-1])
            return _ConicSolution(status, P, Y, g, binding, raw)
        return _ConicSolution(status, None, None, np.nan, binding, raw)

    def _binding(self, z, m, rel=1e-2):
        nP = len(self.sv_n[0])
        per = len(self.sv_b[0]) + (len(self.sv_p[0]) if np.isfinite(self.max_pole) else 0)
        zz = z[nP : nP + m * per].reshape(m, per)
        norms = np.linalg.norm(zz, axis=1)
        top = norms.max(initial=0.0)
        return tuple(np.flatnonzero(norms > rel * top).tolist()) if top > 0 else ()


class FeasibilityChecker:
    """Fast repeated LMI checks for vertex sets of one fixed size (the tuner's inner loop).

    Built once for ``(m, n, nu, nw, p)`` and the settings of :func:`synthesize`; each
    :meth:`check` only evaluates the new vertex matrices into the conic data (numpy, batched
    over vertices) and calls clarabel directly (``backend="direct"``), or re-solves a cvxpy
    problem built once with ``cp.Parameter`` data (``backend="cvxpy"``, DPP). Every answer
    other than infeasible goes through :func:`verify`; a clarabel answer that is inaccurate or
    does not verify is redone by the slow path :func:`synthesize` (CLARABEL then SCS).
    """

    def __init__(
        self,
        template: Vertices,
        *,
        gamma: float | None = None,
        max_pole: float | None = 3000.0,
        gain_bound: float | None = None,
        margin: float = 1e-6,
        backend: str = "direct",
        fallback: bool = True,
    ):
        v = _check_vertices(template)
        _check_solver("CLARABEL")
        self.max_pole, self.gain_bound = _check_settings(gamma, max_pole, gain_bound, margin)
        self.gamma, self.margin, self.sizes, self.fallback = gamma, float(margin), v.sizes, fallback
        if backend not in ("direct", "cvxpy"):
            raise SolverError(
                message("backend", "'direct' or 'cvxpy'", backend, "pass backend='direct'")
            )
        self.backend = backend
        m, n, nu, nw, p = v.sizes
        if backend == "direct":
            self._conic = _Conic(v.sizes, gamma is not None, self.max_pole, self.gain_bound, margin)
        else:
            cp = _cvxpy()
            self._pA = [cp.Parameter((n, n)) for _ in range(m)]
            self._pB1 = [cp.Parameter((n, nw)) for _ in range(m)]
            self._pB2 = [cp.Parameter((n, nu)) for _ in range(m)]
            self._pC1, self._pD2 = cp.Parameter((p, n)), cp.Parameter((p, nu))
            gsq = None if gamma is None else float(gamma) ** 2
            self._prob, self._P, self._Y, self._g, self._brl, self._pole = _cvxpy_problem(
                (self._pA, self._pB1, self._pB2, self._pC1, self._pD2, v.D1),
                n,
                nu,
                nw,
                p,
                gamma_sq=gsq,
                max_pole=self.max_pole,
                gain_bound=self.gain_bound,
                margin=margin,
            )
            self._D1 = v.D1

    def _settings(self):
        return dict(
            gamma=self.gamma,
            max_pole=None if math.isinf(self.max_pole) else self.max_pole,
            gain_bound=None if math.isinf(self.gain_bound) else self.gain_bound,
            margin=self.margin,
        )

    def check(self, vertices: Vertices) -> HinfResult:
        """Feasibility (or min gamma) of the LMIs for ``vertices``; a verified HinfResult."""
        v = _check_vertices(vertices)
        if v.sizes != self.sizes:
            raise ShapeError(
                message(
                    "vertices",
                    f"sizes (m, n, nu, nw, p) = {self.sizes}",
                    v.sizes,
                    "build one FeasibilityChecker per problem size",
                )
            )
        if self.backend == "cvxpy" and not np.array_equal(v.D1, self._D1):
            raise ShapeError(message("D1", "the template's D1", "a different D1", "rebuild"))
        m, n, nu, nw, p = self.sizes
        gsq = None if self.gamma is None else float(self.gamma) ** 2
        if self.backend == "direct":
            sol = self._conic.solve(v, gsq)
            status, P, Y, g, binding = sol.status, sol.P, sol.Y, sol.g, sol.binding
            tag = "CLARABEL(direct)"
        else:
            for i in range(m):
                self._pA[i].value, self._pB1[i].value, self._pB2[i].value = v.A[i], v.B1[i], v.B2[i]
            self._pC1.value, self._pD2.value = v.C1, v.D2
            status, _ = _solve_cvxpy(self._prob, "CLARABEL")
            status = {"optimal": "optimal", "infeasible": "infeasible"}.get(status, "inaccurate")
            P, Y = self._P.value, self._Y.value
            g = (
                gsq
                if gsq is not None
                else (None if self._g.value is None else float(self._g.value))
            )
            binding = _binding_from_duals(self._brl, self._pole, m) if status == "optimal" else ()
            tag = "CLARABEL(cvxpy-param)"
        if status == "infeasible":
            return _nan_result(
                n,
                nu,
                "infeasible",
                tag,
                self.margin,
                binding,
                np.nan,
                self.max_pole,
                self.gain_bound,
                "clarabel primal infeasibility certificate",
            )
        if status == "optimal" and P is not None:
            P = 0.5 * (P + P.T)
            K = Y @ np.linalg.inv(P)
            gam = float(self.gamma) if self.gamma is not None else math.sqrt(max(g, 0.0))
            res = HinfResult(
                K,
                P,
                gam,
                "unverified",
                tag,
                self.margin,
                binding,
                False,
                self.max_pole,
                self.gain_bound,
                "",
            )
            res = _finish(res, v, self.gamma is not None)
            if res.verified:
                return res
        if not self.fallback:
            return _nan_result(
                n,
                nu,
                "unverified",
                tag,
                self.margin,
                binding,
                np.nan,
                self.max_pole,
                self.gain_bound,
                f"fast path: {status}",
            )
        return synthesize(v, solver="CLARABEL", **self._settings())

    def check_many(self, batch: Sequence[Vertices]) -> list[HinfResult]:
        """:meth:`check` for each vertex set of ``batch`` (same sizes); a list of results."""
        return [self.check(v) for v in batch]


# ----------------------------------------------------------------------------------------------
# JSON certificate
# ----------------------------------------------------------------------------------------------


def controller_json(result: HinfResult, vertices: Vertices) -> dict:
    """A plain-JSON certificate: ``K``, ``P``, ``gamma``, ``status``, settings and the vertices.

    Nested lists of floats, so :func:`verify_json` (or any numpy script) can re-check it.
    """
    v = _check_vertices(vertices)

    def lst(a):
        return np.asarray(a, float).tolist()

    return {
        "K": lst(result.K),
        "P": lst(result.P),
        "gamma": float(result.gamma),
        "status": result.status,
        "solver": result.solver,
        "margin": float(result.margin),
        "max_pole": None if math.isinf(result.max_pole) else float(result.max_pole),
        "gain_bound": None if math.isinf(result.gain_bound) else float(result.gain_bound),
        "verified": bool(result.verified),
        "vertices": [
            {
                "A": lst(v.A[i]),
                "B1": lst(v.B1[i]),
                "B2": lst(v.B2[i]),
                "C1": lst(v.C1),
                "D2": lst(v.D2),
                "D1": lst(v.D1),
            }
            for i in range(v.A.shape[0])
        ],
    }


def verify_json(d: dict) -> VerifyReport:
    """Re-check a :func:`controller_json` dict with numpy only (same tests as :func:`verify`)."""
    try:
        verts = d["vertices"]
        A = np.array([x["A"] for x in verts], float)
        B1 = np.array([x["B1"] for x in verts], float)
        B2 = np.array([x["B2"] for x in verts], float)
        C1 = np.array(verts[0]["C1"], float)
        D2 = np.array(verts[0].get("D2", np.zeros((C1.shape[0], B2.shape[2]))), float)
        D1 = np.array(verts[0].get("D1", np.zeros((C1.shape[0], B1.shape[2]))), float)
        K, P, gamma = np.array(d["K"], float), np.array(d["P"], float), float(d["gamma"])
    except (KeyError, TypeError, IndexError) as exc:
        raise ShapeError(
            message("certificate", "a dict from controller_json", repr(exc), "regenerate it")
        ) from exc
    mp = math.inf if d.get("max_pole") is None else float(d["max_pole"])
    gb = math.inf if d.get("gain_bound") is None else float(d["gain_bound"])
    margin = 0.0
    return _verify_arrays(A, B1, B2, C1, D2, D1, K, P, gamma, margin, mp, gb, 1e-9)
