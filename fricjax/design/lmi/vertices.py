"""The polytope of an LMI problem: ``Vertices`` (A_i, B1_i, B2_i, C1_i, D2_i) and its builders
``make_vertices``, ``box_vertices``, ``paper_vertices``.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np

from fricjax.errors import ParameterError, ShapeError, message

__all__ = ["Vertices", "make_vertices", "paper_vertices", "box_vertices"]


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
            message(
                "vertices", "a fricjax.design.lmi.Vertices", type(v).__name__, "use make_vertices"
            )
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
