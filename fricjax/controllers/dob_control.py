"""The disturbance-observer (DOB) controller: ``dob()``, its gains and the cutoff limit of its
observer.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from fricjax.controllers.load_ff import NO_LOAD, add_load
from fricjax.controllers.pd_control import PDGains, _pd_torque
from fricjax.controllers.registry import make_lti
from fricjax.errors import ParameterError, message
from fricjax.plant import PositionLoad
from fricjax.simulate import Controller

__all__ = ["DOBGains", "dob", "dob_cutoff_limit", "dob_lti"]


# --------------------------------------------------------------------------------------------
# DOB (Fig. 5, m = 1)


class DOBGains(NamedTuple):
    """PD plus disturbance observer on the nominal model ``J_n s^2 + f_v s``.

    The observer estimates the lumped disturbance ``d = tau - J_n qdd - f_v qd`` (friction, load,
    model error) through the Q-filter ``Q(s) = (w_c / (s + w_c))^order``, ``w_c = 2 pi cutoff``,
    and the control adds it: ``tau = PD + J_ff qdd_ref + f_ff qd_ref + d_hat``. With
    ``ff_inertia = J_n`` and ``ff_viscous = f_v`` the nominal inverse model is fed forward and the
    observer (which subtracts ``f_v qd`` from the command) only carries the model's residual.
    ``ff_load`` adds the load feed-forward ``L_ff(q_meas)`` (:mod:`fricjax.controllers.load_ff`),
    which the observer's nominal model holds too: it pairs the motion with the command less
    ``L_ff``, so it carries only the load's residual.

    ``observer_ff`` picks what the observer subtracts from the command it pairs with the
    motion: 0 (``"measured"`` in JSON) the nominal model on the measured motion, ``J_n qdd +
    f_v qd``; 1 (``"reference"``) the nominal model on the reference, ``J_n qdd_ref + f_v
    qd_ref`` of that command's period (noise-free; ``../shared/DESIGN.md`` point 13):
    ``d_hat = Q[tau_used - J_n qdd_ref_used - f_v qd_ref_used]``. With the nominal inverse model
    fed forward the estimate is then ``Q/(1 - Q)`` of the PD part (``w_c / s`` for order 1): an
    integral action on the feedback, without the measured velocity's noise.
    """

    kp: float  # [N m/rad]
    kd: float  # [N m s/rad]
    inertia: float  # nominal inertia J_n [kg m^2]
    fv: float  # nominal viscous coefficient f_v [N m s/rad]
    cutoff: float  # Q-filter cut-off [Hz]; below the Nyquist rate 1/(2 dt)
    ff_inertia: float = 0.0  # acceleration feed-forward inertia [kg m^2] (0: none)
    delay: float = 0.0  # samples between a command and its effect on the plant (0 or 1);
    # the DOB pairs the measured motion with the torque that caused it (use the joint's delay)
    ff_viscous: float = 0.0  # viscous feed-forward coefficient [N m s/rad] (0: none)
    observer_ff: float = 0.0  # the observer's nominal model on: 0 the measured motion, 1 the ref
    ff_load: PositionLoad = NO_LOAD  # load feed-forward L_ff(q) [N m]


#: JSON names of :attr:`DOBGains.observer_ff` (its value is the index).
OBSERVER_FF = ("measured", "reference")


class DOBState(NamedTuple):
    y: jax.Array  # (order,) outputs of the cascaded first-order stages
    vlp: jax.Array  # first-order low-pass of qd, for the Q(s) s qd term [rad/s]
    tau1: jax.Array  # last command less its load feed-forward [N m]
    tau2: jax.Array  # the one before it [N m]
    r1: jax.Array  # J_n qdd_ref + f_v qd_ref at the last command [N m]
    r2: jax.Array  # the same at the command before it [N m]


class DOBAux(NamedTuple):
    e: float  # tracking error [rad]
    d_hat: float  # estimated lumped disturbance (friction) [N m]


def dob(order: int = 2) -> Controller:
    """Disturbance-observer control (Fig. 5, m = 1) with a Q-filter of ``order`` (static, >= 1).

    Discretization (exact for a zero-order-held input): every first-order stage
    ``y' = w_c (x - y)`` is ``y_{k+1} = b y_k + (1 - b) x_k``, ``b = exp(-w_c dt)``. The
    improper part ``Q(s) J_n s^2 q`` uses the measured velocity: the first stage computes
    ``w_c/(s+w_c) (tau - f_v qd) - J_n w_c (qd - LPF(qd))`` (since ``s w_c/(s+w_c) =
    w_c (1 - w_c/(s+w_c))``), the other ``order - 1`` stages are plain low-passes. The torque
    paired with the motion is the command ``delay`` samples before the last one; with
    ``observer_ff = 1`` the first stage's input is that command less ``J_n qdd_ref + f_v qd_ref``
    of its period (no measured term).
    """
    if not (isinstance(order, (int, np.integer)) and order >= 1):
        raise ParameterError(
            message("order", "an integer >= 1", order, "pass the Q-filter order, e.g. dob(order=2)")
        )
    return _dob(int(order))  # one cache key per order, however it is passed


@functools.cache
def _dob(order: int) -> Controller:

    def init(gains, obs0):
        z = jnp.zeros(())
        return DOBState(jnp.zeros((order,)), jnp.asarray(obs0.qd, dtype=float), z, z, z, z)

    def step(gains, state, obs):
        wc = 2.0 * jnp.pi * gains.cutoff
        b = jnp.exp(-wc * obs.dt)
        late = gains.delay > 0.5
        tau_used = jnp.where(late, state.tau2, state.tau1)
        v = obs.qd
        # Stage 1 output at k (uses its state), then the stages advance with the inputs at k.
        d_hat = state.y[-1]
        x1_meas = (tau_used - gains.fv * v) - gains.inertia * wc * (v - state.vlp)
        x1_ref = tau_used - jnp.where(late, state.r2, state.r1)
        x1 = jnp.where(gains.observer_ff > 0.5, x1_ref, x1_meas)
        xs = jnp.concatenate([x1[None], state.y[:-1]])
        y_new = b * state.y + (1.0 - b) * xs
        vlp_new = b * state.vlp + (1.0 - b) * v
        tau_pd, e = _pd_torque(PDGains(gains.kp, gains.kd, gains.ff_inertia, gains.ff_viscous), obs)
        tau = tau_pd + d_hat
        r = gains.inertia * obs.qdd_ref + gains.fv * obs.qd_ref
        tau_cmd = add_load(tau, gains.ff_load, obs)
        return DOBState(y_new, vlp_new, tau, state.tau1, r, state.r1), tau_cmd, DOBAux(e, d_hat)

    return Controller(init, step)


def dob_cutoff_limit(dt: float) -> float:
    """The Nyquist rate ``1/(2 dt)`` [Hz] that a Q-filter cut-off must stay below."""
    return 0.5 / dt


def dob_lti(gains, node, dt, order: int = 2, load_gain: float = 0.0, **_):
    """:func:`dob` of ``order`` in the sampled model (:mod:`fricjax.design.sampled_model`):
    states ``(y_1..y_m, vlp, tau1, tau2)``.

    ``x1 = tau_used - f_v v - J_n w_c (v - vlp)``, ``y+ = b y + (1-b)(x1, y_1..y_{m-1})``,
    ``vlp+ = b vlp + (1-b) v``, ``tau = u + y_m``, ``tau1+ = tau``, ``tau2+ = tau1``;
    ``tau_used = tau2`` with a delay, else ``tau1``; ``b = exp(-2 pi cutoff dt)``; ``node``
    [rad/s] unused (the observer has no node-dependent part), ``dt`` [s]. The command sent is
    ``tau + k_L e``, ``k_L = load_gain = dL_ff/dq`` [N m/rad] (the load feed-forward at the
    measured position, linearized; the observer's stored commands exclude it).
    With
    ``observer_ff = 1`` the subtracted ``J_n qdd_ref + f_v qd_ref`` is exogenous (the
    reference), so no part of the loop: ``x1 = tau_used`` (``vlp`` then feeds nothing; the
    stored model outputs are not states).
    """
    m = int(order)
    wc = 2 * math.pi * float(gains.cutoff)
    b = math.exp(-wc * dt)
    Jn, fv = float(gains.inertia), float(gains.fv)
    jwc = Jn * wc
    if float(gains.observer_ff) > 0.5:
        fv, jwc = 0.0, 0.0
    nc = m + 3
    iv, i1, i2 = m, m + 1, m + 2
    it = i2 if float(gains.delay) > 0.5 else i1
    Ac = np.zeros((nc, nc))
    Bcy = np.zeros((nc, 2))
    Bcu = np.zeros((nc, 1))
    Cc = np.zeros((1, nc))
    # stage 1: y1+ = b y1 + (1-b) x1
    Ac[0, 0] = b
    Ac[0, it] += (1 - b) * 1.0
    Ac[0, iv] += (1 - b) * jwc
    Bcy[0, 1] = (1 - b) * (-fv - jwc)
    for s in range(1, m):
        Ac[s, s] = b
        Ac[s, s - 1] = 1 - b
    Ac[iv, iv] = b
    Bcy[iv, 1] = 1 - b
    # tau = u + y_m
    Cc[0, m - 1] = 1.0
    Ac[i1, m - 1] = 1.0
    Bcu[i1, 0] = 1.0
    Ac[i2, i1] = 1.0
    names = tuple(f"y{s + 1}" for s in range(m)) + ("vlp", "tau1", "tau2")
    return make_lti(Ac, Bcy, Bcu, Cc, np.array([float(load_gain), 0.0]), np.ones(1), names)


def dob_outer(gains) -> list:
    """The synthesis' outer-loop candidates of a DOB: the Q-filter cut-off over 5..80 Hz."""
    return [gains._replace(cutoff=c) for c in (5.0, 10.0, 20.0, 40.0, 80.0)]
