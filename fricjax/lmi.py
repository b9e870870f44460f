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


def _cvxpy_problem(data, n, nu, nw, p, *, gamma_sq, st: _Settings, K=None):
    """Build the LMI problem; ``data`` entries may be numpy constants or ``cp.Parameter``s.

    ``data = (As, B1s, B2s, C1, D2, D1)`` with ``As`` etc. lists over vertices. ``gamma_sq``:
    ``None`` (minimize ``gamma^2``), a number or a parameter. Returns ``(problem, P, Y, g,
    brl_constraints, pole_constraints)`` (``pole_constraints[i]`` None where vertex ``i`` has
    no disk). Products are parameter @ variable only (DPP). ``K`` given: analysis of that gain,
    ``Y = K P`` (only ``P`` is sought).
    """
    cp = _cvxpy()
    As, B1s, B2s, C1, D2, D1 = data
    margin = st.margin
    P = cp.Variable((n, n), symmetric=True, name="P")
    Y = cp.Variable((nu, n), name="Y") if K is None else np.asarray(K, float) @ P
    g = cp.Variable(name="gamma_sq") if gamma_sq is None else gamma_sq
    cons = [P - margin * np.eye(n) >> 0]
    brl, pole = [], []
    disk = set(st.pole_index(len(As)).tolist())
    r = st.max_pole
    for i, (A, B1, B2) in enumerate(zip(As, B1s, B2s)):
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
        if i in disk:
            R = cp.bmat([[-r * P, M], [M.T, -r * P]])
            pole.append(-R - margin * np.eye(2 * n) >> 0)
        else:
            pole.append(None)
    cons += brl + [c for c in pole if c is not None]
    if st.gain_max is not None:
        c = cp.Variable(name="gain_scale")
        cons.append(cp.bmat([[c * np.eye(nu), Y], [Y.T, P]]) >> 0)
        cons.append(P - c * np.diag(1.0 / st.gain_max**2) >> 0)
    obj = cp.Minimize(g) if gamma_sq is None else cp.Minimize(0)
    return cp.Problem(obj, cons), P, Y, g, brl, pole


def _binding_from_duals(brl, pole, m, rel=1e-4):
    norms = np.zeros(m)
    for cons in (brl, pole):
        for i, c in enumerate(cons):
            dv = None if c is None else c.dual_value
            if dv is not None:
                norms[i] = max(norms[i], float(np.linalg.norm(dv)))
    top = norms.max(initial=0.0)
    return tuple(np.flatnonzero(norms > rel * top).tolist()) if top > 0 else ()


def synthesize(
    vertices: Vertices,
    *,
    gamma: float | None = None,
    max_pole: float | None = 3000.0,
    gain_bound=None,
    margin: float = 1e-6,
    solver: str = "CLARABEL",
    pole_vertices=None,
    K=None,
) -> HinfResult:
    """Polytopic H-infinity state feedback ``u = K x`` by LMIs (cvxpy, built and solved cold).

    ``gamma=None``: minimize ``gamma^2`` subject to the bounded-real LMI at every vertex (module
    docstring); ``gamma`` given: feasibility at that level. All LMIs are imposed ``<=
    -margin I`` and ``P >= margin I``. ``max_pole`` (rad/s, ``None`` = no disk): every
    closed-loop pole of the vertices ``pole_vertices`` (default all) in ``|s| < max_pole``.
    ``gain_bound``: a scalar ``k`` (``||K||_2 <= k``) or per-state scales ``(n,)``
    (``||K diag(1/gain_bound)||_2 <= 1``), by ``[[c I, Y], [Y^T, P]] >= 0`` and ``P >=
    c diag(gain_bound^-2)`` with a free scalar ``c`` (sufficient, conservative). ``solver``
    is tried first, then the other of CLARABEL / SCS (SCS with eps 1e-9) when it fails, is
    inaccurate or its point does not verify. ``K (nu, n)`` given: analysis of that gain
    (find ``P`` only, ``Y = K P``).
    Returns :class:`HinfResult`; its status is ``"optimal"``/``"feasible"`` only if
    :func:`verify` passed.
    """
    v = _check_vertices(vertices)
    solver = _check_solver(solver)
    m, n, nu, nw, p = v.sizes
    st = _check_settings(gamma, max_pole, gain_bound, margin, pole_vertices, m, n)
    return _synthesize(v, st, solver, _check_K(K, nu, n))


def _check_K(K, nu, n):
    if K is None:
        return None
    K = _finite_array("K", K, (1, 2))
    if K.size != nu * n:
        raise ShapeError(
            message("K", f"shape ({nu}, {n})", f"shape {K.shape}", "one gain row per input")
        )
    return K.reshape(nu, n)


def _synthesize(v: Vertices, st: _Settings, solver: str, K=None) -> HinfResult:
    m, n, nu, nw, p = v.sizes
    data = (list(v.A), list(v.B1), list(v.B2), v.C1, v.D2, v.D1)
    gsq = None if st.gamma is None else st.gamma**2
    order = [solver] + [s for s in _SOLVERS if s != solver and s in _cvxpy().installed_solvers()]
    notes, infeasible_by, last = [], None, None
    for s in order:
        prob, P, Y, g, brl, pole = _cvxpy_problem(data, n, nu, nw, p, gamma_sq=gsq, st=st, K=K)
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
        Kv = Y.value @ np.linalg.inv(Pv) if K is None else K
        gam = st.gamma if st.gamma is not None else math.sqrt(max(float(g.value), 0.0))
        res = _result(
            Kv,
            Pv,
            gam,
            "unverified",
            s,
            st,
            _binding_from_duals(brl, pole, m),
            False,
            "; ".join(notes),
        )
        res = _finish(res, v, st)
        if res.verified:
            return res
        last = res
    if infeasible_by is not None:
        return _infeasible_result(v, st, infeasible_by, notes, K)
    if last is not None:
        return last
    return _nan_result(n, nu, "solver_error", order[-1], st, (), np.nan, "; ".join(notes))


def _finish(res: HinfResult, v: Vertices, st: _Settings, hinf: bool = True) -> HinfResult:
    """Verify ``res``; set status/verified; for a fixed gamma report near-active vertices.

    With a fixed gamma the interior-point answer is central and every dual is ~0, so
    "binding" means primal near-activity instead: LMI maximum eigenvalue above ``-10 margin``.
    """
    rep = _verify_arrays(*v, res.K, res.P, res.gamma, 0.0, st, 1e-9, hinf=hinf)
    if not rep.ok:
        info = (res.info + " | verify: " + "; ".join(rep.reasons)).strip(" |")
        return res._replace(status="unverified", verified=False, info=info)
    binding = res.binding
    fixed = st.gamma is not None
    if fixed:
        near = np.maximum(rep.lmi_max_eig, rep.pole_lmi_max_eig)
        binding = tuple(np.flatnonzero(near > -10 * res.margin).tolist())
    status = "feasible" if fixed else "optimal"
    return res._replace(status=status, verified=True, binding=binding)


def _infeasible_result(v, st: _Settings, solver, notes, K=None):
    """Status "infeasible" with binding vertices from a dual certificate, best gamma if any."""
    m, n, nu, nw, p = v.sizes
    gsq = None if st.gamma is None else st.gamma**2
    binding = _alone_infeasible(v, st, gsq, K)
    how = "infeasible alone"
    if not binding:  # only jointly infeasible: the vertices carrying the dual certificate
        sol = _Conic(v.sizes, st, K).solve(v, gsq)
        binding = sol.binding if sol.status == "infeasible" else ()
        how = "in the dual certificate"
    best = np.nan
    if st.gamma is not None:  # report the best level this polytope admits, if it admits one
        free = _synthesize(v, st._replace(gamma=None), solver, K)
        if free.verified:
            best = free.gamma
    info = "; ".join(notes) + f" | vertices {how}: {list(binding)}"
    return _nan_result(n, nu, "infeasible", solver, st, binding, best, info)


def _alone_infeasible(v, st: _Settings, gamma_sq, K=None) -> tuple:
    """Indices of vertices whose LMIs are infeasible on their own (one tiny solve each)."""
    m = v.sizes[0]
    disk = set(st.pole_index(m).tolist())
    out = []
    for i in range(m):
        vi = Vertices(v.A[i : i + 1], v.B1[i : i + 1], v.B2[i : i + 1], v.C1, v.D2, v.D1)
        sti = st._replace(pole_vertices=(0,) if i in disk else ())
        if _Conic((1,) + v.sizes[1:], sti, K).solve(vi, gamma_sq).status in (
            "infeasible",
            "inaccurate_infeasible",
        ):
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


def _basis(n, nu, fixed_gamma, K=None, gain=False):
    """Basis of the decision variables, evaluated as ``(P, Y, g)`` stacks with a leading axis
    ``nv + 1`` (row 0 = all zero: the constant term; row k + 1 = unit variable k).

    Synthesis: ``x = (P upper triangle, Y row-major, [gamma^2])``. Analysis of a given ``K``
    (``K`` not None): ``x = (P upper triangle, [gamma^2])`` with ``Y = K P``. ``gain``: the
    scale ``c`` of the gain-bound LMIs comes before ``gamma^2``. Returns ``(iu, nv, Pb, Yb,
    gb, cb)``.
    """
    iu = np.triu_indices(n)
    npv = len(iu[0])
    nyv = 0 if K is not None else nu * n
    nv = npv + nyv + (1 if gain else 0) + (0 if fixed_gamma else 1)
    Pb = np.zeros((nv + 1, n, n))
    cb = np.zeros(nv + 1)
    Yb = np.zeros((nv + 1, nu, n))
    gb = np.zeros(nv + 1)
    for k, (i, j) in enumerate(zip(*iu)):
        Pb[k + 1, i, j] = Pb[k + 1, j, i] = 1.0
    if K is None:
        for k in range(nyv):
            Yb[npv + k + 1].flat[k] = 1.0
    else:
        Yb = np.asarray(K, float).reshape(nu, n) @ Pb
    if gain:
        cb[npv + nyv + 1] = 1.0
    if not fixed_gamma:
        gb[nv] = 1.0
    return iu, nv, Pb, Yb, gb, cb


def _unpack(x, iu, n, nu, K=None):
    """``(P, Y)`` from a variable vector of :func:`_basis`."""
    P = np.zeros((n, n))
    P[iu] = x[: len(iu[0])]
    P = P + np.triu(P, 1).T
    if K is None:
        npv = len(iu[0])
        Y = np.asarray(x[npv : npv + nu * n]).reshape(nu, n)
    else:
        Y = np.asarray(K, float).reshape(nu, n) @ P
    return P, Y


def _lmi_groups(v: Vertices, st: _Settings, basis, gamma_sq, p_cap=None):
    """Every LMI as ``(kind, G, margin)``, ``G (nv + 1, nb, N, N)`` evaluated at the basis.

    Each block must satisfy ``G(x) <= -margin I`` with ``G(x) = G[0] + sum_k x_k (G[k+1] -
    G[0])``: affine, so the basis evaluation gives the exact conic data, batched over vertices.
    Kinds: ``"P"`` (``-P``), ``"brl"`` (one per vertex), ``"pole"`` (the disk's vertices),
    ``"gain1"``, ``"gain2"`` (non-strict, margin 0).
    """
    iu, nv, Pb, Yb, gb, cb = basis
    P4, Y4 = Pb[:, None], Yb[:, None]
    g = gb[:, None] if gamma_sq is None else np.full((nv + 1, 1), float(gamma_sq))
    out = [("P", -P4, st.margin), ("brl", _brl_blocks(*v, P4, Y4, g), st.margin)]
    pidx = st.pole_index(v.sizes[0])
    if pidx.size:
        out.append(("pole", _pole_blocks(v.A[pidx], v.B2[pidx], P4, Y4, st.max_pole), st.margin))
    if st.gain_max is not None:
        g1, g2 = _gain_blocks(P4, Y4, st.gain_max, cb[:, None])
        out += [("gain1", g1, 0.0), ("gain2", g2, 0.0)]
    if p_cap is not None:  # fast path only: P <= p_cap I keeps the barrier's P well scaled
        out.append(("cap", P4 - p_cap * np.eye(P4.shape[-1]), 0.0))
    return out


class _ConicSolution(NamedTuple):
    status: str  # "optimal", "infeasible", "inaccurate", "error"
    P: np.ndarray
    Y: np.ndarray
    g: float
    binding: tuple
    raw: str


class _Conic:
    """The LMI problem as ``min q^T x  s.t.  A x + s = b, s in PSD cones`` for clarabel.

    Variables of :func:`_basis`. Every block ``G(x) <= -mI`` is affine; its coefficient
    matrices are got by evaluating the numpy LMI functions at the basis vectors, all vertices
    at once (:func:`_lmi_groups`), so new vertex matrices cost one batched evaluation, no
    cvxpy canonicalization.
    """

    def __init__(self, sizes, st: _Settings, K=None):
        import clarabel
        from scipy import sparse

        m, n, nu, nw, p = sizes
        self.sizes, self.st = sizes, st
        self.fixed = st.gamma is not None
        self.K = K
        self.basis = _basis(n, nu, self.fixed, K, st.gain_max is not None)
        self.nv = self.basis[1]
        self._cl, self._sparse = clarabel, sparse
        st_ = clarabel.DefaultSettings()
        st_.verbose = False
        self.settings = st_
        q = np.zeros(self.nv)
        if not self.fixed:
            q[-1] = 1.0
        self.q = q
        self.Pobj = sparse.csc_matrix((self.nv, self.nv))
        self._svec_cache = {}

    def _sv(self, N):
        if N not in self._svec_cache:
            self._svec_cache[N] = _svec_index(N)
        return self._svec_cache[N]

    def data(self, v: Vertices, gamma_sq):
        """Conic ``(A, b, cones, layout)`` for these vertices (``gamma_sq`` when fixed)."""
        groups = _lmi_groups(v, self.st, self.basis, None if not self.fixed else gamma_sq)
        cols, margins, cones, layout = [], [], [], []
        row = 0
        for kind, G, marg in groups:
            nb, N = G.shape[1], G.shape[-1]
            r, c, s = self._sv(N)
            sv = G[..., r, c] * s  # (nv+1, nb, L)
            cols.append(sv.reshape(sv.shape[0], -1))
            margins.append(np.tile(marg * (r == c), nb))
            cones += [self._cl.PSDTriangleConeT(N)] * nb
            layout.append((kind, row, nb, len(r)))
            row += nb * len(r)
        Gs = np.concatenate(cols, axis=1)
        G0 = Gs[0]
        Gk = Gs[1:] - G0
        b = -G0 - np.concatenate(margins)
        return self._sparse.csc_matrix(Gk.T), b, cones, layout

    def solve(self, v: Vertices, gamma_sq=None) -> _ConicSolution:
        m, n, nu, nw, p = self.sizes
        A, b, cones, layout = self.data(v, gamma_sq)
        try:
            s = self._cl.DefaultSolver(self.Pobj, self.q, A, b, cones, self.settings)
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
        binding = self._binding(z, layout, m)
        if status in ("optimal", "inaccurate"):
            P, Y = _unpack(x, self.basis[0], n, nu, self.K)
            g = float(gamma_sq) if self.fixed else float(x[-1])
            return _ConicSolution(status, P, Y, g, binding, raw)
        return _ConicSolution(status, None, None, np.nan, binding, raw)

    def _binding(self, z, layout, m, rel=1e-2):
        norms = np.zeros(m)
        pidx = self.st.pole_index(m)
        for kind, row, nb, L in layout:
            if kind not in ("brl", "pole"):
                continue
            seg = np.linalg.norm(z[row : row + nb * L].reshape(nb, L), axis=1)
            idx = np.arange(m) if kind == "brl" else pidx
            norms[idx] = np.maximum(norms[idx], seg)
        top = norms.max(initial=0.0)
        return tuple(np.flatnonzero(norms > rel * top).tolist()) if top > 0 else ()


class _Phase1(NamedTuple):
    status: str  # "feasible" or "undecided"
    x: np.ndarray  # last iterate (the strictly feasible point when "feasible")
    s: float  # its shift: max eig of every block F_b(x) < s
    lower: float  # lower bound on the optimal shift (-inf if none)
    newton: int  # Newton steps taken
    dual: np.ndarray | None  # reserved (None)


def _phase1(F0, Gk, x0, *, mu=20.0, max_newton=60, gap_tol=1e-10) -> _Phase1:
    """Phase-I barrier method for ``exists x: F_b(x) = F0_b + sum_k x_k Gk_kb < 0`` (all b).

    Solves ``min s s.t. F_b(x) <= s I`` by the primal log-det barrier (Boyd & Vandenberghe
    11.3, 11.6): ``f_t(x, s) = t s - sum_b log det(s I - F_b(x))``, damped Newton with
    backtracking, ``t <- mu t`` after each centering. Stops as soon as ``s < 0`` (a strictly
    feasible point: ``F_b(x) < s I < 0``, beyond float64 resolution). Every other outcome
    (``max_newton`` steps, the central-path bound ``s - (nu + sqrt(nu)) / t > 0``, the optimum
    within ``gap_tol`` of 0) is "undecided": it never claims infeasibility (the caller asks
    clarabel). ``F0 (nb, N, N)``, ``Gk (nv, nb, N, N)`` symmetric; numpy only.
    """
    nv = Gk.shape[0]
    nb, N = F0.shape[0], F0.shape[-1]
    nu_b = float(nb * N)
    eye = np.eye(N)
    Gf = Gk.reshape(nv, -1)

    def F(x):
        return F0 + (x @ Gf).reshape(nb, N, N)

    x = np.asarray(x0, float).copy()
    lmax = float(np.linalg.eigvalsh(F(x))[:, -1].max())
    if lmax < 0:
        return _Phase1("feasible", x, lmax, -np.inf, 0, None)
    s = lmax + max(0.1 * abs(lmax), 1e-9)
    t = nu_b / max(s, 1e-12)
    z = np.append(x, s)

    def logdet(S):
        try:
            L = np.linalg.cholesky(S)
        except np.linalg.LinAlgError:
            return None
        return 2.0 * float(np.sum(np.log(np.diagonal(L, axis1=-2, axis2=-1))))

    def S_of(z):
        return z[-1] * eye - F(z[:-1])

    S = S_of(z)
    ld = logdet(S)
    steps = 0
    lower = -np.inf
    centred = False
    while steps < max_newton:
        # centering at t
        while True:
            W = np.linalg.inv(S)
            M = np.empty((nv + 1, nb, N, N))
            M[:nv] = -(W[None] @ Gk)  # W dS/dx_k, dS/dx_k = -G_k
            M[nv] = W  # W dS/ds
            Mf = M.reshape(nv + 1, -1)
            H = Mf @ np.swapaxes(M, -1, -2).reshape(nv + 1, -1).T
            grad = -np.trace(M, axis1=-2, axis2=-1).sum(axis=1)
            grad[-1] += t
            d = 1.0 / np.sqrt(np.maximum(np.diag(H), 1e-300))  # Jacobi scaling
            try:
                dz = -d * np.linalg.solve(H * d[:, None] * d[None, :], d * grad)
            except np.linalg.LinAlgError:
                return _Phase1("undecided", z[:-1], float(z[-1]), lower, steps, None)
            lam2 = float(-grad @ dz)
            steps += 1
            f0 = t * z[-1] - ld
            a = 1.0
            while a > 1e-12:
                zn = z + a * dz
                Sn = S_of(zn)
                ldn = logdet(Sn)
                if ldn is not None and t * zn[-1] - ldn <= f0 - 0.25 * a * lam2:
                    break
                a *= 0.5
            else:
                return _Phase1("undecided", z[:-1], float(z[-1]), lower, steps, None)
            z, S, ld = zn, Sn, ldn
            # strictly feasible beyond what a re-check in float64 can resolve
            if z[-1] < -1e3 * N * _EPS * float(np.max(np.abs(S))):
                return _Phase1("feasible", z[:-1], float(z[-1]), lower, steps, None)
            centred = lam2 < 1e-8
            if centred or steps >= max_newton:
                break
        if not centred:
            break
        gap = (nu_b + math.sqrt(nu_b)) / t
        # central-path bound s* >= s - gap: reported, but not trusted as an infeasibility
        # certificate (on the badly scaled loop models it was wrong when the centring test
        # passed on an inexact Newton step), so the caller hands such cases to clarabel
        lower = max(lower, float(z[-1]) - gap)
        if lower > 0:
            return _Phase1("undecided", z[:-1], float(z[-1]), lower, steps, None)
        if gap < gap_tol * max(1.0, abs(float(z[-1]))):
            break
        t *= mu
    return _Phase1("undecided", z[:-1], float(z[-1]), lower, steps, None)


#: The fast path looks for ``P <= P_CAP_OVER_MARGIN * margin * I`` (with ``P >= margin I``:
#: condition number <= 1e12), so that ``K = Y P^-1`` re-checks in float64; an infeasible answer
#: whose certificate leans on that cap is undecided and goes to the slow path.
P_CAP_OVER_MARGIN = 1e12


class _Barrier:
    """Fast fixed-gamma feasibility: the LMI data of :func:`_lmi_groups` padded into one stack
    ``(nb, N, N)`` (padding: a constant ``-1`` on the diagonal, inactive since every shift
    ``s`` of interest is > -1) and :func:`_phase1`. Synthesis (``K=None``: find ``P, Y``) or
    analysis of a given ``K`` (find ``P``). The last point found is the next start (a tuner's
    candidates are close to each other, so it is often feasible already: zero Newton steps).
    """

    def __init__(self, sizes, st: _Settings):
        self.sizes, self.st = sizes, st
        self.p_cap = P_CAP_OVER_MARGIN * st.margin
        self._last = {}

    def data(self, v: Vertices, K=None):
        m, n, nu, nw, p = self.sizes
        basis = _basis(n, nu, True, K, self.st.gain_max is not None)
        groups = _lmi_groups(v, self.st, basis, self.st.gamma**2, self.p_cap)
        N = max(G.shape[-1] for _, G, _ in groups)
        nb = sum(G.shape[1] for _, G, _ in groups)
        F0 = np.zeros((nb, N, N))
        Gk = np.zeros((basis[1], nb, N, N))
        self.vertex_of_block = np.full(nb, -1)
        pidx = self.st.pole_index(m)
        row = 0
        for kind, G, marg in groups:
            k, Nb = G.shape[1], G.shape[-1]
            F0[row : row + k, :Nb, :Nb] = G[0] + marg * np.eye(Nb)  # F = G + margin I < s I
            Gk[:, row : row + k, :Nb, :Nb] = G[1:] - G[0]
            if Nb < N:
                F0[row : row + k, Nb:, Nb:] = -np.eye(N - Nb)
            if kind in ("brl", "pole"):
                self.vertex_of_block[row : row + k] = np.arange(m) if kind == "brl" else pidx
            if kind == "cap":
                self.vertex_of_block[row : row + k] = -2
            row += k
        return basis, F0, Gk

    def remember(self, P, K, analysis: bool):
        """Start the next run from the certificate ``(P, Y = K P)``."""
        iu = np.triu_indices(self.sizes[1])
        x = P[iu] if analysis else np.concatenate([P[iu], (K @ P).ravel()])
        if self.st.gain_max is not None:  # c between lambda_max(K P K^T) and P's floor
            lo = float(np.linalg.eigvalsh(K @ P @ K.T)[-1])
            d = 1.0 / np.asarray(self.st.gain_max)
            hi = float(np.linalg.eigvalsh(P / np.outer(d, d))[0])
            x = np.append(x, math.sqrt(lo * hi) if 0 < lo <= hi else lo)
        self._last["analysis" if analysis else "synthesis"] = x

    def solve(self, v: Vertices, K=None):
        m, n, nu, nw, p = self.sizes
        basis, F0, Gk = self.data(v, K)
        key = "analysis" if K is not None else "synthesis"
        x0 = self._last.get(key)
        if x0 is None:
            P0 = np.eye(n)
            x0 = np.concatenate([P0[basis[0]], np.zeros(basis[1] - len(basis[0][0]))])
            if self.st.gain_max is not None:
                x0[-1] = 1.0  # c
        sol = _phase1(F0, Gk, x0)
        if sol.status == "feasible":
            self._last[key] = sol.x
        P, Y = _unpack(sol.x, basis[0], n, nu, K)
        return sol, P, Y


class FeasibilityChecker:
    """Fast repeated LMI checks for vertex sets of one fixed size (the tuner's inner loop).

    Built once for ``(m, n, nu, nw, p)`` and the settings of :func:`synthesize`. Backends:

    * ``"barrier"`` (default when ``gamma`` is given): the conic data are the numpy LMI
      functions evaluated at the basis vectors (batched over vertices, ~1 ms), solved by a
      dedicated phase-I log-det barrier method (:func:`_phase1`, ~10 unknowns) that stops at
      the first strictly feasible point and starts from the last point found;
    * ``"direct"`` (default when ``gamma`` is None, i.e. minimizing gamma): the same data
      handed to clarabel directly;
    * ``"cvxpy"``: a DPP cvxpy problem built once with ``cp.Parameter`` vertex data.

    :meth:`check` ``(vertices, K=None)``: with ``K`` the analysis of that gain (find ``P``
    only: a candidate's own gains), otherwise synthesis (find ``P`` and ``Y``). Every feasible
    answer is re-checked by ``eigvalsh`` of every LMI at the returned point (``full_verify=True``
    adds the Hamiltonian H-infinity norms of :func:`verify`); a barrier answer that is
    undecided (optimum within 1e-10 of the boundary) or fails the check, and a clarabel answer
    that is inaccurate or fails it, is redone by the slow path :func:`synthesize` (CLARABEL then
    SCS) when ``fallback``.
    """

    def __init__(
        self,
        template: Vertices,
        *,
        gamma: float | None = None,
        max_pole: float | None = 3000.0,
        gain_bound=None,
        margin: float = 1e-6,
        backend: str = "auto",
        fallback: bool = True,
        pole_vertices=None,
        full_verify: bool = False,
    ):
        v = _check_vertices(template)
        _check_solver("CLARABEL")
        m, n, nu, nw, p = v.sizes
        self.st = _check_settings(gamma, max_pole, gain_bound, margin, pole_vertices, m, n)
        self.max_pole, self.gain_bound = self.st.max_pole, self.st.gain_bound
        self.gamma, self.margin, self.sizes, self.fallback = gamma, float(margin), v.sizes, fallback
        self.full_verify = bool(full_verify)
        if backend == "auto":
            backend = "direct"
        if backend not in ("barrier", "direct", "cvxpy"):
            raise SolverError(
                message("backend", "'auto', 'barrier', 'direct' or 'cvxpy'", backend, "pass 'auto'")
            )
        if backend == "barrier" and gamma is None:
            raise SolverError(
                message(
                    "backend",
                    "'direct' or 'cvxpy' when minimizing gamma",
                    "'barrier' with gamma=None",
                    "give gamma for the barrier (feasibility) backend",
                )
            )
        self.backend = backend
        self._conics = {}
        if backend == "barrier":
            self._barrier = _Barrier(v.sizes, self.st)
        elif backend == "cvxpy":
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
                st=self.st,
            )
            self._D1 = v.D1

    def _conic(self, K):
        key = None if K is None else K.tobytes()
        if key not in self._conics:
            if len(self._conics) > 8:
                self._conics.clear()
            self._conics[key] = _Conic(self.sizes, self.st, K)
        return self._conics[key]

    def check(self, vertices: Vertices, K=None) -> HinfResult:
        """Feasibility (or min gamma) of the LMIs for ``vertices``; a verified HinfResult.

        ``K (nu, n)``: certify that gain (analysis, find ``P``); None: synthesize ``K``.
        """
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
        m, n, nu, nw, p = self.sizes
        K = _check_K(K, nu, n)
        if self.backend == "cvxpy" and K is not None:
            raise SolverError(
                message("K", "None with backend='cvxpy'", "a gain", "use backend='auto'")
            )
        if self.backend == "cvxpy" and not np.array_equal(v.D1, self._D1):
            raise ShapeError(message("D1", "the template's D1", "a different D1", "rebuild"))
        st = self.st
        gsq = None if self.gamma is None else float(self.gamma) ** 2
        info = ""
        if self.backend == "barrier":
            sol, P, Y = self._barrier.solve(v, K)
            tag = "barrier"
            info = f"barrier: {sol.status} after {sol.newton} Newton steps"
            status, g, binding = sol.status, gsq, ()
            if sol.status == "feasible":
                status = "optimal"
        elif self.backend == "direct":
            sol = self._conic(K).solve(v, gsq)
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
            why = info or "clarabel primal infeasibility certificate"
            return _nan_result(n, nu, "infeasible", tag, st, binding, np.nan, why)
        if status == "optimal" and P is not None:
            P = 0.5 * (P + P.T)
            Kr = Y @ np.linalg.inv(P) if K is None else K
            gam = float(self.gamma) if self.gamma is not None else math.sqrt(max(g, 0.0))
            res = _result(Kr, P, gam, "unverified", tag, st, binding, False, info)
            res = _finish(res, v, st, hinf=self.full_verify)
            if res.verified:
                return res
        if not self.fallback:
            return _nan_result(
                n, nu, "unverified", tag, st, binding, np.nan, f"fast path: {status}"
            )
        res = _synthesize(v, st, "CLARABEL", K)
        if self.backend == "barrier" and res.verified:  # the next barrier run starts here
            self._barrier.remember(res.P, res.K, K is not None)
        return res

    def check_many(self, batch: Sequence[Vertices], K=None) -> list[HinfResult]:
        """:meth:`check` for each vertex set of ``batch`` (same sizes), in order, each
        starting from the previous certificate; ``K`` None, one ``(nu, n)`` gain for all, or a
        sequence of gains (one per vertex set). A list of results."""
        if K is None or np.ndim(K) <= 2 and not isinstance(K, (list, tuple)):
            Ks = [K] * len(batch)
        else:
            Ks = list(K)
            if len(Ks) != len(batch):
                raise ShapeError(
                    message("K", f"{len(batch)} gains (one per vertex set)", len(Ks), "match them")
                )
        return [self.check(v, k) for v, k in zip(batch, Ks)]


# ----------------------------------------------------------------------------------------------
# JSON certificate
# ----------------------------------------------------------------------------------------------


def controller_json(result: HinfResult, vertices: Vertices) -> dict:
    """A plain-JSON certificate: ``K``, ``P``, ``gamma``, ``status``, settings and the vertices.

    Nested lists of floats, so :func:`verify_json` (or any numpy script) can re-check it.
    ``max_pole`` is the disk radius when the disk applies to every vertex (else null, and
    ``pole_disk = {"radius", "vertices"}`` names the vertices that carry it); ``gain_bound`` a
    scalar ``||K||_2`` bound (or null), ``gain_max`` the per-state scales of the ellipsoidal
    bound ``||K diag(1/gain_max)||_2 <= 1`` (or null).
    """
    v = _check_vertices(vertices)

    def lst(a):
        return np.asarray(a, float).tolist()

    finite_mp = math.isfinite(result.max_pole)
    return {
        "K": lst(result.K),
        "P": lst(result.P),
        "gamma": float(result.gamma),
        "status": result.status,
        "solver": result.solver,
        "margin": float(result.margin),
        "max_pole": float(result.max_pole) if finite_mp and result.pole_vertices is None else None,
        "pole_disk": (
            {"radius": float(result.max_pole), "vertices": list(result.pole_vertices)}
            if finite_mp and result.pole_vertices is not None
            else None
        ),
        "gain_bound": None if math.isinf(result.gain_bound) else float(result.gain_bound),
        "gain_max": None if result.gain_max is None else [float(x) for x in result.gain_max],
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
        n = A.shape[1]
        mp, pv = math.inf, None
        if d.get("max_pole") is not None:
            mp = float(d["max_pole"])
        elif d.get("pole_disk") is not None:
            mp = float(d["pole_disk"]["radius"])
            pv = tuple(int(i) for i in d["pole_disk"]["vertices"])
        gb = math.inf if d.get("gain_bound") is None else float(d["gain_bound"])
        gmax = None
        if d.get("gain_max") is not None:
            gmax = np.array(d["gain_max"], float)
        elif math.isfinite(gb):
            gmax = np.full(n, gb)
    except (KeyError, TypeError, IndexError, ValueError) as exc:
        raise ShapeError(
            message("certificate", "a dict from controller_json", repr(exc), "regenerate it")
        ) from exc
    st = _Settings(gamma, mp, pv, gb, gmax, float(d.get("margin", 1e-6)))
    return _verify_arrays(A, B1, B2, C1, D2, D1, K, P, gamma, 0.0, st, 1e-9)
