"""Controllers, each an ``(init, step)`` pair over NamedTuple gains (paper Fig. 2 and Fig. 5).

Factories are cached, so ``pd() is pd()``: the simulator is compiled once per controller kind.

Error convention: ``e = q - q_ref``, ``e_dot = qd - qd_ref`` (DESIGN.md point 3); the paper's
error is ``e_p = q_ref - q = -e``. The friction terms of the observer (``alpha(v)``, ``+v``,
``d0 v``) and the memberships use the *measured* joint velocity ``v = obs.qd``.

* :func:`pd` (Fig. 5, m = 0): ``tau = -kp e - kd e_dot + J_n qdd_ref``.
* :func:`dob` (Fig. 5, m = 1): the PD plus a disturbance observer on the nominal model
  ``J_n s^2 + f_v s`` with a binomial Q-filter ``(w_c / (s + w_c))^order``.
* :func:`proposed` (eq. 10 to 12, Fig. 2): the fuzzy friction observer with the virtual control
  ``tau*`` and ``tau = lambda tau* + F_hat``. Which signs of the printed equations are used is a
  :class:`Reading` (docs/controllers.md shows which readings are stable, and why the default
  ``"consistent"`` is the one the paper's numbers fit).

Bad gains are caught by :func:`validate_gains` (the ``*_gains`` constructors call it), before
anything is traced.
"""

from __future__ import annotations

import functools
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from fricjax.errors import FricjaxTypeError, ParameterError, ShapeError, message
from fricjax.fuzzy import PAPER_NODES, FuzzyParams, fuzzy_from_stribeck, memberships
from fricjax.simulate import Controller, Observation

# --------------------------------------------------------------------------------------------
# PD (Fig. 5, m = 0)


class PDGains(NamedTuple):
    """PD gains; ``ff_inertia`` > 0 adds acceleration feed-forward ``J_n qdd_ref``,
    ``ff_viscous`` > 0 viscous feed-forward ``f_v qd_ref``."""

    kp: float  # [N m/rad]
    kd: float  # [N m s/rad]
    ff_inertia: float = 0.0  # nominal inertia J_n for feed-forward [kg m^2]
    ff_viscous: float = 0.0  # nominal viscous coefficient f_v for feed-forward [N m s/rad]


#: Table II of the paper: K_p = 3.6 N m/rad, K_D = 0.21 N m s/rad.
TABLE2_PD = PDGains(3.6, 0.21)


class PDAux(NamedTuple):
    e: float  # tracking error [rad]


def _pd_torque(g: PDGains, obs: Observation):
    e = obs.q - obs.q_ref
    ff = g.ff_inertia * obs.qdd_ref + g.ff_viscous * obs.qd_ref
    return -g.kp * e - g.kd * (obs.qd - obs.qd_ref) + ff, e


@functools.cache
def pd() -> Controller:
    """PD control ``tau = -kp e - kd e_dot + J_n qdd_ref + f_v qd_ref`` (Fig. 5, m = 0, with the
    optional feed-forward of :class:`PDGains`). Stateless."""

    def init(gains, obs0):
        return ()

    def step(gains, state, obs):
        tau, e = _pd_torque(gains, obs)
        return state, tau, PDAux(e)

    return Controller(init, step)


# --------------------------------------------------------------------------------------------
# DOB (Fig. 5, m = 1)


class DOBGains(NamedTuple):
    """PD plus disturbance observer on the nominal model ``J_n s^2 + f_v s``.

    The observer estimates the lumped disturbance ``d = tau - J_n qdd - f_v qd`` (friction, load,
    model error) through the Q-filter ``Q(s) = (w_c / (s + w_c))^order``, ``w_c = 2 pi cutoff``,
    and the control adds it: ``tau = PD + J_ff qdd_ref + f_ff qd_ref + d_hat``. With
    ``ff_inertia = J_n`` and ``ff_viscous = f_v`` the nominal inverse model is fed forward and the
    observer (which subtracts ``f_v qd`` from the command) only carries the model's residual.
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


class DOBState(NamedTuple):
    y: jax.Array  # (order,) outputs of the cascaded first-order stages
    vlp: jax.Array  # first-order low-pass of qd, for the Q(s) s qd term [rad/s]
    tau1: jax.Array  # last command [N m]
    tau2: jax.Array  # command before it [N m]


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
    paired with the motion is the command ``delay`` samples before the last one.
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
        return DOBState(jnp.zeros((order,)), jnp.asarray(obs0.qd, dtype=float), z, z)

    def step(gains, state, obs):
        wc = 2.0 * jnp.pi * gains.cutoff
        b = jnp.exp(-wc * obs.dt)
        tau_used = jnp.where(gains.delay > 0.5, state.tau2, state.tau1)
        v = obs.qd
        # Stage 1 output at k (uses its state), then the stages advance with the inputs at k.
        d_hat = state.y[-1]
        x1 = (tau_used - gains.fv * v) - gains.inertia * wc * (v - state.vlp)
        xs = jnp.concatenate([x1[None], state.y[:-1]])
        y_new = b * state.y + (1.0 - b) * xs
        vlp_new = b * state.vlp + (1.0 - b) * v
        tau_pd, e = _pd_torque(PDGains(gains.kp, gains.kd, gains.ff_inertia, gains.ff_viscous), obs)
        tau = tau_pd + d_hat
        return DOBState(y_new, vlp_new, tau, state.tau1), tau, DOBAux(e, d_hat)

    return Controller(init, step)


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
    controller and by the linear model in :mod:`fricjax.loop_model`, so both are one code).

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
        tau = tau + gains.ff_inertia * obs.qdd_ref
        return ProposedState(z_new), tau, ProposedAux(e, state.z_hat, tau_star, F_hat, fr_hat)

    return Controller(init, step)


#: Table II's l_i on the paper's seven nodes (DESIGN.md point 6).
TABLE2_L = (0.0, -0.5, -1.5, -4.5, -1.5, 0.5, 0.0)

#: kappa_i, kappa'_i are "a small value around zero velocity and zero elsewhere" (Section III):
#: we put Table II's values on the nodes with |v_i| <= this [rad/s] (the presliding/Stribeck
#: region, below the joint's Stribeck velocity scale) and 0 on the others.
KAPPA_BAND = 0.01


def _l_on_nodes(l, nodes):
    """``l`` as given, or, when it is Table II's 7-value row and the fuzzy model has other
    nodes (e.g. refined by ``fricjax identify``), Table II's schedule ``l(v) = sum_i mu_i(v)
    l_i`` over the paper's nodes evaluated at ``nodes`` (triangular memberships: piecewise-linear
    in v, constant beyond +-0.5 rad/s). Returns ``(n,)`` [rad/(N m s)]."""
    a = np.asarray(l, dtype=float)
    nodes = np.asarray(nodes, dtype=float)
    if a.shape == (len(PAPER_NODES),) and nodes.shape != a.shape and np.allclose(a, TABLE2_L):
        return memberships(jnp.asarray(PAPER_NODES), jnp.asarray(nodes)) @ jnp.asarray(a)
    return jnp.asarray(a)


def table2_proposed(
    source=None,
    *,
    nodes=PAPER_NODES,
    l=TABLE2_L,
    kappa=0.001,
    kappa_prime=0.02,
    kappa_band=KAPPA_BAND,
    k_p=1.8,
    k_d=0.14,
    k_z=1574.9,
    lam=0.5,
    ff_inertia=0.0,
    membership=None,
) -> ProposedGains:
    """Table II's gains on a fuzzy model of a joint.

    ``source`` is a :class:`fricjax.plant.Joint` (the fuzzy model is derived from its Stribeck
    curve by :func:`fricjax.fuzzy.fuzzy_from_stribeck`, with the joint's ``sigma0``), a
    :class:`FuzzyParams` (used as is; ``nodes`` ignored), or None for
    :func:`fricjax.plant.paper_joint`. ``kappa``/``kappa_prime`` (scalars) go on the nodes with
    ``|v_i| <= kappa_band`` and 0 elsewhere, or pass ``(n,)`` arrays. On a fuzzy model with
    other nodes than the paper's seven, Table II's ``l`` row is carried over as its schedule
    ``l(v)`` evaluated at those nodes.
    """
    from fricjax.friction import LuGreParams, StribeckParams
    from fricjax.fuzzy import Triangular
    from fricjax.plant import Joint, paper_joint

    if source is None:
        source = paper_joint()
    if isinstance(source, Joint):
        fr = source.friction
        if isinstance(fr, LuGreParams):
            st, s0 = fr.stribeck, fr.sigma0
        elif isinstance(fr, FuzzyParams):
            st, s0 = None, fr.sigma0
        elif isinstance(fr, StribeckParams):
            raise FricjaxTypeError(
                message(
                    "source.friction",
                    "a LuGre or fuzzy model (one with a stiffness sigma0)",
                    "StribeckParams",
                    "pass a FuzzyParams built with fuzzy_from_stribeck",
                )
            )
        else:
            raise FricjaxTypeError(
                message(
                    "source.friction",
                    "LuGreParams or FuzzyParams",
                    type(fr).__name__,
                    "pass a FuzzyParams instead",
                )
            )
        if st is None:
            fz = fr
        else:
            fz = fuzzy_from_stribeck(st, nodes, s0, membership or Triangular())
    elif isinstance(source, FuzzyParams):
        fz = source if membership is None else source._replace(membership=membership)
    else:
        raise FricjaxTypeError(
            message(
                "source",
                "a Joint, a FuzzyParams or None",
                type(source).__name__,
                "pass fricjax.plant.paper_joint()",
            )
        )
    fz = fz._replace(nodes=jnp.asarray(fz.nodes, float), alpha=jnp.asarray(fz.alpha, float))
    n = int(np.shape(fz.nodes)[0])
    band = np.abs(np.asarray(fz.nodes)) <= kappa_band + 1e-12

    def per_node(x, name):
        a = np.asarray(x, dtype=float)
        if a.ndim == 0:
            return jnp.asarray(np.where(band, float(a), 0.0))
        return jnp.asarray(a)

    g = ProposedGains(
        float(k_p),
        float(k_d),
        float(k_z),
        float(lam),
        _l_on_nodes(l, fz.nodes),
        per_node(kappa, "kappa"),
        per_node(kappa_prime, "kappa_prime"),
        fz,
        float(ff_inertia),
    )
    if np.shape(g.l) != (n,):
        raise ShapeError(
            message(
                "l",
                f"{n} gains l_i (one per node)",
                f"{np.shape(g.l)[0]} values" if np.ndim(g.l) == 1 else np.shape(g.l),
                f"give one l_i per node of {np.asarray(fz.nodes).tolist()}",
            )
        )
    validate_gains(g)
    return g


def dob_gains(
    kp, kd, inertia, fv, cutoff, *, ff_inertia=0.0, delay=0.0, ff_viscous=0.0, dt=1e-3
) -> DOBGains:
    """Checked :class:`DOBGains` (the cut-off must be below the Nyquist rate ``1/(2 dt)``).

    ``kp`` [N m/rad], ``kd`` [N m s/rad], nominal ``inertia`` J_n [kg m^2], ``fv`` [N m s/rad],
    ``cutoff`` [Hz], ``ff_inertia`` [kg m^2], ``delay`` [samples, 0 or 1], ``ff_viscous``
    [N m s/rad], ``dt`` [s].
    """
    g = DOBGains(
        float(kp),
        float(kd),
        float(inertia),
        float(fv),
        float(cutoff),
        float(ff_inertia),
        float(delay),
        float(ff_viscous),
    )
    validate_gains(g, dt=dt)
    return g


#: Q-filter cut-off of the Table II DOB [Hz]: the best of the demo's documented sweep
#: (:data:`fricjax.demo.DOB_SWEEP_HZ`) on the built-in joint under the chatter bound.
TABLE2_DOB_CUTOFF = 20.0


def table2_dob(joint=None, *, cutoff=TABLE2_DOB_CUTOFF, ff_inertia=0.0) -> DOBGains:
    """Table II's PD gains with a DOB whose nominal model is the joint's: total inertia [kg m^2],
    viscous coefficient [N m s/rad] (0 for a friction model without one), its delay; Q-filter
    ``cutoff`` [Hz]. ``joint`` defaults to :func:`fricjax.plant.paper_joint`."""
    from fricjax.plant import paper_joint, total_inertia

    joint = paper_joint() if joint is None else joint
    fr = joint.friction
    fv = float(getattr(getattr(fr, "stribeck", fr), "fv", 0.0))
    return dob_gains(
        TABLE2_PD.kp,
        TABLE2_PD.kd,
        float(total_inertia(joint)),
        fv,
        cutoff,
        ff_inertia=ff_inertia,
        delay=float(joint.delay),
    )


def validate_gains(gains, *, dt: float = 1e-3) -> None:
    """Raise a one-line :mod:`fricjax.errors` exception for gains no controller can run.

    Checks concrete values only (call it before tracing): ``l``/``kappa``/``kappa_prime`` of the
    node count, ``lambda > 0``, finite gains, a DOB cut-off in ``(0, 1/(2 dt))`` and a positive
    nominal inertia. ``dt``: the control period [s].
    """

    def conc(x):
        try:
            return np.asarray(x, dtype=float)
        except Exception:  # traced
            return None

    def finite(name, x, fix):
        a = conc(x)
        if a is not None and not np.all(np.isfinite(a)):
            raise ParameterError(message(name, "finite values", a.tolist(), fix))

    if isinstance(gains, PDGains):
        for f in PDGains._fields:
            finite(f, getattr(gains, f), "pass finite gains")
        return
    if isinstance(gains, DOBGains):
        for f in DOBGains._fields:
            finite(f, getattr(gains, f), "pass finite gains")
        c = conc(gains.cutoff)
        nyq = 0.5 / dt
        if c is not None and not np.all((c > 0) & (c < nyq)):
            raise ParameterError(
                message(
                    "cutoff",
                    f"a Q-filter cut-off in (0, {nyq:g}) Hz "
                    f"(below the Nyquist rate of dt = {dt:g} s)",
                    c.tolist(),
                    f"lower it below {nyq:g} Hz, typically to 5..100 Hz",
                )
            )
        jn = conc(gains.inertia)
        if jn is not None and not np.all(jn > 0):
            raise ParameterError(
                message(
                    "inertia",
                    "a positive nominal inertia J_n in kg m^2",
                    jn.tolist(),
                    "pass the joint's (identified) inertia",
                )
            )
        d = conc(gains.delay)
        if d is not None and not np.all((d == 0) | (d == 1)):
            raise ParameterError(
                message("delay", "0 or 1 samples", d.tolist(), "pass the joint's computation delay")
            )
        return
    if isinstance(gains, ProposedGains):
        from fricjax.fuzzy import validate_fuzzy

        validate_fuzzy(gains.fuzzy, "fuzzy")
        nodes = conc(gains.fuzzy.nodes)
        for f in ("l", "kappa", "kappa_prime"):
            a = conc(getattr(gains, f))
            if a is None or nodes is None:
                continue
            if a.shape != nodes.shape:
                raise ShapeError(
                    message(
                        f,
                        f"shape {nodes.shape} (one value per node)",
                        f"shape {a.shape}",
                        f"give {nodes.size} values, one per node of {nodes.tolist()}",
                    )
                )
            finite(f, a, "pass finite gains")
        lam = conc(gains.lam)
        if lam is not None and not np.all(lam > 0):
            raise ParameterError(
                message(
                    "lam",
                    "lambda > 0 (eq. 11)",
                    lam.tolist(),
                    "pass a positive lambda, e.g. 0.5 (Table II)",
                )
            )
        for f in ("k_p", "k_d", "k_z", "ff_inertia"):
            finite(f, getattr(gains, f), "pass finite gains")
        return
    from fricjax.feedforward import FuzzyFFGains, validate_fuzzy_ff

    if isinstance(gains, FuzzyFFGains):
        validate_fuzzy_ff(gains, dt=dt)
        return
    raise FricjaxTypeError(
        message(
            "gains",
            "PDGains, DOBGains, ProposedGains or FuzzyFFGains",
            type(gains).__name__,
            "build gains with fricjax.control",
        )
    )


def dob_cutoff_limit(dt: float) -> float:
    """The Nyquist rate ``1/(2 dt)`` [Hz] that a Q-filter cut-off must stay below."""
    return 0.5 / dt


__all__ = [
    "PDGains",
    "TABLE2_PD",
    "pd",
    "DOBGains",
    "dob",
    "dob_gains",
    "ProposedGains",
    "Reading",
    "READINGS",
    "proposed",
    "observer_terms",
    "table2_proposed",
    "TABLE2_L",
    "KAPPA_BAND",
    "validate_gains",
    "dob_cutoff_limit",
    "gains_to_dict",
    "gains_from_dict",
    "fuzzy_from_dict",
    "controller_for",
    "controller_from_dict",
]


# --------------------------------------------------------------------------------------------
# JSON form of the gains (used by tuned_gains.json, controller.json and the tuners)


def gains_to_dict(gains, *, order: int | None = None) -> dict:
    """Plain-JSON dict of any gains NamedTuple, with its ``"kind"`` (pd, dob, proposed,
    fuzzy_ff). ``order``: the Q-filter order of a DOB / fuzzy_ff controller, written as
    ``"order"`` when given (read back by :func:`controller_from_dict`; default 2)."""
    from fricjax.feedforward import FuzzyFFGains, fuzzy_ff_to_dict
    from fricjax.fuzzy import Gaussian

    if isinstance(gains, PDGains):
        return {"kind": "pd", **{f: float(getattr(gains, f)) for f in PDGains._fields}}
    if isinstance(gains, DOBGains):
        d = {"kind": "dob", **{f: float(getattr(gains, f)) for f in DOBGains._fields}}
        if order is not None:
            d["order"] = int(order)
        return d
    if isinstance(gains, FuzzyFFGains):
        return fuzzy_ff_to_dict(gains, order)
    if isinstance(gains, ProposedGains):
        fz = gains.fuzzy
        mem = (
            {"type": "gaussian", "width": float(fz.membership.width)}
            if isinstance(fz.membership, Gaussian)
            else {"type": "triangular"}
        )
        return {
            "kind": "proposed",
            "k_p": float(gains.k_p),
            "k_d": float(gains.k_d),
            "k_z": float(gains.k_z),
            "lambda": float(gains.lam),
            "l": np.asarray(gains.l, float).tolist(),
            "kappa": np.asarray(gains.kappa, float).tolist(),
            "kappa_prime": np.asarray(gains.kappa_prime, float).tolist(),
            "ff_inertia": float(gains.ff_inertia),
            "fuzzy": {
                "nodes": np.asarray(fz.nodes, float).tolist(),
                "alpha": np.asarray(fz.alpha, float).tolist(),
                "sigma0": float(fz.sigma0),
                "d0": float(fz.d0),
                "membership": mem,
            },
        }
    raise FricjaxTypeError(
        message(
            "gains",
            "PDGains, DOBGains, ProposedGains or FuzzyFFGains",
            type(gains).__name__,
            "build gains with fricjax.control",
        )
    )


def fuzzy_from_dict(d: dict, name: str = "fuzzy") -> FuzzyParams:
    """:class:`FuzzyParams` from ``{"nodes", "alpha", "sigma0", "d0", "membership"}``."""
    from fricjax.fuzzy import Gaussian, Triangular, validate_fuzzy

    _require(d, ("nodes", "alpha", "sigma0", "d0"), name)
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


def _require(d, keys, name):
    if not isinstance(d, dict):
        raise ParameterError(
            message(
                name, "a JSON object", type(d).__name__, "see docs/controllers.md for the format"
            )
        )
    for k in keys:
        if k not in d:
            raise ParameterError(
                message(f"{name}.{k}", "a value", "nothing (missing key)", f'add "{k}" to {name}')
            )


def gains_from_dict(d: dict, *, dt: float = 1e-3):
    """The inverse of :func:`gains_to_dict` (validated; ``dt`` [s] the control period that the
    DOB cut-off is checked against)."""
    _require(d, ("kind",), "gains")
    kind = d["kind"]
    if kind == "pd":
        _require(d, ("kp", "kd"), "gains")
        g = PDGains(
            float(d["kp"]),
            float(d["kd"]),
            float(d.get("ff_inertia", 0.0)),
            float(d.get("ff_viscous", 0.0)),
        )
    elif kind == "dob":
        _require(d, ("kp", "kd", "inertia", "fv", "cutoff"), "gains")
        g = DOBGains(
            float(d["kp"]),
            float(d["kd"]),
            float(d["inertia"]),
            float(d["fv"]),
            float(d["cutoff"]),
            float(d.get("ff_inertia", 0.0)),
            float(d.get("delay", 0.0)),
            float(d.get("ff_viscous", 0.0)),
        )
    elif kind == "proposed":
        _require(d, ("k_p", "k_d", "k_z", "lambda", "l", "kappa", "kappa_prime", "fuzzy"), "gains")
        g = ProposedGains(
            float(d["k_p"]),
            float(d["k_d"]),
            float(d["k_z"]),
            float(d["lambda"]),
            jnp.asarray(d["l"], float),
            jnp.asarray(d["kappa"], float),
            jnp.asarray(d["kappa_prime"], float),
            fuzzy_from_dict(d["fuzzy"]),
            float(d.get("ff_inertia", 0.0)),
        )
    elif kind == "fuzzy_ff":
        from fricjax.feedforward import fuzzy_ff_from_dict

        return fuzzy_ff_from_dict(d, dt=dt)
    else:
        raise ParameterError(
            message(
                "gains.kind",
                "'pd', 'dob', 'proposed' or 'fuzzy_ff'",
                kind,
                "set kind to the controller the gains belong to",
            )
        )
    validate_gains(g, dt=dt)
    return g


def controller_for(gains, *, dob_order: int = 2, reading: str = "consistent") -> Controller:
    """The cached controller that runs ``gains`` (pd(), dob(order), proposed(reading) or
    :func:`fricjax.feedforward.fuzzy_ff` (order))."""
    from fricjax.feedforward import FuzzyFFGains, fuzzy_ff

    if isinstance(gains, PDGains):
        return pd()
    if isinstance(gains, DOBGains):
        return dob(dob_order)
    if isinstance(gains, FuzzyFFGains):
        return fuzzy_ff(dob_order)
    if isinstance(gains, ProposedGains):
        return proposed(reading)
    raise FricjaxTypeError(
        message(
            "gains",
            "PDGains, DOBGains, ProposedGains or FuzzyFFGains",
            type(gains).__name__,
            "build gains with fricjax.control",
        )
    )


def controller_from_dict(d: dict, *, dt: float = 1e-3) -> tuple[Controller, Any]:
    """``(controller, gains)`` from a gains dict: :func:`gains_from_dict` and the controller
    that runs them, with the Q-filter ``"order"`` of a ``dob``/``fuzzy_ff`` block (default 2)
    and the ``"reading"`` of a ``proposed`` block (default ``"consistent"``)."""
    g = gains_from_dict(d, dt=dt)
    order = d.get("order", 2)
    if not (isinstance(order, int) and not isinstance(order, bool) and order >= 1):
        raise ParameterError(
            message("gains.order", "an integer >= 1", order, 'write e.g. "order": 2')
        )
    return controller_for(g, dob_order=order, reading=d.get("reading", "consistent")), g
