"""The sampled-data model of the loop the simulator runs, per operating node (docs/lmi_model.md).

:func:`fricjax.simulate.simulate` runs, per control period ``dt``: encoder reading, filtered
backward-difference velocity, the controller's step, a one-sample delay, a zero-order-held torque
through a current-loop lag into the two-mass joint with its friction. Linearized along a motion
at the constant velocity ``v_i`` of node ``i`` (ripple and bias exogenous, the controller's fuzzy
memberships frozen at the node), one period is an exact linear map

    x[k+1] = A x[k] + B u[k] + Bw w[k],    y[k] = C x[k],    u[k] = K y[k],

with the *natural* state (deviations from the node's motion, SI units)

    x = (q, qd, [q_link, qd_link], [z], [tau_m], tau_prev, q_prev, [vf_prev], x_c, [n_enc])

* ``q, qd`` motor position and velocity; ``q_link, qd_link`` the link (compliant joint only);
* ``z`` the friction's internal state (LuGre/Dahl/fuzzy), linearized at its steady state
  ``z_ss(v_i)``: ``z' = s qd - r z`` with ``r = a(v_i)``, ``s = v_i g'(v_i)/g(v_i)``; where
  ``r dt >= QUASI_STATIC`` it is eliminated (``z' = 0``: the friction is the slope of its steady
  state) -- at ``v = 0`` it is the bristle spring ``z' = qd``;
* ``tau_m`` the torque behind the current-loop lag (``tau_m' = (tau_app - tau_m) / T``);
* ``tau_prev`` the last command (the one-sample delay; kept without a delay too, for the
  chatter output ``tau_cmd - tau_prev``);
* ``q_prev``, ``vf_prev`` the encoder reading and the filtered velocity of the last period;
* ``x_c`` the controller's own states (:data:`KINDS`);
* ``n_enc`` the encoder's quantization noise of this period (variance ``res^2/12``), kept as a
  state driven by the next sample's noise so that ``y`` has no direct feed-through.

The mechanics (plant, friction, lag) are discretized *exactly* under the zero-order hold
(``expm`` of the augmented continuous model over ``dt``); the sensor, the delay and the
controller are already discrete. ``y = (e, v)``: the encoder reading and the filtered velocity,
``v = beta vf_prev + (1 - beta)(q_meas - q_prev) / dt``. ``u`` is what the gains ``K (1, 2)``
multiply: ``u = K y``.

A controller kind brings one function ``lti(gains, node, dt, order) -> ControllerLTI`` (discrete
``x_c+ = Ac x_c + Bcy y + Bcu u``, ``tau_cmd = Cc x_c + Dcy y + Dcu u``), written next to its
controller, and the two gains ``K`` sets: its ``lti`` and ``feedback`` in
:mod:`fricjax.controllers.registry`, read here as :data:`KINDS`.
:func:`fricjax.design.sampled_model.period_map` is one period of the simulator's own code
(tests check it against :func:`fricjax.simulate.simulate` and its ``jax.jacfwd`` against these
matrices).

A position-dependent load (:attr:`fricjax.plant.Joint.load`) is linearized at a given position
(``load_q``: a stiffness ``dL/dq`` on the link; the corners of
:mod:`fricjax.design.sampled_vertices` take :func:`load_positions`), the controller's load
feed-forward at the measured position by its ``lti``'s ``load_gain``.

Over 500 lines: the plant's discrete model (mechanics, friction, lag, sensor, delay, noise),
the mismatch box and one period of the simulator's own code, which the tests check together.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping
from functools import partial
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from fricjax.controllers import registry
from fricjax.controllers.dob_control import dob_lti
from fricjax.controllers.feedforward import fuzzy_ff_lti
from fricjax.controllers.fuzzy_observer import proposed_lti
from fricjax.controllers.load_ff import has_load, load_gain
from fricjax.controllers.pd_control import pd_lti
from fricjax.controllers.registry import ControllerLTI
from fricjax.errors import FricjaxTypeError, ParameterError, message
from fricjax.friction import DahlParams, LuGreParams, StribeckParams, _rate
from fricjax.fuzzy import FuzzyParams, Triangular, memberships
from fricjax.plant import plant_substep
from fricjax.reference import paper_reference
from fricjax.sensor import filter_coefficient, quantize, velocity_filter
from fricjax.simulate import Observation

__all__ = [
    "ControllerLTI",
    "KINDS",
    "Kind",
    "kind_of",
    "pd_lti",
    "dob_lti",
    "proposed_lti",
    "fuzzy_ff_lti",
    "friction_linear",
    "plant_continuous",
    "plant_discrete",
    "zoh",
    "SampledModel",
    "sampled_model",
    "BOX_PARAMETERS",
    "LOAD",
    "load_positions",
    "scale_joint",
    "box_corners",
    "default_box",
    "node_weights",
    "period_map",
]

#: The friction state is eliminated (quasi-static) where its rate ``r dt`` reaches this.
QUASI_STATIC = 5.0


class Kind(NamedTuple):
    """A controller kind as the sampled model sees it: its frozen-node model and its gains <-> ``K``
    map (read from :mod:`fricjax.controllers.registry`)."""

    lti: Callable[..., ControllerLTI]  # (gains, node velocity, dt, order=2)
    to_K: Callable[[Any], np.ndarray]  # gains -> K (1, 2)
    from_K: Callable[[Any, Any], Any]  # (gains, K) -> gains


class _Kinds(Mapping):
    """name -> :class:`Kind` of every registered controller kind with a sampled model, read
    live from :mod:`fricjax.controllers.registry` (a kind registered later is in it too)."""

    def __getitem__(self, name):

        if name not in registry.names("lti", "feedback"):
            raise KeyError(name)
        k = registry.get(name)
        return Kind(k.lti, partial(registry.to_K, k), partial(registry.from_K, k))

    def __iter__(self):

        return iter(registry.names("lti", "feedback"))

    def __len__(self):
        return len(tuple(iter(self)))


#: Every linear feedback of fricjax: name -> :class:`Kind`, the registry's kinds with an
#: ``lti`` (:mod:`fricjax.controllers.registry`).
KINDS: Mapping = _Kinds()


def kind_of(gains) -> str:
    """The :data:`KINDS` name of a gains NamedTuple (the registry's kind of its type)."""

    return registry.kind_of(gains, "lti", "feedback").name


# --- the plant at a node -------------------------------------------------------------------


class FrictionLinear(NamedTuple):
    """Friction linearized at ``(v_i, z_ss)``: ``z' = s qd - r z``, ``F = Fz z + Fv qd``
    (``dynamic`` False: no state, ``F = Fv qd``)."""

    dynamic: bool
    r: float  # [1/s]
    s: float  # [-]
    Fz: float  # [N m/rad]
    Fv: float  # [N m s/rad]
    Fq: float = 0.0  # [N m/rad]: the anchored bristle spring (z = q - anchor) at v = 0


def _level(st, v):
    """``(g(v), g'(v))`` of a Stribeck map (numpy)."""
    pos = v >= 0
    fc = st.fc_pos if pos else st.fc_neg
    fs = st.fs_pos if pos else st.fs_neg
    x = abs(v / st.vs)
    if x <= 0:
        return float(fs), 0.0
    # in logs: x^delta overflows a float far above the Stribeck velocity (an identified vs of
    # nanometres per second, delta of tens), where the map is its Coulomb level, flat
    lx = float(st.delta) * math.log(x)
    ex = math.exp(-math.exp(lx)) if lx < 700.0 else 0.0
    g = fc + (fs - fc) * ex
    dg = 0.0
    if ex > 0.0:  # d/dv of exp(-x^delta): -delta x^(delta-1) exp(-x^delta) sign(v) / vs
        w = math.exp(lx - math.exp(lx) - math.log(x)) if lx - math.log(x) < 700.0 else 0.0
        dg = -(fs - fc) * st.delta * w * math.copysign(1.0, v) / st.vs
    return float(g), float(dg)


def friction_linear(fr, v: float, dt: float, quasi_static: bool = True) -> FrictionLinear:
    """Linearize a friction model of :mod:`fricjax.friction` at the steady motion ``v``
    [rad/s]: ``r = a(v)``, ``s = d/dv (v - a(v) z)`` at ``z_ss = v / a(v)`` (0 at ``v = 0``)."""

    v = float(v)
    if isinstance(fr, StribeckParams):
        g, dg = _level(fr, v)
        slope = (dg * math.copysign(1.0, v) if v != 0 else 0.0) + float(fr.fv)
        return FrictionLinear(False, 0.0, 0.0, 0.0, slope)
    if isinstance(fr, LuGreParams):
        g, dg = _level(fr.stribeck, v)
        s0, s1, s2 = float(fr.sigma0), float(fr.sigma1), float(fr.stribeck.fv)
        r = s0 * abs(v) / g
        s = v * dg / g if v != 0 else 1.0  # at v = 0 (z_ss = 0) the bristle is z' = v
        Fz, Fv = s0 - s1 * r, s1 * s + s2
    elif isinstance(fr, DahlParams):
        r, s = float(fr.sigma0) * abs(v) / float(fr.fc), 0.0 if v != 0 else 1.0
        Fz, Fv = float(fr.sigma0), 0.0
    elif isinstance(fr, FuzzyParams):
        r = float(_rate(fr, jnp.asarray(v)))
        z0 = v / r if r > 0 else 0.0
        s = float(jax.grad(lambda x: x - _rate(fr, x) * z0)(jnp.asarray(v)))
        Fz, Fv = float(fr.sigma0), float(fr.d0)
    else:
        raise FricjaxTypeError(
            message("friction", "a fricjax.friction model", type(fr).__name__, "see friction.py")
        )
    if quasi_static and r * dt >= QUASI_STATIC:
        return FrictionLinear(False, r, s, 0.0, Fz * s / r + Fv)
    if quasi_static and r == 0 and s == 1:
        # z' = qd: z - q is a constant (where the bristles anchored), an exogenous offset of
        # the torque; what is left is the spring sigma0 q (a marginal mode at 1 removed)
        return FrictionLinear(False, 0.0, 1.0, 0.0, Fv, Fz)
    return FrictionLinear(True, r, s, Fz, Fv)


def _plant_continuous(joint, fl: FrictionLinear, load_q=None):
    """Continuous ``(Ap, Bp, names)`` of the mechanics + friction (+ lag state ``tau_m``);
    input: the applied torque. ``load_q`` [rad]: the position the joint's load is linearized
    at (its stiffness ``dL/dq`` on the link, where the load acts); None: no load term."""
    J = float(joint.inertia)
    tr = joint.transmission
    names = ["q", "qd"]
    if tr is not None:
        names += ["q_link", "qd_link"]
    if fl.dynamic:
        names += ["z"]
    lag = float(joint.current_lag)
    if lag > 0:
        names += ["tau_m"]
    n = len(names)
    ix = {nm: k for k, nm in enumerate(names)}
    A = np.zeros((n, n))
    B = np.zeros((n, 1))
    iq, iv = ix["q"], ix["qd"]
    A[iq, iv] = 1.0
    A[iv, iv] -= fl.Fv / J
    A[iv, iq] -= fl.Fq / J
    if fl.dynamic:
        A[iv, ix["z"]] -= fl.Fz / J
        A[ix["z"], iv] = fl.s
        A[ix["z"], ix["z"]] = -fl.r
    if tr is not None:
        k, c, Jl = float(tr.stiffness), float(tr.damping), float(tr.link_inertia)
        il, ild = ix["q_link"], ix["qd_link"]
        A[iv, iq] -= k / J
        A[iv, il] += k / J
        A[iv, iv] -= c / J
        A[iv, ild] += c / J
        A[il, ild] = 1.0
        A[ild, iq] = k / Jl
        A[ild, il] = -k / Jl
        A[ild, iv] = c / Jl
        A[ild, ild] = -c / Jl
    if load_q is not None and has_load(joint.load):
        kl = load_gain(joint.load, float(load_q))  # J qdd = ... - L(q): a stiffness dL/dq
        if tr is None:
            A[iv, iq] -= kl / J
        else:
            A[ix["qd_link"], ix["q_link"]] -= kl / float(tr.link_inertia)
    if lag > 0:
        it = ix["tau_m"]
        A[iv, it] = 1.0 / J
        A[it, it] = -1.0 / lag
        B[it, 0] = 1.0 / lag
    else:
        B[iv, 0] = 1.0 / J
    return A, B, names


def plant_continuous(joint, node: float, dt: float, quasi_static: bool = True, load_q=None):
    """``(Ap, Bp, names)``: the continuous mechanics, friction and lag at ``node``, the load
    linearized at the position ``load_q`` [rad] (None: without it)."""
    fl = friction_linear(joint.friction, node, dt, quasi_static)
    return _plant_continuous(joint, fl, load_q)


def plant_discrete(joints, node: float, dt: float, quasi_static: bool = True, positions=None):
    """``[(Phi, Gamma, names)]`` of each joint at ``node``: one batched ``expm`` per shape;
    ``positions``: per joint the position its load is linearized at (None: without it)."""
    positions = [None] * len(joints) if positions is None else list(positions)
    cont = [plant_continuous(j, node, dt, quasi_static, q) for j, q in zip(joints, positions)]
    out = [None] * len(cont)
    groups: dict = {}
    for k, (_, _, nm) in enumerate(cont):
        groups.setdefault(tuple(nm), []).append(k)
    for nm, ks in groups.items():
        Phi, Gam = zoh(np.stack([cont[k][0] for k in ks]), np.stack([cont[k][1] for k in ks]), dt)
        for k, P, G in zip(ks, Phi, Gam):
            out[k] = (P, G, list(nm))
    return out


def zoh(A, B, dt):
    """Exact zero-order-hold discretization ``(Phi, Gamma)`` of ``x' = A x + B u`` over ``dt``
    (one ``expm`` of the augmented matrix; scipy). Stacked ``A (..., n, n)`` work too."""
    from scipy.linalg import expm

    n, m = B.shape[-2:]
    M = np.zeros(A.shape[:-2] + (n + m, n + m))
    M[..., :n, :n] = A * dt
    M[..., :n, n:] = B * dt
    E = expm(M)
    return E[..., :n, :n], E[..., :n, n:]


class SampledModel(NamedTuple):
    """One vertex: ``x+ = A x + B u + Bw w``, ``y = C x``, chatter ``d = Cd x + Dd u``
    (``tau_cmd - tau_prev``), error ``e = Ce x`` (true motor position deviation).

    ``w = (torque noise, encoder noise, torque disturbance)`` each of unit variance (scaled by
    the joint's noise RMS; the disturbance is a unit white torque at the motor).
    """

    A: np.ndarray  # (n, n)
    B: np.ndarray  # (n, 1)
    Bw: np.ndarray  # (n, 3)
    C: np.ndarray  # (2, n)
    Cd: np.ndarray  # (1, n)
    Dd: np.ndarray  # (1, 1)
    Ce: np.ndarray  # (1, n)
    names: tuple
    dt: float
    node: float

    def closed(self, K):
        """``A + B K C`` for ``K (1, 2)``."""
        return self.A + self.B @ np.asarray(K, float).reshape(1, 2) @ self.C


def sampled_model(
    joint,
    lti: ControllerLTI,
    node: float,
    dt: float,
    *,
    quasi_static: bool = True,
    encoder_noise: bool = True,
    plant=None,
) -> SampledModel:
    """The sampled loop of ``joint`` with the controller ``lti`` at node velocity ``node``
    [rad/s], period ``dt`` [s]: module docstring. ``quasi_static`` eliminates a fast friction
    state; ``encoder_noise`` adds the noise state ``n_enc``; ``plant`` an already discretized
    ``(Phi, Gamma, names)`` of :func:`plant_discrete` (to batch the ``expm``), or a stack of
    them ``(Phi (m, p, p), Gamma (m, p, 1), names)`` of joints that differ only in their
    mechanics and friction (a box's corners): then ``A``, ``B``, ``Bw`` get the leading axis
    ``m`` (the sensor, delay and noise rows are shared)."""
    if plant is None:
        plant = plant_discrete([joint], node, dt, quasi_static)[0]
    Phi, Gam, pnames = plant
    npl = len(pnames)
    beta = math.exp(-2.0 * math.pi * float(joint.sensor.velocity_cutoff) * dt)
    names = list(pnames) + ["tau_prev", "q_prev"]
    if beta > 0:
        names.append("vf_prev")
    nc = len(lti.names)
    names += [f"c:{s}" for s in lti.names]
    if encoder_noise:
        names.append("n_enc")
    n = len(names)
    ix = {nm: k for k, nm in enumerate(names)}
    c0 = ix[f"c:{lti.names[0]}"] if nc else n
    # measured outputs y = (q_meas, v) as rows over x
    C = np.zeros((2, n))
    C[0, ix["q"]] = 1.0
    if encoder_noise:
        C[0, ix["n_enc"]] = 1.0
    C[1] = (1 - beta) / dt * (C[0] - np.eye(n)[ix["q_prev"]])
    if beta > 0:
        C[1, ix["vf_prev"]] = beta
    # tau_cmd = Cc xc + Dcy y + Dcu u  -> rows over x, and the coefficient of u
    Ctau = lti.Dcy @ C
    Ctau[:, c0 : c0 + nc] += lti.Cc
    Dtau = lti.Dcu
    # applied torque
    delay = float(joint.delay) > 0.5
    if delay:
        Capp, Dapp = np.eye(n)[[ix["tau_prev"]]], np.zeros((1, 1))
    else:
        Capp, Dapp = Ctau, Dtau
    lead = Phi.shape[:-2]  # () or (m,): a stack of plants
    A = np.zeros(lead + (n, n))
    B = np.zeros(lead + (n, 1))
    A[..., :npl, :npl] = Phi
    A[..., :npl, :] += Gam @ Capp
    B[..., :npl, :] = Gam @ Dapp
    A[..., ix["tau_prev"], :] = Ctau[0]
    B[..., ix["tau_prev"], :] = Dtau[0]
    A[..., ix["q_prev"], :] = C[0]
    if beta > 0:
        A[..., ix["vf_prev"], :] = C[1]
    if nc:
        A[..., c0 : c0 + nc, :] = lti.Bcy @ C
        A[..., c0 : c0 + nc, c0 : c0 + nc] += lti.Ac
        B[..., c0 : c0 + nc, :] = lti.Bcu
    # noises: torque noise (RMS torque_noise) into the plant, encoder noise into n_enc
    res = 2 * math.pi / float(joint.sensor.counts_per_rev)
    Bw = np.zeros(lead + (n, 3))
    Bw[..., :npl, 0] = Gam[..., 0] * float(joint.torque_noise)
    if encoder_noise:
        Bw[..., ix["n_enc"], 1] = res / math.sqrt(12.0) if math.isfinite(res) else 0.0
    Bw[..., :npl, 2] = Gam[..., 0]
    Cd = Ctau - np.eye(n)[[ix["tau_prev"]]]
    Ce = np.eye(n)[[ix["q"]]]
    return SampledModel(A, B, Bw, C, Cd, Dtau.copy(), Ce, tuple(names), float(dt), float(node))


# --- mismatch box over the sweep's parameters -----------------------------------------------

#: The sweep parameters (fricjax/sweep/ names) that enter the sampled model.
BOX_PARAMETERS = (
    "inertia",
    "link_inertia",
    "stiffness",
    "gear_damping",
    "coulomb",
    "static",
    "viscous",
    "stribeck_velocity",
    "sigma0",
    "sigma1",
)


#: The box's name of the position-dependent load's magnitude (every Fourier coefficient scaled
#: by one factor; in a box only where the joint has a load).
LOAD = "load"


def load_positions(load) -> tuple:
    """The positions [rad] where the load's stiffness ``dL/dq`` is largest and smallest (the
    load's linearization the vertices take, :mod:`fricjax.design.sampled_vertices`): exact for
    one harmonic (gravity: ``dL/dq = R cos(q + phi)``, extreme at ``-phi`` and ``pi - phi``),
    the extremes over 4096 positions per revolution otherwise; ``()`` for no load."""
    if not has_load(load):
        return ()
    if len(load.sin) == 1:
        phi = math.atan2(float(load.cos[0]), float(load.sin[0]))
        return (-phi, math.pi - phi)
    q = np.linspace(-math.pi, math.pi, 4096, endpoint=False)
    k = np.array([load_gain(load, x) for x in q])
    return (float(q[np.argmax(k)]), float(q[np.argmin(k)]))


def scale_joint(joint, factors: dict):
    """``joint`` with each named parameter (:data:`BOX_PARAMETERS`, and :data:`LOAD`: the load's
    coefficients) multiplied by its factor (two-sided levels on both sides, as the sweep's
    ``perturb`` does for a relative draw)."""

    unknown = sorted(set(factors) - set(BOX_PARAMETERS) - {LOAD})
    if unknown:
        raise ParameterError(
            message("box", f"names from {list(BOX_PARAMETERS)}", unknown, "remove the others")
        )
    f = {k: float(v) for k, v in factors.items()}
    j = joint._replace(inertia=float(joint.inertia) * f.get("inertia", 1.0))
    if LOAD in f and has_load(j.load):
        c = f[LOAD]
        j = j._replace(
            load=type(j.load)(
                tuple(float(x) * c for x in j.load.sin), tuple(float(x) * c for x in j.load.cos)
            )
        )
    tr = j.transmission
    if tr is not None:
        j = j._replace(
            transmission=tr._replace(
                link_inertia=float(tr.link_inertia) * f.get("link_inertia", 1.0),
                stiffness=float(tr.stiffness) * f.get("stiffness", 1.0),
                damping=float(tr.damping) * f.get("gear_damping", 1.0),
            )
        )
    fr = j.friction
    st = fr.stribeck if isinstance(fr, LuGreParams) else fr
    if isinstance(st, StribeckParams):
        c, s = f.get("coulomb", 1.0), f.get("static", 1.0)
        st = st._replace(
            fc_pos=float(st.fc_pos) * c,
            fc_neg=float(st.fc_neg) * c,
            fs_pos=float(st.fs_pos) * s,
            fs_neg=float(st.fs_neg) * s,
            vs=float(st.vs) * f.get("stribeck_velocity", 1.0),
            fv=float(st.fv) * f.get("viscous", 1.0),
        )
        if isinstance(fr, LuGreParams):
            fr = fr._replace(
                stribeck=st,
                sigma0=float(fr.sigma0) * f.get("sigma0", 1.0),
                sigma1=float(fr.sigma1) * f.get("sigma1", 1.0),
            )
        else:
            fr = st
        j = j._replace(friction=fr)
    return j


def box_sides(w) -> tuple[float, float]:
    """``(down, up)`` [-] of a box entry: a relative half-width ``w`` (the value within
    ``nominal * [1 - w, 1 + w]``) or a pair ``[down, up]`` (within ``nominal * [1 - down, 1 +
    up]``: an identified interval that is not symmetric, e.g. a profile likelihood's)."""
    if isinstance(w, (list, tuple)):
        return float(w[0]), float(w[1])
    return float(w), float(w)


def box_entry(down: float, up: float):
    """The box entry of ``(down, up)``: a half-width where both sides agree, else the pair."""
    return float(down) if down == up else [float(down), float(up)]


def box_corners(box: dict) -> list[dict]:
    """Every corner of ``box`` (name -> :func:`box_sides` entry): a list of factor dicts, the
    nominal (all 1) first."""
    names = sorted(box)
    sides = {nm: box_sides(box[nm]) for nm in names}
    out = [dict.fromkeys(names, 1.0)]
    for signs in itertools.product((0, 1), repeat=len(names)):
        out.append(
            {nm: 1.0 + sides[nm][1] if s else 1.0 - sides[nm][0] for nm, s in zip(names, signs)}
        )
    return out


def default_box(width: float = 0.2, joint=None) -> dict:
    """The sweep's default spec (``tune.sweep.default_spec``) restricted to the parameters of
    the sampled model: every :data:`BOX_PARAMETERS` entry at ``+-width``, and the load's
    magnitude (:data:`LOAD`) where ``joint`` has a position-dependent load."""
    out = dict.fromkeys(BOX_PARAMETERS, float(width))
    if joint is not None and has_load(getattr(joint, "load", None)):
        out[LOAD] = float(width)
    return out


def node_weights(nodes, reference=None, t0: float = 0.5, membership=None) -> np.ndarray:
    """The time share of each node ``(n,)`` [-]: the mean membership ``mu_i(qd_ref(t))`` over
    the reference's scored window from ``t0`` [s] (default
    :func:`fricjax.reference.paper_reference`); ``nodes`` ``(n,)`` [rad/s]."""

    ref = paper_reference() if reference is None else reference
    t = np.asarray(ref.t)
    mu = np.asarray(
        memberships(
            jnp.asarray(nodes, float), jnp.asarray(ref.qd)[t >= t0], membership or Triangular()
        )
    )
    return mu.mean(axis=0)


# --- one period of the simulator's own code (for the tests and jacfwd) ----------------------


def period_map(joint, controller, gains, *, dt: float = 1e-3, substeps: int = 10):
    """``step(carry, row) -> (carry, tau_cmd)``: one control period exactly as
    :func:`fricjax.simulate.simulate` runs it (same primitives, same order; no divergence
    bookkeeping). ``carry = (PlantState, q_meas_prev, qd_filt, tau_prev, tau_lag, ctrl)``,
    ``row = (t, q_ref, qd_ref, qdd_ref, noise, disturbance)``."""

    h = dt / substeps
    beta = filter_coefficient(joint.sensor.velocity_cutoff, dt)
    lag_gain = jnp.where(
        joint.current_lag > 0,
        -jnp.expm1(-h / jnp.where(joint.current_lag > 0, joint.current_lag, 1.0)),
        1.0,
    )

    def step(c, row):
        p, qmp, qdf, tprev, tlag, ctrl = c
        t, qr, qdr, qddr, nz, dist = row
        q_meas = quantize(p.q, joint.sensor.counts_per_rev)
        qd_meas = velocity_filter(qdf, q_meas, qmp, beta, dt)
        obs = Observation(t, jnp.asarray(dt), q_meas, qd_meas, qr, qdr, qddr)
        ctrl, tau_cmd, _ = controller.step(gains, ctrl, obs)
        tau_sent = jnp.where(joint.delay > 0.5, tprev, tau_cmd)
        tau_app = jnp.clip(tau_sent, -joint.torque_limit, joint.torque_limit) + nz + dist

        def substep(_, sub):
            state, tau_m = sub
            tau_m = tau_m + lag_gain * (tau_app - tau_m)
            state, _f = plant_substep(joint, state, tau_m, h)
            return state, tau_m

        new, tau_m = jax.lax.fori_loop(0, substeps, substep, (p, tlag))
        return (new, q_meas, qd_meas, tau_cmd, tau_m, ctrl), tau_cmd

    return step
