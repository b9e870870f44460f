"""Sweep specs: which joint parameters vary, by which distribution (``Dist``, ``Spec``), their JSON
form and validation.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, NamedTuple

from fricjax.design.sampled_model import BOX_PARAMETERS
from fricjax.errors import SpecError, message
from fricjax.uncertainty import uncertainty_box

# --------------------------------------------------------------------------------------------
# Parameters and distributions
# --------------------------------------------------------------------------------------------

#: Every name a spec may perturb, in a fixed order: a parameter's random stream is its position
#: here, so new names are only ever appended. Values are absolute (SI units on the joint side)
#: except ``ref_amplitude`` and ``ref_frequency``, which are scale factors of the reference.
PARAMETERS = (
    "inertia",  # motor-side (or rigid) inertia J [kg m^2]
    "link_inertia",  # transmission.link_inertia [kg m^2]
    "stiffness",  # transmission.stiffness [N m/rad]
    "gear_damping",  # transmission.damping [N m s/rad]
    "payload",  # inertia added to the link (to J for a rigid joint) [kg m^2]
    "coulomb",  # mean Coulomb level [N m] (both sides scaled, asymmetry kept)
    "static",  # mean static level [N m] (both sides scaled, asymmetry kept)
    "viscous",  # viscous coefficient fv [N m s/rad]
    "sigma2",  # LuGre sigma2 [N m s/rad] (the same field as viscous: give one of the two)
    "stribeck_velocity",  # vs [rad/s]
    "sigma0",  # LuGre bristle stiffness [N m/rad]
    "sigma1",  # LuGre bristle damping [N m s/rad]
    "ripple",  # position ripple amplitude [N m]
    "bias",  # constant load torque [N m]
    "encoder_counts",  # encoder counts per revolution [-]
    "velocity_cutoff",  # velocity low-pass cut-off [Hz]
    "torque_noise",  # amplifier torque noise RMS [N m]
    "ref_amplitude",  # scale of the reference position (any reference) [-]
    "ref_frequency",  # scale of the paper reference's frequency (paper reference only) [-]
    "load",  # magnitude of the position-dependent load [N m] (every coefficient scaled)
)


#: Physical range of each parameter: ``(lower bound, strict)``; ``None`` for any real value.
_RANGE = {
    "inertia": (0.0, True),
    "link_inertia": (0.0, True),
    "stiffness": (0.0, True),
    "gear_damping": (0.0, False),
    "payload": (0.0, False),
    "coulomb": (0.0, False),
    "static": (0.0, False),
    "viscous": (0.0, False),
    "sigma2": (0.0, False),
    "stribeck_velocity": (0.0, True),
    "sigma0": (0.0, True),
    "sigma1": (0.0, False),
    "ripple": (0.0, False),
    "bias": None,
    "encoder_counts": (0.0, True),
    "velocity_cutoff": (0.0, True),
    "torque_noise": (0.0, False),
    "ref_amplitude": (0.0, True),
    "ref_frequency": (0.0, True),
    "load": (0.0, False),
}


class Dist(NamedTuple):
    """One distribution of a spec. Build with :func:`uniform`, :func:`normal`, :func:`lognormal`
    or :func:`relative`.

    ``kind`` is ``"uniform"`` (``a``, ``b`` the bounds), ``"normal"`` (``a`` the mean or None for
    the nominal value, ``b`` the standard deviation), ``"lognormal"`` (``a`` the median or None
    for the nominal, ``b`` the standard deviation of the log) or ``"relative"`` (``b`` the
    half-width: uniform on ``nominal * [1 - b, 1 + b]``). Normal and lognormal draws are truncated
    at ``truncate`` standard deviations (of the value, resp. of its log), by inverse-CDF sampling
    (a true truncated law, not clipping), so every support is a bounded interval that
    :func:`validate_spec` checks against the physical range. ``a`` and ``b`` are in the
    parameter's own SI units (docs/sweep.md), except the dimensionless [-] ``b`` of
    ``"lognormal"`` and ``"relative"``.
    """

    kind: str
    a: float | None
    b: float
    truncate: float = 3.0


def uniform(low: float, high: float) -> Dist:
    """Uniform on ``[low, high]``."""
    return Dist("uniform", float(low), float(high))


def normal(std: float, mean: float | None = None, truncate: float = 3.0) -> Dist:
    """Normal of ``mean`` (default: the nominal value) and ``std``, truncated at +-truncate std."""
    return Dist("normal", None if mean is None else float(mean), float(std), float(truncate))


def lognormal(sigma: float, median: float | None = None, truncate: float = 3.0) -> Dist:
    """``median * exp(sigma * N(0, 1))`` (median default: nominal), log truncated at
    +-truncate sigma."""
    return Dist(
        "lognormal", None if median is None else float(median), float(sigma), float(truncate)
    )


def relative(width: float = 0.2) -> Dist:
    """Uniform on ``nominal * [1 - width, 1 + width]`` (``width=0.2``: +-20 %)."""
    return Dist("relative", None, float(width))


class Spec(NamedTuple):
    """A sweep spec: a distribution per perturbed parameter (others stay nominal)."""

    parameters: Mapping[str, Dist]
    t0: float = 0.5  # start of the scored window [s]


#: The parameters of :func:`default_spec`: every mechanical and friction parameter of the joint
#: (those of the sampled model's mismatch box, and the ripple, a disturbance there).
DEFAULT_PARAMETERS = (*BOX_PARAMETERS, "ripple")


def default_spec(width: float = 0.2) -> Spec:
    """Every plant parameter (mechanics and friction, :data:`DEFAULT_PARAMETERS`) uniform within
    ``+-width`` of its nominal value; sensor, noise and reference nominal."""
    return Spec({name: relative(width) for name in DEFAULT_PARAMETERS})


def identified_spec(params: dict, width: float = 0.2):
    """A :class:`Spec` over what identify measured, for an identified joint's sweep and training
    plants (never a link inertia, gear stiffness or damping of a rigid drive, nor a ripple or
    ``sigma1`` the joint does not have): the inertia, the Coulomb and
    static levels, the viscous coefficient, the Stribeck velocity and ``sigma0``, and the
    position-dependent load's magnitude where identify found one (``m g l`` of gravity, every
    Fourier coefficient scaled by one factor), each drawn uniformly over its interval of the
    joint's uncertainty box (:func:`fricjax.uncertainty.uncertainty_box`: ``sigma0`` over
    identify's interval where the reversals bound it, the others at the stated ``+-width``)."""

    box = uncertainty_box(params, width=width)
    p = {n: relative(width) for n in IDENTIFIED}
    if "load" in box.intervals:
        p["load"] = relative(box.half_width("load"))
    if box.source["sigma0"] == "identified":  # asymmetric: drawn over the interval itself
        down, up = box.intervals["sigma0"]
        s0 = float(params["fuzzy"]["sigma0"])
        p["sigma0"] = uniform((1.0 - down) * s0, (1.0 + up) * s0)
    return Spec(p)


#: The parameters an identified joint's sweep perturbs (the model identify fits).
IDENTIFIED = ("inertia", "coulomb", "static", "viscous", "stribeck_velocity", "sigma0")


def spec_from_json(d: Mapping[str, Any]) -> Spec:
    """Build a :class:`Spec` from its JSON form (``docs/sweep.md``).

    ``{"parameters": {"inertia": 0.2, "coulomb": {"dist": "uniform", "low": 0.03, "high": 0.06},
    "sigma0": {"dist": "lognormal", "sigma": 0.3}, "bias": {"dist": "normal", "mean": 0,
    "std": 0.01}}, "t0": 0.5}``; a bare number is a relative half-width.
    """
    if not isinstance(d, Mapping) or "parameters" not in d:
        raise SpecError(
            message(
                "spec",
                'an object with a "parameters" object',
                type(d).__name__ if not isinstance(d, Mapping) else sorted(d),
                'write {"parameters": {"inertia": 0.2, ...}}',
            )
        )
    extra = sorted(set(d) - {"parameters", "t0"})
    if extra:
        raise SpecError(
            message("spec", 'only the keys "parameters" and "t0"', extra, "remove the unknown keys")
        )
    params = d["parameters"]
    if not isinstance(params, Mapping):
        raise SpecError(
            message(
                "spec.parameters",
                "an object name -> distribution",
                type(params).__name__,
                'write {"inertia": 0.2, ...}',
            )
        )
    out = {}
    for name, v in params.items():
        out[name] = _dist_from_json(f"spec.parameters.{name}", v)
    t0 = d.get("t0", 0.5)
    if not isinstance(t0, (int, float)) or isinstance(t0, bool):
        raise SpecError(message("spec.t0", "a number of seconds", t0, "pass e.g. 0.5"))
    return Spec(out, float(t0))


_JSON_KEYS = {
    "uniform": ("low", "high"),
    "normal": ("std", "mean", "truncate"),
    "lognormal": ("sigma", "median", "truncate"),
    "relative": ("width",),
}


def _dist_from_json(where: str, v) -> Dist:
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return relative(v)
    if not isinstance(v, Mapping) or v.get("dist") not in _JSON_KEYS:
        raise SpecError(
            message(
                where,
                f'a number (relative half-width) or {{"dist": one of {sorted(_JSON_KEYS)}, ...}}',
                v,
                'write e.g. {"dist": "uniform", "low": 0.9, "high": 1.1}',
            )
        )
    kind = v["dist"]
    keys = _JSON_KEYS[kind]
    unknown = sorted(set(v) - {"dist", *keys})
    required = keys[:2] if kind == "uniform" else keys[:1]
    missing = [k for k in required if k not in v]
    if unknown or missing:
        raise SpecError(
            message(
                where,
                f'a "{kind}" distribution with keys {list(keys)}',
                sorted(v),
                f"required: {required}",
            )
        )
    for k in keys:
        if (
            k in v
            and v[k] is not None
            and (not isinstance(v[k], (int, float)) or isinstance(v[k], bool))
        ):
            raise SpecError(message(f"{where}.{k}", "a number", v[k], "write a plain number"))
    if kind == "uniform":
        return uniform(v["low"], v["high"])
    if kind == "normal":
        return normal(v["std"], v.get("mean"), v.get("truncate", 3.0))
    if kind == "lognormal":
        return lognormal(v["sigma"], v.get("median"), v.get("truncate", 3.0))
    return relative(v["width"])


def spec_to_json(spec: Spec) -> dict:
    """The JSON form of ``spec`` (inverse of :func:`spec_from_json`)."""
    out = {}
    for name, d in spec.parameters.items():
        if d.kind == "uniform":
            out[name] = {"dist": "uniform", "low": d.a, "high": d.b}
        elif d.kind == "normal":
            out[name] = {"dist": "normal", "mean": d.a, "std": d.b, "truncate": d.truncate}
        elif d.kind == "lognormal":
            out[name] = {"dist": "lognormal", "median": d.a, "sigma": d.b, "truncate": d.truncate}
        else:
            out[name] = {"dist": "relative", "width": d.b}
    return {"parameters": out, "t0": spec.t0}
