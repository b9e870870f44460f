"""The linear model of the precompensated loop that :func:`fricjax.controllers.proposed` runs.

Derivation (docs/lmi_model.md). Regulation form (``q_ref = 0``, so ``e = q``, ``v = e_dot``), a
rigid joint of inertia ``J`` without drive limits, exact sensing, continuous time, and the
memberships frozen at node ``i`` (the local model "if v is v_i"). With ``u = tau*`` and the
:class:`fricjax.controllers.Reading` signs ``(s_z, s_l, s_k)``, the controller code computes

    z_hat' = alpha_i z_hat + s_k kappa_i e + e_dot + s_l l_i u                 (eq. 10)
    tau    = lambda u + F_hat = 2 lambda u + s_k kappa'_i e + sigma0 z_hat + d0 e_dot  (eq. 11)
    u      = K X,   X = (z_hat, e, e_dot),   K = (s_z k_z, -k_p, -k_d)          (eq. 12)

and the joint is ``J e_ddot = tau - F + delta``. The compensation mismatch of the paper is the
friction the compensator misses: ``F = (sigma0 + dsigma0) z_hat + (d0 + dd0) e_dot``, so

    e_ddot = (2 lambda u + s_k kappa'_i e - dsigma0 z_hat - dd0 e_dot + delta) / J.

Hence, per node ``i`` and mismatch ``(dsigma0, dd0)``:

    A_i  = [[alpha_i,      s_k kappa_i,    1       ],
            [0,            0,              1       ],
            [-dsigma0/J,   s_k kappa'_i/J, -dd0/J  ]]
    B1   = [0, 0, 1/J]^T  (torque disturbance delta),   B2_i = [s_l l_i, 0, 2 lambda/J]^T,
    C1   = [0, 1, 0]  (performance output: the position error).

This is the paper's vertex form (below eq. 11) up to the signs of the chosen reading, the factor
2 lambda (``F_hat`` contains ``lambda tau*`` and ``tau`` adds another) and the normalization by
``J`` of the last row; the paper's ``B1 = (1, 0, 1)`` also drives the observer, ours is the
torque disturbance of eq. 1 (``observer_disturbance=True`` adds the paper's observer channel).
The vertices are every node times every corner of the box ``|dsigma0| <= ds, |dd0| <= dd``.

:func:`loop_rhs` evaluates the right-hand side with the controller's own code
(:func:`fricjax.controllers.observer_terms`), so ``jax.jacfwd(loop_rhs)`` *is* the model of the
code; tests check it equals ``A_i + B2_i K`` at every vertex.

:func:`fuzzy_plant_matrix` is the 4-state model with the friction's own state (the plant's
friction is the fuzzy model with ``sigma0 + dsigma0``, ``d0 + dd0``): used to test which readings
of the printed equations are stable.
"""

from __future__ import annotations

import itertools

import jax
import jax.numpy as jnp
import numpy as np

from fricjax.controllers.fuzzy_observer import READINGS, ProposedGains, Reading, observer_terms
from fricjax.design.lmi import box_vertices
from fricjax.errors import ParameterError, message


def _reading(reading) -> Reading:
    if isinstance(reading, Reading):
        return reading
    if reading not in READINGS:
        raise ParameterError(
            message("reading", f"one of {sorted(READINGS)}", reading, "pass e.g. 'consistent'")
        )
    return READINGS[reading]


def state_feedback_gain(gains: ProposedGains, reading="consistent") -> np.ndarray:
    """``K (1, 3)`` with ``tau* = K X``, ``X = (z_hat, e, e_dot)``: ``(s_z k_z, -k_p, -k_d)``."""
    rd = _reading(reading)
    return np.array([[rd.s_z * float(gains.k_z), -float(gains.k_p), -float(gains.k_d)]])


def gains_from_state_feedback(gains: ProposedGains, K, reading="consistent") -> ProposedGains:
    """The inverse of :func:`state_feedback_gain`: ``k_z, k_p, k_d`` from ``K (1, 3)``."""
    rd = _reading(reading)
    K = np.asarray(K, dtype=float).reshape(-1)
    if K.shape != (3,) or not np.all(np.isfinite(K)):
        raise ParameterError(
            message(
                "K",
                "3 finite gains (z_hat, e, e_dot)",
                K.tolist(),
                "pass the K of a verified synthesis",
            )
        )
    return gains._replace(k_z=float(K[0] / rd.s_z), k_p=float(-K[1]), k_d=float(-K[2]))


def loop_rhs(
    x,
    gains: ProposedGains,
    inertia,
    node_velocity,
    dsigma0=0.0,
    dd0=0.0,
    reading="consistent",
    delta=0.0,
    friction="estimate",
):
    """Right-hand side ``(z_hat', e', e_dot')`` of the loop (module docstring), shape ``(3,)``.

    ``x = (z_hat, e, e_dot)``; memberships frozen at ``node_velocity``; the controller part is
    :func:`fricjax.controllers.observer_terms`, the code the simulated controller runs.
    """
    rd = _reading(reading)
    z_hat, e, e_dot = x[0], x[1], x[2]
    v = e_dot  # regulation: the measured velocity is the error's rate
    _, a, b, _, _, tau = observer_terms(gains, rd, z_hat, e, e_dot, v, v_sched=node_velocity)
    fz = gains.fuzzy
    if _friction_model(friction) == "estimate":
        force = (fz.sigma0 + dsigma0) * z_hat + (fz.d0 + dd0) * v
    else:  # exogenous: the joint's friction level is part of delta, its slope d0 + dd0
        force = dsigma0 * z_hat + (fz.d0 + dd0) * v
    return jnp.stack([a * z_hat + b, e_dot, (tau - force + delta) / inertia])


def _friction_model(friction) -> str:
    if friction not in ("estimate", "exogenous"):
        raise ParameterError(
            message("friction", "'estimate' or 'exogenous'", friction, "see docs/lmi_model.md")
        )
    return friction


def local_matrices(
    gains: ProposedGains,
    inertia,
    i: int,
    dsigma0=0.0,
    dd0=0.0,
    reading="consistent",
    observer_disturbance=False,
    friction="estimate",
):
    """``(A_i, B1, B2_i)`` of node ``i`` at one mismatch corner (numpy, module docstring)."""
    rd = _reading(reading)
    fz = gains.fuzzy
    alpha = float(np.asarray(fz.alpha)[i])
    kap = float(np.asarray(gains.kappa)[i])
    kapp = float(np.asarray(gains.kappa_prime)[i])
    l = float(np.asarray(gains.l)[i])
    J = float(inertia)
    # "estimate": the compensator's sigma0 z_hat cancels the friction up to -dsigma0 z_hat;
    # "exogenous": nothing cancels it, the torque sigma0 z_hat acts (with mismatch -dsigma0).
    a20 = -dsigma0 if _friction_model(friction) == "estimate" else float(fz.sigma0) - dsigma0
    A = np.array(
        [[alpha, rd.s_k * kap, 1.0], [0.0, 0.0, 1.0], [a20 / J, rd.s_k * kapp / J, -dd0 / J]]
    )
    B1 = np.array([[0.0], [0.0], [1.0 / J]])
    if observer_disturbance:
        B1 = np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 1.0 / J]])
    B2 = np.array([[rd.s_l * l], [0.0], [2.0 * float(gains.lam) / J]])
    return A, B1, B2


def loop_vertices(
    gains: ProposedGains,
    inertia,
    dsigma0=0.0,
    dd0=0.0,
    *,
    reading="consistent",
    control_weight: float = 0.0,
    observer_disturbance: bool = False,
    friction: str = "estimate",
):
    """:class:`fricjax.design.lmi.Vertices` of the loop: every node times every corner of the box.

    ``dsigma0`` [N m/rad], ``dd0`` [N m s/rad] are the half-widths of the mismatch box. Vertex
    ``k`` is node ``k // 4`` at corner ``k % 4`` (``(-ds,-dd), (-ds,+dd), (+ds,-dd), (+ds,+dd)``).
    ``control_weight`` ``rho > 0`` adds the output ``rho tau*`` (``C1 = [[0,1,0],[0,0,0]]``,
    ``D2 = [[0],[rho]]``), which prices control so that minimizing gamma stays finite.
    """

    for name, val in (("dsigma0", dsigma0), ("dd0", dd0), ("control_weight", control_weight)):
        if not (np.isfinite(val) and val >= 0):
            raise ParameterError(
                message(name, "a half-width >= 0", val, "pass the size of the mismatch box")
            )
    if not (np.isfinite(inertia) and inertia > 0):
        raise ParameterError(
            message(
                "inertia", "a positive inertia in kg m^2", inertia, "pass the joint's total inertia"
            )
        )
    n = int(np.shape(gains.fuzzy.nodes)[0])

    def build(i, ds, dd):
        return local_matrices(gains, inertia, i, ds, dd, reading, observer_disturbance, friction)

    box = [(-float(dsigma0), float(dsigma0)), (-float(dd0), float(dd0))]
    C1 = np.array([[0.0, 1.0, 0.0]])
    D2 = None
    if control_weight > 0:
        C1 = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 0.0]])
        D2 = np.array([[0.0], [float(control_weight)]])
    return box_vertices(build, n, box, C1, D2)


def vertex_corners(dsigma0, dd0):
    """The ``(dsigma0, dd0)`` corner of each vertex within a node, in :func:`loop_vertices`
    order."""
    return list(itertools.product((-dsigma0, dsigma0), (-dd0, dd0)))


def closed_loop_jacobian(
    gains: ProposedGains,
    inertia,
    i: int,
    dsigma0=0.0,
    dd0=0.0,
    reading="consistent",
    friction="estimate",
):
    """``jax.jacfwd`` of :func:`loop_rhs` at the origin, memberships frozen at node ``i``:
    ``(3, 3)`` over ``(z_hat, e, e_dot)``. ``inertia`` [kg m^2], ``dsigma0`` [N m/rad], ``dd0``
    [N m s/rad]."""
    v_i = jnp.asarray(gains.fuzzy.nodes)[i]

    def f(x):
        return loop_rhs(
            x,
            gains,
            inertia,
            v_i,
            dsigma0,
            dd0,
            reading,
            friction=friction,
        )

    return np.asarray(jax.jacfwd(f)(jnp.zeros(3)))


def fuzzy_plant_matrix(
    gains: ProposedGains, inertia, i: int, dsigma0=0.0, dd0=0.0, reading="consistent"
) -> np.ndarray:
    """Closed-loop matrix ``(4, 4)`` of state ``(z, z_hat, e, e_dot)`` at node ``i``.

    The plant's friction is the fuzzy model itself (``z' = alpha_i z + e_dot``,
    ``F = (sigma0 + dsigma0) z + (d0 + dd0) e_dot``) and the controller is the proposed one, so
    the estimation error ``z - z_hat`` is a state: its eigenvalues decide the stability of a
    reading on a joint whose friction the observer models exactly.
    """
    rd = _reading(reading)
    fz = gains.fuzzy
    alpha = float(np.asarray(fz.alpha)[i])
    A, _, B2 = local_matrices(gains, inertia, i, 0.0, 0.0, rd)
    K = state_feedback_gain(gains, rd)
    Acl3 = A + B2 @ K  # rows for (z_hat, e, e_dot) with the friction perfectly cancelled
    J = float(inertia)
    M = np.zeros((4, 4))
    M[0, 0], M[0, 3] = alpha, 1.0
    M[1:, 1:] = Acl3
    # The torque cancels sigma0 z_hat + d0 e_dot; the plant's friction is the true one.
    M[3, 1] += float(fz.sigma0) / J
    M[3, 0] -= (float(fz.sigma0) + dsigma0) / J
    M[3, 3] -= dd0 / J
    return M
