"""The paper's controller: the fuzzy friction observer with state feedback (eq. 10 to 12),
``proposed()``, its gains and the sign readings ``READINGS``.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from fricjax.controllers.load_ff import NO_LOAD, add_load
from fricjax.controllers.registry import make_lti
from fricjax.errors import ParameterError, message
from fricjax.formats import require
from fricjax.fuzzy import FuzzyParams, Gaussian, Triangular, memberships, validate_fuzzy
from fricjax.plant import PositionLoad
from fricjax.schemas import FUZZY
from fricjax.simulate import Controller

__all__ = [
    "ProposedGains",
    "Reading",
    "READINGS",
    "proposed",
    "observer_terms",
    "fuzzy_from_dict",
    "proposed_lti",
]


# --------------------------------------------------------------------------------------------
# The proposed controller (eq. 10 to 12)


class ProposedGains(NamedTuple):
    """Gains of the fuzzy-observer controller (eq. 10 to 12, Table II).

    ``l``, ``kappa``, ``kappa_prime`` have one entry per node of ``fuzzy`` (shape ``(n,)``) and
    are blended by the memberships ``mu_i(v)`` like ``alpha_i``.
    """

    k_p: float  # position gain of tau* [N m/rad]
    k_d: float  # velocity gain of tau* [N m s/rad]
    k_z: float  # friction-state gain of tau* [N m/rad]
    lam: float  # lambda > 0 (eq. 11 and tau = lambda tau* + F_hat) [-]
    l: jax.Array  # local observer gains l_i (n,) [rad/(N m s)]
    kappa: jax.Array  # local observer error gains kappa_i (n,) [1/s]
    kappa_prime: jax.Array  # local compensator error gains kappa'_i (n,) [N m/rad]
    fuzzy: FuzzyParams  # nodes, alpha_i, sigma0, d0, membership (eq. 9)
    ff_inertia: float = 0.0  # acceleration feed-forward J_n qdd_ref [kg m^2] (0: paper)
    ff_load: PositionLoad = NO_LOAD  # load feed-forward L_ff(q_meas) [N m] (load_ff.py)


class Reading(NamedTuple):
    """Signs with which the printed equations are read (see docs/controllers.md).

    With ``e = q - q_ref``, ``X = (z_hat, e, e_dot)``:

    * ``tau* = -(k_p e + k_d e_dot) + s_z k_z z_hat``  (``s_z = +1``: eq. 12 as printed with the
      paper's ``e_p``, ``tau* = k_p e_p + k_d e_p' + k_z z_hat``; ``-1``: ``tau* = -K X``);
    * ``z_hat' = alpha(v) z_hat + s_k kappa(v) e + v + s_l l(v) tau*``  (``s_l = -1``: eq. 10 and
      12 as printed; ``+1``: the sign of ``B2 = (l_i, 0, lambda)`` below eq. 11);
    * ``F_hat = lambda tau* + s_k kappa'(v) e + sigma0 z_hat + d0 v``  (``s_k = -1``: the
      paper's ``kappa q`` read on its error ``e_p = -e``; ``+1``: on our ``e``).

    The PD part keeps the paper's stabilizing sign in every reading (``k_p e_p = -k_p e``).
    """

    s_z: float
    s_l: float
    s_k: float


#: The readings compared in docs/controllers.md; only "consistent" and "b2_sign_consistent" keep
#: the observer's own rate negative with Table II's l_i < 0.
READINGS = {
    "consistent": Reading(s_z=-1.0, s_l=-1.0, s_k=-1.0),  # tau* = -K X, eq. 10's -l tau*
    "literal": Reading(s_z=+1.0, s_l=-1.0, s_k=-1.0),  # eq. 12 as printed: diverges
    "literal_our_e": Reading(s_z=+1.0, s_l=-1.0, s_k=+1.0),  # as printed, kappa on e = q - q_ref
    "b2_sign": Reading(s_z=+1.0, s_l=+1.0, s_k=-1.0),  # B2's +l with the printed tau*
    "consistent_our_e": Reading(s_z=-1.0, s_l=-1.0, s_k=+1.0),  # kappa terms on e = q - q_ref
}


class ProposedState(NamedTuple):
    z_hat: jax.Array  # observer friction state [rad]


class ProposedAux(NamedTuple):
    e: float  # tracking error [rad]
    z_hat: float  # observer state [rad]
    tau_star: float  # virtual control tau* [N m]
    F_hat: float  # eq. 11 as printed (includes lambda tau*) [N m]
    friction_hat: float  # the friction part sigma0 z_hat + d0 v [N m]


def _signed_phi1(x):
    """``(exp(x) - 1) / x`` for any sign of ``x`` (series near 0): the exact-exponential factor
    of ``z' = a z + b`` over a step, ``x = a dt``."""
    small = jnp.abs(x) < 1e-6
    xs = jnp.where(small, 1.0, x)
    return jnp.where(small, 1.0 + x / 2.0 + x * x / 6.0, jnp.expm1(xs) / xs)


def observer_terms(gains: ProposedGains, reading: Reading, z_hat, e, e_dot, v, v_sched=None):
    """The observer and control law of eq. 10 to 12 at one instant (used by the simulated
    controller and by the linear model in :mod:`fricjax.design.loop_model`, so both are one code).

    ``v`` is the velocity in the friction terms, ``v_sched`` the one the memberships see
    (default ``v``; the linear model freezes it at a node). Returns
    ``(tau*, rate a, drive b, F_hat, friction_hat, tau)`` where ``z_hat' = a z_hat + b`` exactly
    (``a`` collects every term in ``z_hat``, ``b`` the rest) and ``tau = lambda tau* + F_hat``.

    Scalars: ``z_hat`` [rad], ``e`` [rad], ``e_dot``, ``v``, ``v_sched`` [rad/s]; returns
    ``tau*`` [N m], ``a`` [1/s], ``b`` [rad/s], ``F_hat``, ``friction_hat``, ``tau`` [N m].
    """
    fz = gains.fuzzy
    mu = memberships(fz.nodes, v if v_sched is None else v_sched, fz.membership)
    alpha = mu @ jnp.asarray(fz.alpha)
    l = mu @ jnp.asarray(gains.l)
    kap = mu @ jnp.asarray(gains.kappa)
    kapp = mu @ jnp.asarray(gains.kappa_prime)
    pd_part = -(gains.k_p * e + gains.k_d * e_dot)
    tau_star = pd_part + reading.s_z * gains.k_z * z_hat
    a = alpha + reading.s_l * l * reading.s_z * gains.k_z
    b = reading.s_k * kap * e + v + reading.s_l * l * pd_part
    friction_hat = fz.sigma0 * z_hat + fz.d0 * v
    F_hat = gains.lam * tau_star + reading.s_k * kapp * e + friction_hat
    tau = gains.lam * tau_star + F_hat
    return tau_star, a, b, F_hat, friction_hat, tau


def proposed(reading: str = "consistent") -> Controller:
    """The fuzzy friction observer and virtual control of eq. 10 to 12 (Fig. 2).

    Per control period, with ``e = q - q_ref`` and ``v`` the measured velocity::

        tau*   = -(k_p e + k_d e_dot) + s_z k_z z_hat                (eq. 12, Reading)
        z_hat' = alpha(v) z_hat + s_k kappa(v) e + v + s_l l(v) tau*  (eq. 12)
        F_hat  = lambda tau* + s_k kappa'(v) e + sigma0 z_hat + d0 v  (eq. 11, as printed)
        tau    = lambda tau* + F_hat + J_n qdd_ref

    ``alpha(v) = sum mu_i(v) alpha_i`` and likewise ``l, kappa, kappa'``. ``z_hat`` is advanced
    over the period by the exact exponential of its linear ODE with ``e, e_dot, v`` held (its
    rate reaches ~1e4..1e5 /s: explicit Euler at 1 kHz would be unstable). ``reading`` names a
    :data:`READINGS` entry (static: one compiled simulator per reading).
    """
    if reading not in READINGS:
        raise ParameterError(
            message(
                "reading",
                f"one of {sorted(READINGS)}",
                reading,
                "use proposed('consistent') (docs/controllers.md)",
            )
        )
    return _proposed(reading)  # one cache key per reading, however it is passed


@functools.cache
def _proposed(reading: str) -> Controller:
    rd = READINGS[reading]

    def init(gains, obs0):
        return ProposedState(jnp.zeros(()))

    def step(gains, state, obs):
        e = obs.q - obs.q_ref
        e_dot = obs.qd - obs.qd_ref
        tau_star, a, b, F_hat, fr_hat, tau = observer_terms(
            gains, rd, state.z_hat, e, e_dot, obs.qd
        )
        z_new = state.z_hat + (a * state.z_hat + b) * obs.dt * _signed_phi1(a * obs.dt)
        tau = add_load(tau + gains.ff_inertia * obs.qdd_ref, gains.ff_load, obs)
        return ProposedState(z_new), tau, ProposedAux(e, state.z_hat, tau_star, F_hat, fr_hat)

    return Controller(init, step)


def fuzzy_from_dict(d: dict, name: str = "fuzzy") -> FuzzyParams:
    """:class:`FuzzyParams` from ``{"nodes", "alpha", "sigma0", "d0", "membership"}``."""

    require(d, FUZZY["fields"], name, error=ParameterError)
    mem = d.get("membership", {"type": "triangular"})
    mtype = mem.get("type", "triangular") if isinstance(mem, dict) else str(mem)
    if mtype == "triangular":
        m = Triangular()
    elif mtype == "gaussian":
        m = Gaussian(float(mem.get("width", 0.5)) if isinstance(mem, dict) else 0.5)
    else:
        raise ParameterError(
            message(
                f"{name}.membership",
                "'triangular' or 'gaussian'",
                mtype,
                'set membership to {"type": "triangular"}',
            )
        )
    fz = FuzzyParams(
        jnp.asarray(d["nodes"], float),
        jnp.asarray(d["alpha"], float),
        float(d["sigma0"]),
        float(d["d0"]),
        m,
    )
    validate_fuzzy(fz, name)
    return fz


# --------------------------------------------------------------------------------------------
# In the sampled model (fricjax.design.sampled_model)


def node_index(nodes, node) -> int:
    """The index of ``node`` [rad/s] among ``nodes`` (a one-line error when it is none of them)."""
    nodes = np.asarray(nodes, float)
    i = int(np.argmin(np.abs(nodes - node)))
    if abs(nodes[i] - node) > 1e-12 * max(1.0, abs(node)):
        raise ParameterError(
            message("node", f"one of the fuzzy nodes {nodes.tolist()}", node, "pass a node")
        )
    return i


def proposed_lti(gains, node, dt, order: int = 2, reading="consistent", load_gain=0.0, **_):
    """:func:`proposed` with memberships frozen at ``node``: state ``z_hat``.

    ``z_hat+ = exp(a dt) z_hat + dt phi1(a dt) (s_k kappa_i e + v + s_l l_i u)``,
    ``a = alpha_i + s_l l_i s_z k_z``, ``dt`` [s], ``node`` [rad/s];
    ``tau = 2 lam u + (2 lam s_z k_z + sigma0) z_hat
    + s_k kappa'_i e + d0 v + k_L e`` (``u = tau*``'s PD part ``-(k_p e + k_d e_dot)``;
    ``k_L = load_gain = dL_ff/dq`` [N m/rad], the load feed-forward at the measured position
    linearized; ``order`` unused).
    """
    rd = READINGS[reading]
    fz = gains.fuzzy
    i = node_index(fz.nodes, node)
    alpha = float(np.asarray(fz.alpha)[i])
    l = float(np.asarray(gains.l)[i])
    kap = float(np.asarray(gains.kappa)[i])
    kapp = float(np.asarray(gains.kappa_prime)[i])
    lam, kz = float(gains.lam), float(gains.k_z)
    a = alpha + rd.s_l * l * rd.s_z * kz
    x = a * dt
    phi = 1.0 + x / 2 + x * x / 6 if abs(x) < 1e-6 else math.expm1(x) / x
    Ac = [[math.exp(x)]]
    Bcy = [[dt * phi * rd.s_k * kap, dt * phi]]
    Bcu = [[dt * phi * rd.s_l * l]]
    Cc = [[2 * lam * rd.s_z * kz + float(fz.sigma0)]]
    Dcy = [[rd.s_k * kapp + float(load_gain), float(fz.d0)]]
    return make_lti(Ac, Bcy, Bcu, Cc, Dcy, [[2 * lam]], ("z_hat",))


def proposed_outer(gains) -> list:
    """The synthesis' outer-loop candidates of the proposed controller: ``k_z`` times 0.25..4."""
    return [gains._replace(k_z=float(gains.k_z) * f) for f in (0.25, 0.5, 1.0, 2.0, 4.0)]
