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
(docs/design.md point 11); implementability is enforced by a pole disk (``|eig(A_i + B2_i K)| <
max_pole``, Chilali-Gahinet region ``[[-r P, A_i P + B2_i Y], [*, -r P]] < 0``) and optionally a
gain bound (``[[k^2 I, Y], [Y^T, P]] >= 0`` with ``P >= I``, which gives ``||K||_2 <= k``).

Everything is numpy / cvxpy in float64. Every returned certificate is re-checked by
:func:`verify` (``numpy.linalg.eigvalsh`` of each LMI, Hamiltonian H-infinity norms, pole radii);
only verified results carry the status ``"optimal"`` or ``"feasible"``. See ``docs/lmi.md``.

Units: time in s, so ``max_pole`` is in rad/s; the state units are whatever the vertex
matrices use (the paper's ``X = (z_hat, e, e_dot)``: rad, rad, rad/s).
"""

from __future__ import annotations

from fricjax.design.lmi.blocks import HinfResult, VerifyReport
from fricjax.design.lmi.certificate import controller_json, verify_json
from fricjax.design.lmi.feasibility import FeasibilityChecker
from fricjax.design.lmi.synthesis import synthesize
from fricjax.design.lmi.verification import hinf_norm, verify
from fricjax.design.lmi.vertices import Vertices, box_vertices, make_vertices, paper_vertices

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
