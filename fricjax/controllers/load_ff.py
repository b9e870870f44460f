"""The load feed-forward of every controller kind: the identified position-dependent load
(:class:`fricjax.plant.PositionLoad`, ``"load"`` of params.json: gravity ``m g l sin(q + q0)``,
a Fourier series for cogging) added to the command,

    tau += L_ff(q_meas),    L_ff(q) = sum_k sin_k sin(k q) + cos_k cos(k q)    [N m],

evaluated at the *measured* position ``q_meas`` [rad]. Why the measured position, the textbook
gravity compensation, rather than the reference: the load is a torque of where the joint *is*,
so at the measured position it cancels the load's stiffness ``dL/dq`` too (the loop of a gravity
joint then behaves like the joint without it, up to the load's identification error, which is
what the certificate's vertices keep: :mod:`fricjax.design.sampled_vertices`); at the
reference it cancels only the load along the reference and leaves the whole stiffness
``m g l cos(q + q0)`` in the loop, negative over half a turn. The reference is noise-free, but
the encoder's quantization moves ``L_ff`` by ``|dL/dq| res`` (``0.98 N m x 4.8e-5 rad =
4.7e-5 N m`` at 2^17 counts/rev, well under the amplifier noise). Measured on the MuJoCo
gravity link of ``tests/test_load_ff.py`` (held-out median RMS, docs/controllers.md, "Load
feed-forward"): the synthesized PD 6.699e-5 rad at the measured position, 6.702e-5 at the
reference (4.25e-4 without); a soft PD (``kp`` 30) 0.0133 against 0.0138: the measured position
is as good or better, and it keeps the loop's linearization free of the load.

Every kind that has a load feed-forward declares the gains field that holds it once, in its
registry entry (:attr:`fricjax.controllers.registry.Kind.load`, ``"ff_load"`` for the built-in
kinds); :data:`NO_LOAD` (no harmonics) is no load, and the step is then the step without it,
to the bit. A disturbance observer (dob, fuzzy_ff) pairs the motion with its command *less*
the load feed-forward (the load is part of its nominal model, so the observer carries only the
load's residual and the feed-forward is not compensated twice).

JSON: ``"ff_load": {"sin": [...], "cos": [...]}`` [N m] in the gains block, written only where
the load has harmonics (docs/formats.md).
"""

from __future__ import annotations

import math

import numpy as np

from fricjax.controllers import registry
from fricjax.errors import ParameterError, message
from fricjax.plant import PositionLoad, load_torque

__all__ = [
    "NO_LOAD",
    "as_load",
    "add_load",
    "load_ff",
    "load_gain",
    "has_load",
    "load_of",
    "params_load",
    "with_load",
    "load_to_dict",
    "load_from_dict",
    "validate_load",
]

#: The gains field that holds the load feed-forward in the built-in kinds.
FIELD = "ff_load"

#: No load feed-forward (zero harmonics).
NO_LOAD = PositionLoad((), ())


def as_load(load) -> PositionLoad:
    """``load`` as a :class:`PositionLoad` of float tuples (None: :data:`NO_LOAD`)."""
    if load is None:
        return NO_LOAD
    return PositionLoad(tuple(float(x) for x in load.sin), tuple(float(x) for x in load.cos))


def has_load(load) -> bool:
    """Whether ``load`` has any harmonic (a static, Python-level property of the pytree)."""
    return load is not None and len(load.sin) > 0


def ff_position(obs):
    """The position the load feed-forward is evaluated at: the measured one (module docstring)."""
    return obs.q


def load_ff(load, obs):
    """``L_ff(q_meas)`` [N m] of ``load`` at the observation ``obs`` (0 for no load)."""
    return load_torque(load if has_load(load) else None, ff_position(obs))


def add_load(tau, load, obs):
    """``tau + L_ff(q_meas)`` [N m] (``tau`` the command [N m], a scalar); ``tau`` itself
    where ``load`` has no harmonic (bit-identical)."""
    if not has_load(load):
        return tau
    return tau + load_torque(load, ff_position(obs))


def load_gain(load, q: float) -> float:
    """``dL_ff/dq`` [N m/rad] of ``load`` at ``q`` [rad] (numpy): what the feed-forward at the
    measured position adds to the linearized loop's output feedback of the position."""
    if not has_load(load):
        return 0.0
    return float(
        sum(
            k * (float(a) * math.cos(k * q) - float(b) * math.sin(k * q))
            for k, (a, b) in enumerate(zip(load.sin, load.cos), start=1)
        )
    )


def params_load(params: dict) -> PositionLoad | None:
    """:class:`PositionLoad` of an identify PARAMS dict's ``"load"`` block [N m], None where
    there is none (``order`` 0, or a file written before the block existed)."""
    ld = params.get("load") or {}
    if not ld.get("order"):
        return None
    return PositionLoad(tuple(float(x) for x in ld["sin"]), tuple(float(x) for x in ld["cos"]))


def load_of(gains) -> PositionLoad:
    """The load feed-forward of ``gains`` (:data:`NO_LOAD` for a kind without one)."""
    k = registry.kind_of(gains)
    return NO_LOAD if k.load is None else getattr(gains, k.load)


def with_load(gains, load):
    """``gains`` with the load feed-forward ``load`` (a :class:`PositionLoad`, None for none) in
    its kind's load field; ``gains`` unchanged for a kind without one."""
    k = registry.kind_of(gains)
    if k.load is None:
        return gains
    return gains._replace(**{k.load: as_load(load)})


def load_to_dict(load) -> dict:
    """``{"sin": [...], "cos": [...]}`` [N m]."""
    return {
        "sin": [float(x) for x in load.sin],
        "cos": [float(x) for x in load.cos],
    }


def load_from_dict(d, at: str = "gains.ff_load") -> PositionLoad:
    """The inverse of :func:`load_to_dict` (validated: two lists of finite numbers of one
    length; None or absent: :data:`NO_LOAD`)."""
    if d is None:
        return NO_LOAD
    fix = 'write {"sin": [a_1, ...], "cos": [b_1, ...]} in N m'
    if not isinstance(d, dict) or set(d) != {"sin", "cos"}:
        raise ParameterError(message(at, 'an object {"sin": [...], "cos": [...]}', d, fix))
    for f in ("sin", "cos"):
        v = d[f]
        if not isinstance(v, list) or not all(
            isinstance(x, (int, float)) and not isinstance(x, bool) for x in v
        ):
            raise ParameterError(message(f"{at}.{f}", "a list of numbers", v, fix))
    load = PositionLoad(tuple(float(x) for x in d["sin"]), tuple(float(x) for x in d["cos"]))
    validate_load(load, at)
    return load


def validate_load(load, name: str = "ff_load") -> None:
    """One-line errors for a load feed-forward no controller can run: ``sin`` and ``cos`` of one
    length, finite (concrete values only)."""
    if not isinstance(load, PositionLoad):
        raise ParameterError(
            message(name, "a fricjax.plant.PositionLoad", type(load).__name__, "pass NO_LOAD")
        )
    if len(load.sin) != len(load.cos):
        raise ParameterError(
            message(
                name,
                "sin and cos of one length (one pair per harmonic)",
                f"{len(load.sin)} and {len(load.cos)}",
                "give both coefficients of every harmonic",
            )
        )
    try:
        a = np.asarray([*load.sin, *load.cos], dtype=float)
    except Exception:  # traced
        return
    if not np.all(np.isfinite(a)):
        raise ParameterError(message(name, "finite coefficients in N m", a.tolist(), "fix them"))
