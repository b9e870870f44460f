"""Gain presets: the paper's Table II for PD, DOB and the proposed controller (``table2_*``)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from fricjax.controllers.dob_control import DOBGains
from fricjax.controllers.fuzzy_observer import ProposedGains
from fricjax.controllers.load_ff import with_load
from fricjax.controllers.pd_control import PDGains
from fricjax.controllers.registry import Nominal
from fricjax.controllers.validation import validate_gains
from fricjax.errors import FricjaxTypeError, ShapeError, message
from fricjax.friction import LuGreParams, StribeckParams
from fricjax.fuzzy import PAPER_NODES, FuzzyParams, Triangular, fuzzy_from_stribeck, memberships
from fricjax.plant import Joint, paper_joint, total_inertia

__all__ = ["TABLE2_PD", "dob_gains", "table2_proposed", "TABLE2_L", "KAPPA_BAND"]


#: Table II of the paper: K_p = 3.6 N m/rad, K_D = 0.21 N m s/rad.
TABLE2_PD = PDGains(3.6, 0.21)


#: Table II's l_i on the paper's seven nodes (docs/design.md point 6).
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
    kp,
    kd,
    inertia,
    fv,
    cutoff,
    *,
    ff_inertia=0.0,
    delay=0.0,
    ff_viscous=0.0,
    observer_ff=0.0,
    dt=1e-3,
) -> DOBGains:
    """Checked :class:`DOBGains` (the cut-off must be below the Nyquist rate ``1/(2 dt)``).

    ``kp`` [N m/rad], ``kd`` [N m s/rad], nominal ``inertia`` J_n [kg m^2], ``fv`` [N m s/rad],
    ``cutoff`` [Hz], ``ff_inertia`` [kg m^2], ``delay`` [samples, 0 or 1], ``ff_viscous``
    [N m s/rad], ``observer_ff`` 0 (the observer's ``f_v`` on the measured velocity) or 1 (on
    the reference velocity; :class:`DOBGains`), ``dt`` [s].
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
        float(observer_ff),
    )
    validate_gains(g, dt=dt)
    return g


#: Q-filter cut-off of the Table II DOB [Hz]: the best of the demo's documented sweep
#: (:data:`fricjax.app.demo.DOB_SWEEP_HZ`) on the built-in joint under the chatter bound.
TABLE2_DOB_CUTOFF = 20.0


def table2_dob(joint=None, *, cutoff=TABLE2_DOB_CUTOFF, ff_inertia=0.0) -> DOBGains:
    """Table II's PD gains with a DOB whose nominal model is the joint's: total inertia [kg m^2],
    viscous coefficient [N m s/rad] (0 for a friction model without one), its delay; Q-filter
    ``cutoff`` [Hz]. ``joint`` defaults to :func:`fricjax.plant.paper_joint`."""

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


# --------------------------------------------------------------------------------------------
# The presets of the registry (fricjax.controllers.registry.Kind.preset): Table II on a joint


def nominal_of(joint, dt: float = 1e-3):
    """The :class:`fricjax.controllers.registry.Nominal` of a :class:`fricjax.plant.Joint`: its
    total inertia [kg m^2], viscous coefficient [N m s/rad] (0 for a friction model without
    one), delay [samples], ``dt`` [s]; the fuzzy model is derived from the joint by each preset
    (``fuzzy`` None, ``joint`` the joint)."""

    fr = joint.friction
    fv = float(getattr(getattr(fr, "stribeck", fr), "fv", 0.0))
    load = getattr(joint, "load", None)
    return Nominal(
        float(total_inertia(joint)), fv, None, float(joint.delay), float(dt), joint, load
    )


def _fuzzy_source(nominal):
    return nominal.joint if nominal.fuzzy is None else nominal.fuzzy


def pd_preset(nominal) -> PDGains:
    """Table II's PD with the acceleration feed-forward of the joint's inertia (and of its load,
    :mod:`fricjax.controllers.load_ff`, where ``nominal.load`` has one; so for every preset)."""
    return with_load(TABLE2_PD._replace(ff_inertia=float(nominal.inertia)), nominal.load)


def dob_preset(nominal) -> DOBGains:
    """Table II's PD with a DOB on the joint's nominal model (inertia, viscous term, delay),
    Table II's cut-off and the acceleration feed-forward of the inertia."""
    J = float(nominal.inertia)
    g = dob_gains(
        TABLE2_PD.kp,
        TABLE2_PD.kd,
        J,
        float(nominal.fv),
        TABLE2_DOB_CUTOFF,
        ff_inertia=J,
        delay=float(nominal.delay),
        dt=float(nominal.dt),
    )
    return with_load(g, nominal.load)


def proposed_preset(nominal) -> ProposedGains:
    """Table II's observer on the joint's fuzzy model (:func:`table2_proposed`) with the
    acceleration feed-forward of its inertia."""
    g = table2_proposed(_fuzzy_source(nominal), ff_inertia=float(nominal.inertia))
    return with_load(g, nominal.load)
