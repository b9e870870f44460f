"""Fuzzy feed-forward compensator: the fuzzy local model driven by the reference, plus a DOB on
the residual (kind ``"fuzzy_ff"``; docs/controllers.md).

The fuzzy local model of eq. 9 is run on the *reference* velocity (not the measured one, so no
loop is closed through the quantized position in presliding) and its friction is fed forward::

    v_ff   = qd_ref + lead qdd_ref                       (lead >= 0 [s], 0: none)
    z'     = alpha(v_ff) z + v_ff                        (eq. 9, exact exponential per period)
    F_ff   = theta sigma0 z + d0 v_ff                    (theta: scale of the Coulomb/Stribeck
                                                          part [-])
    tau    = -k_p e - k_d e_dot + J_ff qdd_ref + F_ff + d_hat

A disturbance observer on the nominal model ``J_n s^2`` acts on the *residual*: the feed-forward
friction ``F_ff`` is subtracted from the delayed command it was part of, so

    d_hat = Q(s)[(tau - F_ff)_delayed - J_n s^2 q],   Q(s) = (w_c / (s + w_c))^order

estimates ``F - F_ff`` (the model's error, load, bias) and the fast part of the friction at a
reversal comes from the model, not from the low-pass observer. The viscous term is in ``F_ff``
(``d0 v_ff``), so the observer's nominal model has none. The stages are discretized as in
:func:`fricjax.controllers.dob` (exact for a held input).

Optional online adaptation of the scale (``gamma > 0``), a gradient (MIT-rule) law on the
Coulomb/Stribeck part, bounded by clipping::

    theta' = -gamma e sigma0 z / f_scale,    theta in [theta_min, theta_max]

(``e = q - q_ref``; a lagging joint, ``e < 0`` while ``sigma0 z > 0``, raises ``theta``;
``f_scale`` [N m] normalizes ``sigma0 z`` to O(1), default the model's Coulomb level). Per
period ``theta+ = clip(theta - gamma dt e sigma0 z / f_scale, theta_min, theta_max)``.
``gamma = 0`` is the fixed-scale controller (the same compiled code).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from fricjax.controllers.dob_control import DOBGains, dob_lti, dob_outer
from fricjax.controllers.fuzzy_observer import _signed_phi1, fuzzy_from_dict
from fricjax.controllers.load_ff import (
    NO_LOAD,
    add_load,
    as_load,
    has_load,
    load_from_dict,
    load_to_dict,
    validate_load,
)
from fricjax.controllers.pd_control import PDGains, _pd_torque
from fricjax.controllers.registry import ControllerLTI, make_lti
from fricjax.errors import FricjaxTypeError, ParameterError, message
from fricjax.formats import GAINS, require
from fricjax.friction import LuGreParams
from fricjax.fuzzy import (
    PAPER_NODES,
    FuzzyParams,
    Gaussian,
    Triangular,
    fuzzy_from_stribeck,
    memberships,
    validate_fuzzy,
)
from fricjax.plant import Joint, PositionLoad, paper_joint, total_inertia
from fricjax.simulate import Controller


class FuzzyFFGains(NamedTuple):
    """Gains of :func:`fuzzy_ff` (module docstring). Scalars except ``fuzzy``."""

    k_p: float  # position gain [N m/rad]
    k_d: float  # velocity gain [N m s/rad]
    cutoff: float  # Q-filter cut-off of the residual DOB [Hz], in (0, 1/(2 dt))
    inertia: float  # nominal inertia J_n of the DOB [kg m^2]
    theta: float  # (initial) scale of the model's sigma0 z part [-]
    fuzzy: FuzzyParams  # nodes, alpha_i, sigma0, d0 (eq. 9)
    ff_inertia: float = 0.0  # acceleration feed-forward J_ff qdd_ref [kg m^2]
    delay: float = 0.0  # samples between a command and its effect (0 or 1)
    gamma: float = 0.0  # adaptation rate of theta [1/(rad s)] (0: fixed theta)
    theta_min: float = 0.0  # lower clip of the adapted theta [-]
    theta_max: float = 2.0  # upper clip of the adapted theta [-]
    f_scale: float = 1.0  # normalization of sigma0 z in the adaptation law [N m]
    lead: float = 0.0  # the model runs on qd_ref + lead qdd_ref [s] (0: none)
    ff_load: PositionLoad = NO_LOAD  # load feed-forward L_ff(q_meas) [N m] (load_ff.py)


class FuzzyFFState(NamedTuple):
    """State of :func:`fuzzy_ff`: the model, the scale, the residual DOB and the commands."""

    z: jax.Array  # fuzzy model state [rad]
    theta: jax.Array  # current scale [-]
    y: jax.Array  # (order,) Q-filter stages [N m]
    vlp: jax.Array  # low-pass of the measured velocity [rad/s]
    tau1: jax.Array  # last command [N m]
    tau2: jax.Array  # command before it [N m]
    f1: jax.Array  # feed-forward friction of the last command [N m]
    f2: jax.Array  # feed-forward friction of the command before it [N m]


class FuzzyFFAux(NamedTuple):
    """Per-period outputs of :func:`fuzzy_ff` (logged by the simulator)."""

    e: float  # tracking error [rad]
    d_hat: float  # residual disturbance estimate [N m]
    f_ff: float  # feed-forward friction F_ff [N m]
    theta: float  # scale in use [-]
    friction_hat: float  # total friction compensation F_ff + d_hat [N m]


def model_step(fz: FuzzyParams, z, v, dt):
    """One period of ``z' = alpha(v) z + v`` with ``v`` held, by the exact exponential
    (``z+ = z + (alpha z + v) dt (e^{alpha dt} - 1)/(alpha dt)``). Scalars [rad], [rad/s], [s]."""
    alpha = memberships(fz.nodes, v, fz.membership) @ jnp.asarray(fz.alpha)
    return z + (alpha * z + v) * dt * _signed_phi1(alpha * dt)


def fuzzy_ff(order: int = 2) -> Controller:
    """The fuzzy feed-forward controller with a residual DOB of Q-filter ``order`` (static,
    >= 1); one compiled simulator per order (module docstring for the equations)."""
    if not (isinstance(order, (int, np.integer)) and order >= 1):
        raise ParameterError(
            message("order", "an integer >= 1", order, "pass the Q-filter order, e.g. fuzzy_ff(2)")
        )
    return _fuzzy_ff(int(order))


@functools.cache
def _fuzzy_ff(order: int) -> Controller:
    def init(gains, obs0):
        z0 = jnp.zeros(())
        return FuzzyFFState(
            z0,
            jnp.asarray(gains.theta, dtype=float),
            jnp.zeros((order,)),
            jnp.asarray(obs0.qd, dtype=float),
            z0,
            z0,
            z0,
            z0,
        )

    def step(gains, state, obs):
        fz = gains.fuzzy
        dt = obs.dt
        v_ff = obs.qd_ref + gains.lead * obs.qdd_ref
        sz = fz.sigma0 * state.z
        f_ff = state.theta * sz + fz.d0 * v_ff
        # Residual DOB: the command paired with the motion, less its feed-forward friction.
        wc = 2.0 * jnp.pi * gains.cutoff
        b = jnp.exp(-wc * dt)
        late = gains.delay > 0.5
        tau_used = jnp.where(late, state.tau2, state.tau1)
        f_used = jnp.where(late, state.f2, state.f1)
        v = obs.qd
        d_hat = state.y[-1]
        x1 = (tau_used - f_used) - gains.inertia * wc * (v - state.vlp)
        xs = jnp.concatenate([x1[None], state.y[:-1]])
        y_new = b * state.y + (1.0 - b) * xs
        vlp_new = b * state.vlp + (1.0 - b) * v
        tau_pd, e = _pd_torque(PDGains(gains.k_p, gains.k_d, gains.ff_inertia), obs)
        tau = tau_pd + f_ff + d_hat
        tau_cmd = add_load(tau, gains.ff_load, obs)  # the observer pairs tau (less L_ff)
        theta_new = jnp.clip(
            state.theta - gains.gamma * dt * e * sz / gains.f_scale,
            gains.theta_min,
            gains.theta_max,
        )
        z_new = model_step(fz, state.z, v_ff, dt)
        new = FuzzyFFState(z_new, theta_new, y_new, vlp_new, tau, state.tau1, f_ff, state.f1)
        return new, tau_cmd, FuzzyFFAux(e, d_hat, f_ff, state.theta, f_ff + d_hat)

    return Controller(init, step)


def coulomb_level(fz: FuzzyParams) -> float:
    """The model's smallest steady-state level ``min_i sigma0 |v_i| / |alpha_i|`` over the nodes
    with ``alpha_i < 0`` [N m] (the Coulomb level of a Stribeck-shaped model)."""
    nodes = np.asarray(fz.nodes, float)
    alpha = np.asarray(fz.alpha, float)
    ok = alpha < 0
    if not ok.any():
        return 1.0
    return float(np.min(float(fz.sigma0) * np.abs(nodes[ok]) / -alpha[ok]))


def fuzzy_ff_gains(
    source=None,
    *,
    k_p: float = 3.6,
    k_d: float = 0.21,
    cutoff: float = 20.0,
    theta: float = 1.0,
    inertia: float | None = None,
    ff_inertia: float | None = None,
    delay: float | None = None,
    gamma: float = 0.0,
    theta_min: float = 0.0,
    theta_max: float = 2.0,
    f_scale: float | None = None,
    lead: float = 0.0,
    nodes=PAPER_NODES,
    membership=None,
    dt: float = 1e-3,
) -> FuzzyFFGains:
    """Checked :class:`FuzzyFFGains` on a fuzzy model.

    ``source``: a :class:`fricjax.plant.Joint` (its LuGre Stribeck curve and ``sigma0`` give the
    model, :func:`fricjax.fuzzy.fuzzy_from_stribeck` on ``nodes``; its total inertia and delay
    the defaults of ``inertia``, ``ff_inertia``, ``delay``), a :class:`FuzzyParams` (e.g.
    identified by ``fricjax identify``: its ``alpha_i`` are used as they are) or None for
    :func:`fricjax.plant.paper_joint`. Defaults: Table II's PD gains, a 20 Hz Q-filter,
    ``theta = 1``, no adaptation, ``f_scale`` the model's Coulomb level (:func:`coulomb_level`).
    """

    joint = None
    if source is None:
        source = paper_joint()
    if isinstance(source, Joint):
        joint = source
        fr = joint.friction
        if isinstance(fr, FuzzyParams):
            fz = fr
        elif isinstance(fr, LuGreParams):
            fz = fuzzy_from_stribeck(fr.stribeck, nodes, fr.sigma0, membership or Triangular())
        else:
            raise FricjaxTypeError(
                message(
                    "source.friction",
                    "a LuGre or fuzzy model (one with a stiffness sigma0)",
                    type(fr).__name__,
                    "pass a FuzzyParams built with fuzzy_from_stribeck",
                )
            )
    elif isinstance(source, FuzzyParams):
        fz = source
    else:
        raise FricjaxTypeError(
            message(
                "source",
                "a Joint, a FuzzyParams or None",
                type(source).__name__,
                "pass fricjax.plant.paper_joint()",
            )
        )
    if membership is not None:
        fz = fz._replace(membership=membership)
    fz = fz._replace(nodes=jnp.asarray(fz.nodes, float), alpha=jnp.asarray(fz.alpha, float))
    if inertia is None:
        if joint is None:
            raise ParameterError(
                message(
                    "inertia",
                    "the nominal inertia J_n in kg m^2",
                    None,
                    "pass inertia= (a FuzzyParams has none)",
                )
            )
        inertia = float(total_inertia(joint))
    ff_inertia = float(inertia) if ff_inertia is None else ff_inertia
    delay = (float(joint.delay) if joint is not None else 0.0) if delay is None else delay
    g = FuzzyFFGains(
        float(k_p),
        float(k_d),
        float(cutoff),
        float(inertia),
        float(theta),
        fz,
        float(ff_inertia),
        float(delay),
        float(gamma),
        float(theta_min),
        float(theta_max),
        coulomb_level(fz) if f_scale is None else float(f_scale),
        float(lead),
    )
    validate_fuzzy_ff(g, dt=dt)
    return g


def validate_fuzzy_ff(g: FuzzyFFGains, *, dt: float = 1e-3) -> None:
    """One-line errors for gains :func:`fuzzy_ff` cannot run (concrete values only); ``dt`` [s]
    the control period the cut-off is checked against."""

    validate_fuzzy(g.fuzzy, "fuzzy")
    validate_load(g.ff_load, "ff_load")

    def conc(x):
        try:
            return np.asarray(x, dtype=float)
        except Exception:  # traced
            return None

    for f in FuzzyFFGains._fields:
        if f in ("fuzzy", "ff_load"):
            continue
        a = conc(getattr(g, f))
        if a is not None and not np.all(np.isfinite(a)):
            raise ParameterError(message(f, "finite values", a.tolist(), "pass finite gains"))
    checks = (
        ("cutoff", lambda c: (c > 0) & (c < 0.5 / dt), f"a cut-off in (0, {0.5 / dt:g}) Hz",
         f"lower it below the Nyquist rate {0.5 / dt:g} Hz, typically 2..50 Hz"),
        ("inertia", lambda a: a > 0, "a positive nominal inertia in kg m^2",
         "pass the joint's (identified) inertia"),
        ("delay", lambda d: (d == 0) | (d == 1), "0 or 1 samples",
         "pass the joint's computation delay"),
        ("gamma", lambda a: a >= 0, "an adaptation rate >= 0", "pass 0 for a fixed theta"),
        ("f_scale", lambda a: a > 0, "a positive torque scale in N m",
         "pass the model's Coulomb level"),
        ("lead", lambda a: a >= 0, "a lead >= 0 in s", "pass 0 for none"),
        ("theta", lambda a: a >= 0, "a scale >= 0", "pass e.g. 1"),
    )  # fmt: skip
    for f, ok, expected, fix in checks:
        a = conc(getattr(g, f))
        if a is not None and not np.all(ok(a)):
            raise ParameterError(message(f, expected, a.tolist(), fix))
    lo, hi = conc(g.theta_min), conc(g.theta_max)
    if lo is not None and hi is not None and not np.all(lo <= hi):
        raise ParameterError(
            message(
                "theta_min",
                f"a lower clip <= theta_max = {hi.tolist()}",
                lo.tolist(),
                "swap theta_min and theta_max",
            )
        )


def fuzzy_ff_to_dict(g: FuzzyFFGains, order: int | None = None) -> dict:
    """Plain-JSON form (``"kind": "fuzzy_ff"``, docs/formats.md)."""

    fz = g.fuzzy
    mem = (
        {"type": "gaussian", "width": float(fz.membership.width)}
        if isinstance(fz.membership, Gaussian)
        else {"type": "triangular"}
    )
    d = {"kind": "fuzzy_ff"}
    d.update({f: float(getattr(g, f)) for f in FuzzyFFGains._fields if f not in _NOT_FLOAT})
    d["fuzzy"] = {
        "nodes": np.asarray(fz.nodes, float).tolist(),
        "alpha": np.asarray(fz.alpha, float).tolist(),
        "sigma0": float(fz.sigma0),
        "d0": float(fz.d0),
        "membership": mem,
    }
    if has_load(g.ff_load):
        d["ff_load"] = load_to_dict(g.ff_load)
    if order is not None:
        d["order"] = int(order)
    return d


#: The fields of :class:`FuzzyFFGains` that are no plain number.
_NOT_FLOAT = ("fuzzy", "ff_load")


def fuzzy_ff_from_dict(d: dict, *, dt: float = 1e-3) -> FuzzyFFGains:
    """The inverse of :func:`fuzzy_ff_to_dict` (validated; ``dt`` [s] the control period)."""

    require(d, GAINS["fuzzy_ff"]["fields"], "gains", error=ParameterError)
    fz = fuzzy_from_dict(d["fuzzy"])
    defaults = FuzzyFFGains._field_defaults
    vals = {}
    for f in FuzzyFFGains._fields:
        if f in _NOT_FLOAT:
            continue
        if f == "f_scale" and f not in d:
            vals[f] = coulomb_level(fz)
            continue
        try:
            vals[f] = float(d[f]) if f in d else float(defaults[f])
        except (TypeError, ValueError):
            raise ParameterError(
                message(f"gains.{f}", "a number", d[f], f'write e.g. "{f}": 1.0')
            ) from None
    g = FuzzyFFGains(fuzzy=fz, ff_load=load_from_dict(d.get("ff_load")), **vals)
    validate_fuzzy_ff(g, dt=dt)
    return g


__all__ = [
    "fuzzy_ff_lti",
    "fuzzy_ff_outer",
    "fuzzy_ff_tuned",
    "FuzzyFFGains",
    "FuzzyFFState",
    "FuzzyFFAux",
    "fuzzy_ff",
    "fuzzy_ff_gains",
    "model_step",
    "coulomb_level",
    "validate_fuzzy_ff",
    "fuzzy_ff_to_dict",
    "fuzzy_ff_from_dict",
]


# --------------------------------------------------------------------------------------------
# In the sampled model (fricjax.design.sampled_model) and the tuner


def model_level(fz: FuzzyParams, v: float) -> float:
    """``sigma0 z_ss(v)`` [N m]: the fuzzy model's steady friction (without ``d0 v``) at the
    constant velocity ``v`` [rad/s], ``z_ss = -v / alpha(v)`` (0 at ``v = 0``)."""
    if v == 0.0:
        return 0.0
    a = float(memberships(fz.nodes, jnp.asarray(float(v)), fz.membership) @ jnp.asarray(fz.alpha))
    if not a < 0:
        raise ParameterError(
            message(
                "fuzzy.alpha",
                "alpha(v) < 0 at a moving node (a model with a steady state)",
                a,
                "identify the fuzzy model again",
            )
        )
    return float(fz.sigma0) * (-float(v) / a)


def fuzzy_ff_lti(
    gains, node, dt, order: int = 2, adaptation: bool = False, load_gain: float = 0.0, **_
) -> ControllerLTI:
    """:func:`fuzzy_ff` of ``order`` in the sampled model, linearized along the steady motion at
    ``node`` [rad/s] (``dt`` [s]).

    The feed-forward ``F_ff = theta sigma0 z + d0 v_ff`` runs on the *reference*
    (``v_ff = qd_ref + lead qdd_ref``, ``z`` driven by ``v_ff`` only): along the node's motion it
    is an exogenous signal, like ``J_ff qdd_ref``, so it is no part of the loop's linearization.
    What feeds back is the residual DOB, whose nominal model has no viscous term (``d0 v_ff`` is
    in ``F_ff``) and which pairs the motion with the command *less* its feed-forward,
    ``r = tau - F_ff = u + d_hat``: its rows are :func:`fricjax.controllers.dob_control.dob_lti`
    with ``f_v = 0``, the stored commands ``r1, r2`` being the residual ones (the plant still
    gets ``tau``, whose deviation is ``u + d_hat`` too). ``K = -(k_p, k_d)``.

    The adaptation (``gamma > 0``) feeds the error back into ``theta``:
    ``theta+ = theta - gamma dt (sigma0 z_ss / f_scale) e``, ``tau += sigma0 z_ss theta``
    (the clip inactive). With ``adaptation`` that state is added; at ``v = 0`` (``z_ss = 0``) it
    is decoupled (no input, no output) and left out. Added, it brings one eigenvalue of exactly 1
    into the closed loop at every moving node (a constant residual can be held by ``theta`` or
    by the observer's estimate alike: the observer forces ``u = 0`` at DC and the plant has no
    spring, a family of equilibria with ``e = 0`` and ``tau = 0``), and it moves the other
    eigenvalues. So the default (``adaptation=False``) is the loop with ``theta`` frozen, at any
    value: a certificate of an adaptive ``fuzzy_ff`` covers the loop for every frozen scale,
    not the adaptation's own dynamics (tests/test_registry.py measures both).

    The load feed-forward at the measured position adds ``k_L e`` to the command sent
    (``k_L = load_gain = dL_ff/dq`` [N m/rad]); the stored commands exclude it.
    """
    g = DOBGains(gains.k_p, gains.k_d, gains.inertia, 0.0, gains.cutoff, 0.0, gains.delay, 0.0)
    base = dob_lti(g, node, dt, order, load_gain=load_gain)
    names = base.names[:-2] + ("r1", "r2")
    sz = model_level(gains.fuzzy, float(node)) if adaptation else 0.0
    if not (adaptation and float(gains.gamma) > 0 and sz != 0.0):
        return base._replace(names=names)
    nc = len(names) + 1
    Ac = np.zeros((nc, nc))
    Ac[:-1, :-1] = base.Ac
    Ac[-1, -1] = 1.0
    Bcy = np.vstack([base.Bcy, [[-float(gains.gamma) * dt * sz / float(gains.f_scale), 0.0]]])
    Bcu = np.vstack([base.Bcu, [[0.0]]])
    Cc = np.hstack([base.Cc, [[sz]]])
    return make_lti(Ac, Bcy, Bcu, Cc, base.Dcy, base.Dcu, names + ("theta",))


def fuzzy_ff_outer(gains) -> list:
    """The synthesis' outer-loop candidates: the residual DOB's cut-off over 5..80 Hz."""
    return dob_outer(gains)


def fuzzy_ff_tuned(start: FuzzyFFGains) -> tuple:
    """The fields a tuner moves by default: ``k_p``, ``k_d``, ``cutoff`` and the acceleration
    feed-forward ``ff_inertia`` (where it is not 0), and of an adaptive start (``gamma > 0``)
    the initial scale ``theta`` and ``gamma``; all ``"log"`` (positive)."""
    out = [("k_p", "log"), ("k_d", "log"), ("cutoff", "log")]
    if float(start.ff_inertia) > 0:
        out.append(("ff_inertia", "log"))
    if float(start.gamma) > 0:
        out += [("theta", "log")] if float(start.theta) > 0 else []
        out.append(("gamma", "log"))
    return tuple(out)


def fuzzy_ff_preset(nominal) -> FuzzyFFGains:
    """The registry's preset (:class:`fricjax.controllers.registry.Nominal`): the defaults of
    :func:`fuzzy_ff_gains` (Table II's PD gains, a 20 Hz residual DOB, ``theta = 1``, no
    adaptation) on the joint's fuzzy model, its inertia (the DOB's and the feed-forward's) and
    delay."""
    src = nominal.joint if nominal.fuzzy is None else nominal.fuzzy
    g = fuzzy_ff_gains(
        src, inertia=float(nominal.inertia), delay=float(nominal.delay), dt=float(nominal.dt)
    )
    load = getattr(nominal, "load", None)
    return g if load is None else g._replace(ff_load=as_load(load))
