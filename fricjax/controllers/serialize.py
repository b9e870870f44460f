"""Controller gains to and from plain dicts (JSON), and ``controller_for(gains)``: the controller
that runs given gains.
"""

from __future__ import annotations

from typing import Any

import jax.numpy as jnp
import numpy as np

from fricjax.controllers.dob_control import DOBGains, dob
from fricjax.controllers.fuzzy_observer import ProposedGains, fuzzy_from_dict, proposed
from fricjax.controllers.pd_control import PDGains, pd
from fricjax.controllers.validation import validate_gains
from fricjax.errors import FricjaxTypeError, ParameterError, message
from fricjax.formats import GAINS, require
from fricjax.simulate import Controller

__all__ = ["gains_to_dict", "gains_from_dict", "controller_for", "controller_from_dict"]


# --------------------------------------------------------------------------------------------
# JSON form of the gains (used by tuned_gains.json, controller.json and the tuners)


def gains_to_dict(gains, *, order: int | None = None) -> dict:
    """Plain-JSON dict of any gains NamedTuple, with its ``"kind"`` (pd, dob, proposed,
    fuzzy_ff). ``order``: the Q-filter order of a DOB / fuzzy_ff controller, written as
    ``"order"`` when given (read back by :func:`controller_from_dict`; default 2)."""
    from fricjax.controllers.feedforward import FuzzyFFGains, fuzzy_ff_to_dict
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
            "build gains with fricjax.controllers",
        )
    )


def gains_from_dict(d: dict, *, dt: float = 1e-3):
    """The inverse of :func:`gains_to_dict` (validated; ``dt`` [s] the control period that the
    DOB cut-off is checked against)."""
    require(d, ("kind",), "gains", error=ParameterError)
    kind = d["kind"]
    if isinstance(kind, str) and kind in GAINS:  # its required fields (fricjax.formats.GAINS)
        require(d, GAINS[kind]["fields"], "gains", error=ParameterError)
    if kind == "pd":
        g = PDGains(
            float(d["kp"]),
            float(d["kd"]),
            float(d.get("ff_inertia", 0.0)),
            float(d.get("ff_viscous", 0.0)),
        )
    elif kind == "dob":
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
        from fricjax.controllers.feedforward import fuzzy_ff_from_dict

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
    :func:`fricjax.controllers.feedforward.fuzzy_ff` (order))."""
    from fricjax.controllers.feedforward import FuzzyFFGains, fuzzy_ff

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
            "build gains with fricjax.controllers",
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
