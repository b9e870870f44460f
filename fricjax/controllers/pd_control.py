"""The PD controller: ``pd()`` and its gains."""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np

from fricjax.controllers.load_ff import NO_LOAD, add_load
from fricjax.controllers.registry import make_lti
from fricjax.plant import PositionLoad
from fricjax.simulate import Controller, Observation

__all__ = ["PDGains", "pd", "pd_lti"]


# --------------------------------------------------------------------------------------------
# PD (Fig. 5, m = 0)


class PDGains(NamedTuple):
    """PD gains; ``ff_inertia`` > 0 adds acceleration feed-forward ``J_n qdd_ref``,
    ``ff_viscous`` > 0 viscous feed-forward ``f_v qd_ref``, ``ff_load`` the load feed-forward
    ``L_ff(q_meas)`` (:mod:`fricjax.controllers.load_ff`; :data:`NO_LOAD`: none)."""

    kp: float  # [N m/rad]
    kd: float  # [N m s/rad]
    ff_inertia: float = 0.0  # nominal inertia J_n for feed-forward [kg m^2]
    ff_viscous: float = 0.0  # nominal viscous coefficient f_v for feed-forward [N m s/rad]
    ff_load: PositionLoad = NO_LOAD  # load feed-forward L_ff(q) [N m]


class PDAux(NamedTuple):
    e: float  # tracking error [rad]


def _pd_torque(g: PDGains, obs: Observation):
    e = obs.q - obs.q_ref
    ff = g.ff_inertia * obs.qdd_ref + g.ff_viscous * obs.qd_ref
    return -g.kp * e - g.kd * (obs.qd - obs.qd_ref) + ff, e


@functools.cache
def pd() -> Controller:
    """PD control ``tau = -kp e - kd e_dot + J_n qdd_ref + f_v qd_ref + L_ff(q_meas)`` (Fig. 5,
    m = 0, with the optional feed-forward of :class:`PDGains`). Stateless."""

    def init(gains, obs0):
        return ()

    def step(gains, state, obs):
        tau, e = _pd_torque(gains, obs)
        return state, add_load(tau, gains.ff_load, obs), PDAux(e)

    return Controller(init, step)


def pd_lti(gains, node, dt, order: int = 2, load_gain: float = 0.0, **_):
    """:func:`pd` in the sampled model (:mod:`fricjax.design.sampled_model`): no state,
    ``tau_cmd = u + k_L e`` (``u = K y = -kp e - kd v``; ``node`` [rad/s], ``dt`` [s],
    ``order`` unused; the reference's feed-forward is no part of the loop; the load's, at the
    measured position, is: ``k_L = load_gain = dL_ff/dq`` [N m/rad] at the linearization's
    position)."""
    e = np.zeros((0,))
    return make_lti(e, e, e, e, np.array([float(load_gain), 0.0]), np.ones(1), ())
