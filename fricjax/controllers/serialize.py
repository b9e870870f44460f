"""Controller gains to and from plain dicts (JSON), and ``controller_for(gains)``: the controller
that runs given gains. Each kind's own form is its ``to_dict``/``from_dict`` in the registry
(:mod:`fricjax.controllers.registry`); the ones of pd, dob and proposed are here.
"""

from __future__ import annotations

from typing import Any

import jax.numpy as jnp
import numpy as np

from fricjax.controllers import registry
from fricjax.controllers.dob_control import OBSERVER_FF, DOBGains
from fricjax.controllers.fuzzy_observer import ProposedGains, fuzzy_from_dict
from fricjax.controllers.load_ff import has_load, load_from_dict, load_to_dict
from fricjax.controllers.pd_control import PDGains
from fricjax.controllers.validation import validate_gains
from fricjax.errors import ParameterError, message
from fricjax.formats import GAINS, require
from fricjax.fuzzy import Gaussian
from fricjax.simulate import Controller

__all__ = ["gains_to_dict", "gains_from_dict", "controller_for", "controller_from_dict"]


# --------------------------------------------------------------------------------------------
# JSON form of the gains (used by tuned_gains.json, controller.json and the tuners)


def gains_to_dict(gains, *, order: int | None = None) -> dict:
    """Plain-JSON dict of any registered gains NamedTuple, with its ``"kind"`` (pd, dob,
    proposed, fuzzy_ff, ...). ``order``: the Q-filter order of a DOB / fuzzy_ff controller,
    written as ``"order"`` when given (read back by :func:`controller_from_dict`; default 2)."""
    return registry.kind_of(gains).to_dict(gains, order)


def gains_from_dict(d: dict, *, dt: float = 1e-3):
    """The inverse of :func:`gains_to_dict` (validated; ``dt`` [s] the control period that the
    DOB cut-off is checked against)."""
    require(d, ("kind",), "gains", error=ParameterError)
    kind = d["kind"]
    if not (isinstance(kind, str) and kind in registry.names()):
        raise ParameterError(
            message(
                "gains.kind",
                " or ".join(repr(n) for n in registry.names()),
                kind,
                "set kind to the controller the gains belong to",
            )
        )
    require(d, GAINS[kind]["fields"], "gains", error=ParameterError)
    return registry.get(kind).from_dict(d, dt=dt)


def controller_for(gains, *, dob_order: int = 2, reading: str = "consistent") -> Controller:
    """The cached controller that runs ``gains`` (pd(), dob(order), proposed(reading),
    :func:`fricjax.controllers.feedforward.fuzzy_ff` (order), or a registered kind's)."""
    return registry.kind_of(gains).controller(order=dob_order, reading=reading)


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


# --------------------------------------------------------------------------------------------
# The JSON forms of pd, dob and proposed (docs/formats.md, "Gains")


def fuzzy_to_dict(fz) -> dict:
    """The ``"fuzzy"`` block of a gains dict (nodes, alpha, sigma0, d0, membership)."""

    mem = (
        {"type": "gaussian", "width": float(fz.membership.width)}
        if isinstance(fz.membership, Gaussian)
        else {"type": "triangular"}
    )
    return {
        "nodes": np.asarray(fz.nodes, float).tolist(),
        "alpha": np.asarray(fz.alpha, float).tolist(),
        "sigma0": float(fz.sigma0),
        "d0": float(fz.d0),
        "membership": mem,
    }


def _with_load(d: dict, g) -> dict:
    """``d`` with ``"ff_load"`` where ``g``'s load feed-forward has harmonics (else as before)."""
    if has_load(g.ff_load):
        d["ff_load"] = load_to_dict(g.ff_load)
    return d


def pd_to_dict(g: PDGains, order: int | None = None) -> dict:
    """``{"kind": "pd", kp, kd, ff_inertia, ff_viscous, ["ff_load"]}`` (``order`` unused)."""
    d = {"kind": "pd", **{f: float(getattr(g, f)) for f in PDGains._fields if f != "ff_load"}}
    return _with_load(d, g)


def dob_to_dict(g: DOBGains, order: int | None = None) -> dict:
    """``{"kind": "dob", <every field>, ["ff_load"], ["order"]}`` (``observer_ff`` by its name,
    ``"measured"`` or ``"reference"``)."""
    d = {"kind": "dob", **{f: float(getattr(g, f)) for f in DOBGains._fields if f != "ff_load"}}
    d["observer_ff"] = OBSERVER_FF[int(float(g.observer_ff) > 0.5)]
    _with_load(d, g)
    if order is not None:
        d["order"] = int(order)
    return d


def proposed_to_dict(g: ProposedGains, order: int | None = None) -> dict:
    """``{"kind": "proposed", k_p, k_d, k_z, lambda, l, kappa, kappa_prime, ff_inertia,
    fuzzy}`` (``order`` unused)."""
    return {
        "kind": "proposed",
        "k_p": float(g.k_p),
        "k_d": float(g.k_d),
        "k_z": float(g.k_z),
        "lambda": float(g.lam),
        "l": np.asarray(g.l, float).tolist(),
        "kappa": np.asarray(g.kappa, float).tolist(),
        "kappa_prime": np.asarray(g.kappa_prime, float).tolist(),
        "ff_inertia": float(g.ff_inertia),
        "fuzzy": fuzzy_to_dict(g.fuzzy),
    } | ({"ff_load": load_to_dict(g.ff_load)} if has_load(g.ff_load) else {})


def pd_from_dict(d: dict, *, dt: float = 1e-3) -> PDGains:
    """The inverse of :func:`pd_to_dict` (validated)."""
    g = PDGains(
        float(d["kp"]),
        float(d["kd"]),
        float(d.get("ff_inertia", 0.0)),
        float(d.get("ff_viscous", 0.0)),
        load_from_dict(d.get("ff_load")),
    )
    validate_gains(g, dt=dt)
    return g


def dob_from_dict(d: dict, *, dt: float = 1e-3) -> DOBGains:
    """The inverse of :func:`dob_to_dict` (validated; the cut-off against ``dt`` [s])."""
    g = DOBGains(
        float(d["kp"]),
        float(d["kd"]),
        float(d["inertia"]),
        float(d["fv"]),
        float(d["cutoff"]),
        float(d.get("ff_inertia", 0.0)),
        float(d.get("delay", 0.0)),
        float(d.get("ff_viscous", 0.0)),
        _observer_ff(d.get("observer_ff", "measured")),
        load_from_dict(d.get("ff_load")),
    )
    validate_gains(g, dt=dt)
    return g


def _observer_ff(name) -> float:
    """A DOB's JSON ``observer_ff`` name -> its :attr:`DOBGains.observer_ff` value."""
    if name not in OBSERVER_FF:
        raise ParameterError(
            message("observer_ff", f"one of {OBSERVER_FF}", name, "e.g. 'reference'")
        )
    return float(OBSERVER_FF.index(name))


def proposed_from_dict(d: dict, *, dt: float = 1e-3) -> ProposedGains:
    """The inverse of :func:`proposed_to_dict` (validated)."""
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
        load_from_dict(d.get("ff_load")),
    )
    validate_gains(g, dt=dt)
    return g
