"""Monte Carlo robustness sweeps: every controller on every perturbed joint, by ``vmap``.

A sweep draws ``N`` joints (and sensors, and references) from a :class:`Spec` of distributions
around a nominal joint, runs every controller of a set on every sample with the single
closed-loop :func:`fricjax.simulate.simulate` under ``vmap``, and reduces each run to a few
scalars (RMS and max error over the scored window, peak torque, torque chatter, status).

Reproducibility. Sample ``i`` is drawn from ``fold_in(PRNGKey(seed), i)`` and each parameter from
``fold_in(key_i, id)``, ``id`` its fixed position in :data:`PARAMETERS`: a sample's values do not
depend on ``N``, on the chunk size, on the device count or on which other parameters the spec
lists. Every controller sees the same joint and the same torque-noise sequence of a sample
(common random numbers), so the comparison between controllers is paired.

Scale. The runs axis (samples x controllers) is sharded over the local devices with a 1-D
:class:`jax.sharding.Mesh` and processed in fixed-size chunks (the last one padded, so that one
compiled program serves the whole sweep and memory stays bounded for any ``N``). Every controller
is fused into one (a per-run index selects its torque), so the plant is compiled once for the
whole controller set. Across hosts each process evaluates a contiguous block of sample indices
and the blocks are gathered (``docs/sweep.md``).
"""

from __future__ import annotations

import csv
import functools
import math
import sys
import time
from collections.abc import Mapping
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import NamedSharding
from jax.sharding import PartitionSpec as P

from fricjax.errors import FricjaxError, FricjaxTypeError, SpecError, message
from fricjax.friction import LuGreParams, StribeckParams
from fricjax.plant import Joint, paper_joint, validate_joint
from fricjax.reference import Reference, paper_reference
from fricjax.simulate import Controller, rms_error, simulate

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
}

_NOISE_STREAM = 1_000_003  # fold_in id of a sample's torque-noise key (far from parameter ids)
_DRAW_BLOCK = 4096  # samples drawn per call of the (compiled once) sampler
_LANES = 8  # runs per device are a multiple of this (8 float64 lanes: AVX-512)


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


#: The parameters of :func:`default_spec`: every mechanical and friction parameter of the joint.
DEFAULT_PARAMETERS = (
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
    "ripple",
)


def default_spec(width: float = 0.2) -> Spec:
    """Every plant parameter (mechanics and friction, :data:`DEFAULT_PARAMETERS`) uniform within
    ``+-width`` of its nominal value; sensor, noise and reference nominal."""
    return Spec({name: relative(width) for name in DEFAULT_PARAMETERS})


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


# --------------------------------------------------------------------------------------------
# Nominal values and the perturbed joint
# --------------------------------------------------------------------------------------------


def _mean_level(a, b):
    return 0.5 * (a + b)


def nominal_value(joint: Joint, name: str, *, paper: bool = True) -> float:
    """The nominal value of parameter ``name`` on ``joint`` (SpecError if the joint lacks it).

    ``paper``: whether the reference is the paper's (``ref_frequency`` is defined only then).
    """
    fr = joint.friction
    st = fr.stribeck if isinstance(fr, LuGreParams) else fr
    tr = joint.transmission

    def need(ok, what, fix):
        if not ok:
            raise SpecError(message(f"spec.parameters.{name}", what, _describe(joint), fix))

    if name == "inertia":
        return float(joint.inertia)
    if name in ("link_inertia", "stiffness", "gear_damping"):
        need(
            tr is not None,
            "a joint with a compliant transmission",
            "remove it for a rigid joint (payload perturbs the inertia of a rigid joint)",
        )
        return float(
            {
                "link_inertia": tr.link_inertia,
                "stiffness": tr.stiffness,
                "gear_damping": tr.damping,
            }[name]
        )
    if name == "payload":
        return 0.0
    if name in ("coulomb", "static", "viscous", "sigma2", "stribeck_velocity"):
        need(
            isinstance(st, StribeckParams),
            "a joint with Stribeck or LuGre friction",
            "perturb only the fields its friction model has",
        )
        if name == "coulomb":
            return float(_mean_level(st.fc_pos, st.fc_neg))
        if name == "static":
            return float(_mean_level(st.fs_pos, st.fs_neg))
        if name == "stribeck_velocity":
            return float(st.vs)
        return float(st.fv)
    if name in ("sigma0", "sigma1"):
        need(
            isinstance(fr, LuGreParams),
            "a joint with LuGre friction",
            "perturb only the fields its friction model has",
        )
        return float(getattr(fr, name))
    if name == "ripple":
        return float(joint.ripple_amplitude)
    if name == "bias":
        return float(joint.bias)
    if name == "encoder_counts":
        return float(joint.sensor.counts_per_rev)
    if name == "velocity_cutoff":
        return float(joint.sensor.velocity_cutoff)
    if name == "torque_noise":
        return float(joint.torque_noise)
    if name == "ref_amplitude":
        return 1.0
    if name == "ref_frequency":
        if not paper:
            raise SpecError(
                message(
                    "spec.parameters.ref_frequency",
                    "the paper reference (reference=None)",
                    "a custom Reference",
                    "remove ref_frequency, or sweep the paper reference",
                )
            )
        return 1.0
    raise SpecError(
        message("spec.parameters", f"a name in {list(PARAMETERS)}", name, "fix the spelling")
    )


def _describe(joint):
    kind = "rigid" if joint.transmission is None else "two-mass"
    return f"a {kind} joint with {type(joint.friction).__name__} friction"


def perturb(joint: Joint, values: Mapping[str, Any]) -> Joint:
    """``joint`` with the parameters in ``values`` (name -> value, any shape, traceable) set.

    Two-sided levels (``coulomb``, ``static``) are the mean of the two sides: both sides are
    scaled by ``value / nominal`` so the joint's asymmetry is kept (set to ``value`` if the
    nominal is 0). ``payload`` is added to the link inertia (to ``inertia`` if rigid).
    """
    v = dict(values)
    if "sigma2" in v:
        v["viscous"] = v.pop("sigma2")
    j = joint
    if "inertia" in v:
        j = j._replace(inertia=v["inertia"])
    tr = j.transmission
    if tr is not None:
        tr = tr._replace(
            link_inertia=v.get("link_inertia", tr.link_inertia) + v.get("payload", 0.0),
            stiffness=v.get("stiffness", tr.stiffness),
            damping=v.get("gear_damping", tr.damping),
        )
        j = j._replace(transmission=tr)
    elif "payload" in v:
        j = j._replace(inertia=j.inertia + v["payload"])
    fr = j.friction
    st = fr.stribeck if isinstance(fr, LuGreParams) else fr
    if isinstance(st, StribeckParams):

        def scaled(pos, neg, x):
            mean = _mean_level(pos, neg)
            zero = mean == 0
            ratio = x / jnp.where(zero, 1.0, mean)
            return jnp.where(zero, x, pos * ratio), jnp.where(zero, x, neg * ratio)

        if "coulomb" in v:
            p, n = scaled(st.fc_pos, st.fc_neg, v["coulomb"])
            st = st._replace(fc_pos=p, fc_neg=n)
        if "static" in v:
            p, n = scaled(st.fs_pos, st.fs_neg, v["static"])
            st = st._replace(fs_pos=p, fs_neg=n)
        st = st._replace(vs=v.get("stribeck_velocity", st.vs), fv=v.get("viscous", st.fv))
        if isinstance(fr, LuGreParams):
            fr = fr._replace(
                stribeck=st, sigma0=v.get("sigma0", fr.sigma0), sigma1=v.get("sigma1", fr.sigma1)
            )
        else:
            fr = st
        j = j._replace(friction=fr)
    sensor = j.sensor._replace(
        counts_per_rev=v.get("encoder_counts", j.sensor.counts_per_rev),
        velocity_cutoff=v.get("velocity_cutoff", j.sensor.velocity_cutoff),
    )
    return j._replace(
        ripple_amplitude=v.get("ripple", j.ripple_amplitude),
        bias=v.get("bias", j.bias),
        torque_noise=v.get("torque_noise", j.torque_noise),
        sensor=sensor,
    )


# --------------------------------------------------------------------------------------------
# Validation and sampling
# --------------------------------------------------------------------------------------------


def support(dist: Dist, nominal: float) -> tuple[float, float]:
    """The closed interval that draws of ``dist`` around ``nominal`` lie in."""
    if dist.kind == "uniform":
        return dist.a, dist.b
    if dist.kind == "relative":
        lo, hi = nominal * (1 - dist.b), nominal * (1 + dist.b)
        return min(lo, hi), max(lo, hi)
    centre = nominal if dist.a is None else dist.a
    if dist.kind == "normal":
        return centre - dist.truncate * dist.b, centre + dist.truncate * dist.b
    return centre * math.exp(-dist.truncate * dist.b), centre * math.exp(dist.truncate * dist.b)


class ValidSpec(NamedTuple):
    """A checked spec: parameter names (in :data:`PARAMETERS` order), their ids, distributions,
    nominal values and supports."""

    names: tuple[str, ...]
    ids: tuple[int, ...]
    dists: tuple[Dist, ...]
    nominals: tuple[float, ...]
    supports: tuple[tuple[float, float], ...]
    t0: float


def validate_spec(spec: Spec, joint: Joint, *, paper: bool = True) -> ValidSpec:
    """Check ``spec`` against ``joint`` before anything runs; raise :class:`SpecError` naming the
    parameter for an unknown name, a malformed distribution or a support outside the physical
    range (e.g. a normal inertia whose truncated support reaches 0)."""
    if isinstance(spec, Mapping):
        spec = spec_from_json(spec)
    if not isinstance(spec, Spec):
        raise FricjaxTypeError(
            message(
                "spec",
                "a fricjax.tune.sweep.Spec or its JSON dict",
                type(spec).__name__,
                "use default_spec() or Spec({...})",
            )
        )
    params = dict(spec.parameters)
    for name in params:
        if name not in PARAMETERS:
            raise SpecError(
                message(
                    "spec.parameters",
                    f"a name in {list(PARAMETERS)}",
                    name,
                    "fix the spelling or remove it",
                )
            )
    if "viscous" in params and "sigma2" in params:
        raise SpecError(
            message(
                "spec.parameters",
                "one of viscous and sigma2 (the same field)",
                "both",
                "remove one",
            )
        )
    if not (math.isfinite(spec.t0) and spec.t0 >= 0):
        raise SpecError(message("spec.t0", "a start time >= 0 in s", spec.t0, "pass e.g. 0.5"))
    names = tuple(n for n in PARAMETERS if n in params)
    dists, nominals, supports = [], [], []
    for name in names:
        d = params[name]
        where = f"spec.parameters.{name}"
        if not isinstance(d, Dist) or d.kind not in _JSON_KEYS:
            raise SpecError(
                message(
                    where,
                    "a Dist (uniform/normal/lognormal/relative)",
                    d,
                    "build it with fricjax.tune.sweep.uniform(...) etc.",
                )
            )
        nums = [x for x in (d.a, d.b, d.truncate) if x is not None]
        if not all(isinstance(x, (int, float)) and math.isfinite(x) for x in nums):
            raise SpecError(message(where, "finite numbers", d, "pass finite bounds and widths"))
        if d.kind == "uniform" and not d.a <= d.b:
            raise SpecError(message(where, "low <= high", (d.a, d.b), "swap the bounds"))
        if d.kind in ("normal", "lognormal") and not (d.b >= 0 and d.truncate > 0):
            raise SpecError(
                message(where, "std/sigma >= 0 and truncate > 0", d, "pass a non-negative spread")
            )
        if d.kind == "relative" and d.b < 0:
            raise SpecError(message(where, "a half-width >= 0", d.b, "pass e.g. 0.2 for +-20%"))
        nom = nominal_value(joint, name, paper=paper)
        if d.kind == "relative" and nom == 0.0 and d.b > 0:
            raise SpecError(
                message(
                    where,
                    "a parameter with a non-zero nominal value for a relative spread",
                    0.0,
                    "use a uniform or normal law",
                )
            )
        if d.kind == "lognormal" and not (d.a if d.a is not None else nom) > 0:
            raise SpecError(
                message(
                    where,
                    "a positive median for a lognormal",
                    d.a if d.a is not None else nom,
                    "use a normal or uniform",
                )
            )
        lo, hi = support(d, nom)
        rng = _RANGE[name]
        if rng is not None:
            bound, strict = rng
            if (lo <= bound) if strict else (lo < bound):
                op = ">" if strict else ">="
                raise SpecError(
                    message(
                        where,
                        f"a support inside the physical range (values {op} {bound})",
                        f"{d.kind} law with support [{lo:.4g}, {hi:.4g}]",
                        "narrow the distribution (or lower its truncate) so every draw is physical",
                    )
                )
        dists.append(d)
        nominals.append(nom)
        supports.append((lo, hi))
    return ValidSpec(
        names,
        tuple(PARAMETERS.index(n) for n in names),
        tuple(dists),
        tuple(nominals),
        tuple(supports),
        float(spec.t0),
    )


def _transform(dist: Dist, nominal: float, u):
    """Map uniforms ``u`` in (0, 1) to draws of ``dist`` (inverse CDF)."""
    if dist.kind == "uniform":
        return dist.a + (dist.b - dist.a) * u
    if dist.kind == "relative":
        return nominal * (1.0 + dist.b * (2.0 * u - 1.0))
    centre = nominal if dist.a is None else dist.a
    lo = jax.scipy.stats.norm.cdf(-dist.truncate)
    z = jax.scipy.special.ndtri(lo + (1.0 - 2.0 * lo) * u)  # truncated standard normal
    if dist.kind == "normal":
        return centre + dist.b * z
    return centre * jnp.exp(dist.b * z)


@functools.partial(jax.jit, static_argnames=("vspec",))
def _draw(vspec: ValidSpec, seed, index):
    """Parameter values ``(len(index), P)`` and noise keys of the samples ``index``."""

    def one(i):
        key = jax.random.fold_in(jax.random.PRNGKey(seed), i)
        vals = [
            _transform(
                d,
                nom,
                jax.random.uniform(
                    jax.random.fold_in(key, pid), (), minval=1e-12, maxval=1.0 - 1e-12
                ),
            )
            for d, nom, pid in zip(vspec.dists, vspec.nominals, vspec.ids)
        ]
        values = jnp.stack(vals) if vals else jnp.zeros((0,))
        return values, jax.random.fold_in(key, _NOISE_STREAM)

    return jax.vmap(one)(index)


def draw_samples(
    spec: Spec | ValidSpec,
    n_samples: int,
    seed: int = 0,
    *,
    joint: Joint | None = None,
    start: int = 0,
) -> np.ndarray:
    """The parameter values of samples ``start .. start + n_samples - 1``, ``(n, P)`` in the
    order of ``validate_spec(spec).names``. Sample ``i`` is the same for any ``n``, chunk or
    device count."""
    vspec = spec if isinstance(spec, ValidSpec) else validate_spec(spec, joint or paper_joint())
    return _draw_all(vspec, _check_seed(seed), start, n_samples)[0]


def _draw_all(vspec: ValidSpec, seed: int, start: int, n: int):
    """Values ``(n, P)`` and noise keys ``(n, 2)`` of samples ``start ..``, drawn in fixed-size
    blocks (one compiled sampler for any ``n``)."""
    values = np.zeros((n, len(vspec.names)))
    keys = np.zeros((n,) + jax.random.PRNGKey(0).shape, dtype=np.uint32)
    for lo in range(0, n, _DRAW_BLOCK):
        take = min(_DRAW_BLOCK, n - lo)
        v, k = _draw(vspec, seed, jnp.arange(start + lo, start + lo + _DRAW_BLOCK))
        values[lo : lo + take], keys[lo : lo + take] = np.asarray(v)[:take], np.asarray(k)[:take]
    return values, keys


def _check_seed(seed):
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or not (0 <= seed < 2**32):
        raise SpecError(message("seed", "an integer in [0, 2**32)", seed, "pass e.g. --seed 0"))
    return int(seed)


# --------------------------------------------------------------------------------------------
# Evaluation
# --------------------------------------------------------------------------------------------

#: Status codes of a run (``SweepResult.status``).
FINITE, SATURATED, DIVERGED = 0, 1, 2
STATUS_NAMES = ("finite", "saturated", "diverged")


@functools.cache
def fused(controllers: tuple[Controller, ...]) -> Controller:
    """One controller that runs all of ``controllers`` and applies the torque of one of them.

    Its gains are ``(index, (gains_0, gains_1, ...))``; ``index`` (an int, batched under vmap)
    selects whose torque is applied. The others run on the same observations and are discarded
    (a ``where``, so a NaN in a discarded one never reaches the plant), so one compiled plant
    serves every controller of a sweep. Aux outputs are dropped (the sweep logs none).
    """

    def init(gains, obs0):
        _, gs = gains
        return tuple(c.init(g, obs0) for c, g in zip(controllers, gs))

    def step(gains, state, obs):
        index, gs = gains
        outs = [c.step(g, s, obs) for c, g, s in zip(controllers, gs, state)]
        tau = outs[-1][1]
        for k in range(len(controllers) - 2, -1, -1):
            tau = jnp.where(index == k, outs[k][1], tau)
        return tuple(o[0] for o in outs), tau, ()

    return Controller(init, step)


class RunMetrics(NamedTuple):
    """Scalars of one closed-loop run (``(...,)`` under vmap)."""

    rms: jax.Array  # RMS of q - q_ref over t >= t0 [rad] (fricjax.simulate.rms_error)
    max_error: jax.Array  # max |q - q_ref| over t >= t0 [rad]
    peak_torque: jax.Array  # max |tau_cmd| over the whole run [N m]
    chatter: jax.Array  # RMS of tau_cmd[k] - tau_cmd[k-1] over t >= t0 [N m] (compare.chatter)
    saturated_fraction: jax.Array  # fraction of periods with |tau_cmd| above the limit
    status: jax.Array  # FINITE, SATURATED or DIVERGED


def run_metrics(traj, t0: float) -> RunMetrics:
    """Reduce a :class:`fricjax.simulate.Trajectory` to :class:`RunMetrics`. A diverged run gets
    ``inf`` for its error, torque and chatter figures (its state was frozen at divergence)."""
    from fricjax.compare import chatter as torque_chatter

    mask = traj.t >= t0 - 1e-9
    e = traj.q - traj.q_ref
    rms = rms_error(traj, t0)
    max_err = jnp.max(jnp.where(mask, jnp.abs(e), 0.0), axis=-1)
    peak = jnp.max(jnp.abs(traj.tau_cmd), axis=-1)
    chatter = torque_chatter(traj, t0)
    st = traj.status
    bad = st.diverged | ~jnp.isfinite(rms)
    status = jnp.where(bad, DIVERGED, jnp.where(st.saturated_fraction > 0, SATURATED, FINITE))
    inf = jnp.inf
    return RunMetrics(
        jnp.where(bad, inf, rms),
        jnp.where(bad, inf, max_err),
        jnp.where(bad, inf, peak),
        jnp.where(bad, inf, chatter),
        st.saturated_fraction,
        status,
    )


def _paper_reference_jnp(t, f, amplitude, t0):
    """:func:`fricjax.reference.paper_reference` (with warm-up) at times ``t`` for a traced
    frequency ``f`` [Hz] and amplitude scale; returns ``(q, qd, qdd)``."""
    s = t - t0
    w = 2 * jnp.pi * f
    amp = 1 - 0.1 * s
    sn, cs = jnp.sin(w * s), jnp.cos(w * s)
    q = amp * sn
    qd = -0.1 * sn + amp * w * cs
    qdd = -0.2 * w * cs - amp * w**2 * sn
    if t0 > 0:
        T = t0
        A = jnp.array(
            [[T**3, T**4, T**5], [3 * T**2, 4 * T**3, 5 * T**4], [6 * T, 12 * T**2, 20 * T**3]]
        )
        q0, v1, a1 = -w * t0 / 2, w, -0.2 * w
        c3, c4, c5 = jnp.linalg.solve(A, jnp.stack([-q0, v1, a1]))
        qw = q0 + c3 * t**3 + c4 * t**4 + c5 * t**5
        qdw = 3 * c3 * t**2 + 4 * c4 * t**3 + 5 * c5 * t**4
        qddw = 6 * c3 * t + 12 * c4 * t**2 + 20 * c5 * t**3
        pre = t < t0
        q, qd, qdd = jnp.where(pre, qw, q), jnp.where(pre, qdw, qd), jnp.where(pre, qddw, qdd)
    return amplitude * q, amplitude * qd, amplitude * qdd


class _Setup(NamedTuple):
    """Static description of an evaluation (hashable: the jit cache key)."""

    vspec: ValidSpec
    controllers: tuple[Controller, ...]
    dt: float
    substeps: int
    paper: tuple[float, float] | None  # (f, t0) of the paper reference, None: custom
    joint: Joint | None  # the nominal joint as a compile-time constant when it is hashable


def _evaluate(setup: _Setup, joint, gains, reference, values, keys, index, mesh=None):
    """Metrics of the runs ``(values[r], keys[r], controller index[r])``: ``vmap`` of simulate
    inside ``shard_map`` over ``mesh`` (:func:`fricjax.batch.sharded_vmap`; one device when
    None). The runs must divide evenly over the mesh's devices."""
    from fricjax.batch import device_mesh, sharded_vmap

    names = setup.vspec.names
    if setup.joint is not None:  # constants fold into the compiled loop
        joint = setup.joint
    ctrl = fused(setup.controllers)

    def one(vals, key, cidx):
        v = {n: vals[k] for k, n in enumerate(names)}
        amp = v.pop("ref_amplitude", 1.0)
        fscale = v.pop("ref_frequency", 1.0)
        jj = perturb(joint, v)
        if setup.paper is not None:
            f, t0 = setup.paper
            q, qd, qdd = _paper_reference_jnp(reference.t, f * fscale, amp, t0)
            ref = Reference(reference.t, q, qd, qdd)
        else:
            ref = Reference(reference.t, amp * reference.q, amp * reference.qd, amp * reference.qdd)
        traj = simulate(jj, ctrl, (cidx, gains), ref, dt=setup.dt, substeps=setup.substeps, key=key)
        return run_metrics(traj, setup.vspec.t0)

    mesh = device_mesh(jax.local_devices()[:1]) if mesh is None else mesh
    # joint, gains, reference: closed over (passed through vmap as unbatched arguments, the
    # results changed with the device count at ~4e-16; closed over they are bit-identical)
    return sharded_vmap(one, (0, 0, 0), mesh)(values, keys, index)


_evaluate_jit = jax.jit(_evaluate, static_argnums=(0, 7))


class SweepResult(NamedTuple):
    """Per-sample results of a sweep. Arrays ``(N, K)`` have one column per controller."""

    controllers: tuple[str, ...]  # K controller names
    names: tuple[str, ...]  # P perturbed parameter names
    params: np.ndarray  # (N, P) drawn values
    metrics: RunMetrics  # fields (N, K)
    seed: int
    spec: dict  # JSON form of the spec
    timing: dict  # compile_s, run_s, n_devices, chunk, substeps_per_s


def _controller_set(controllers):
    if not isinstance(controllers, Mapping) or not controllers:
        raise FricjaxTypeError(
            message(
                "controllers",
                "a non-empty mapping name -> (Controller, gains)",
                type(controllers).__name__,
                "pass e.g. {'pd': (pd(), TABLE2_PD)}",
            )
        )
    names, ctrls, gains = [], [], []
    for name, pair in controllers.items():
        if not (isinstance(pair, tuple) and len(pair) == 2 and isinstance(pair[0], Controller)):
            raise FricjaxTypeError(
                message(
                    f"controllers[{name!r}]",
                    "a (Controller, gains) pair",
                    type(pair).__name__,
                    "pass (pd(), TABLE2_PD)",
                )
            )
        names.append(str(name))
        ctrls.append(pair[0])
        gains.append(jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=float), pair[1]))
    return tuple(names), tuple(ctrls), tuple(gains)


#: Default ``fuse`` threshold in runs (samples x controllers). Measured on the 2-core CPU with
#: the three controllers: fused compile ~1.4x one controller's but its runs ~1.7x slower.
FUSE_BELOW_RUNS = 300


def default_chunk(n_controllers: int, n_devices: int) -> int:
    """Samples per chunk: about 64 runs per device (measured best on CPU; ~1 MB per run)."""
    return max(1, (64 * n_devices) // max(n_controllers, 1))


def run_sweep(
    controllers: Mapping[str, tuple[Controller, Any]],
    n_samples: int,
    spec: Spec | Mapping | None = None,
    *,
    seed: int = 0,
    joint: Joint | None = None,
    reference: Reference | None = None,
    duration: float = 10.0,
    dt: float = 1e-3,
    substeps: int = 10,
    chunk: int | None = None,
    devices=None,
    progress: bool = True,
    process_index: int | None = None,
    process_count: int | None = None,
    fuse: bool | None = None,
) -> SweepResult:
    """Run every controller on ``n_samples`` joints drawn from ``spec``.

    Args:
      controllers: name -> ``(Controller, gains)``, e.g. ``{"pd": (pd(), TABLE2_PD)}``.
      n_samples: N >= 1. spec: a :class:`Spec` or its JSON dict (default :func:`default_spec`).
      seed: the sweep's seed. joint: the nominal joint (default ``paper_joint()``).
      reference: default the paper reference over ``duration`` s after its warm-up (then
        ``ref_frequency`` may be swept); or any :class:`fricjax.reference.Reference`.
      dt, substeps: control period [s] and plant sub-steps per period, as in ``simulate``.
      chunk: samples per compiled call (default :func:`default_chunk`); rounded up so the runs
        divide evenly over the devices.
      devices: default ``jax.local_devices()``; the runs axis is sharded over them.
      process_index, process_count: this host's share of a multi-host sweep (default
        ``jax.process_index()``/``jax.process_count()``): it evaluates a contiguous block of the
        samples and, when ``process_count > 1``, the blocks are all-gathered so every process
        returns the full result (``docs/sweep.md``).
      fuse: run all controllers in one compiled program (:func:`fused`: one compile, but every
        run carries every controller's arithmetic) or one program per controller. Default:
        fused for at most :data:`FUSE_BELOW_RUNS` runs (samples x controllers), where compile
        time dominates.

    Returns a :class:`SweepResult`. A diverged run is a row with status ``DIVERGED`` (never an
    exception). Bad input raises a :class:`fricjax.errors.FricjaxError` before anything runs.
    """
    joint = paper_joint() if joint is None else joint
    if not isinstance(n_samples, (int, np.integer)) or isinstance(n_samples, bool) or n_samples < 1:
        raise SpecError(
            message(
                "n_samples",
                "an integer >= 1",
                n_samples,
                "pass the number of samples, e.g. --samples 1000",
            )
        )
    seed = _check_seed(seed)
    if chunk is not None and (not isinstance(chunk, (int, np.integer)) or chunk < 1):
        raise SpecError(message("chunk", "an integer >= 1", chunk, "pass e.g. --chunk 64"))
    names, ctrls, gains = _controller_set(controllers)
    paper = reference is None
    if paper:
        reference = paper_reference(dt, duration=duration)
        paper_args = (0.1, 0.5)  # paper_reference's default f and t0
    else:
        paper_args = None
    spec = default_spec() if spec is None else spec
    vspec = validate_spec(spec, joint, paper=paper)
    # simulate's own checks (dt, substeps, reference, nominal joint) before anything runs:
    validate_joint(joint, dt_sub=dt / substeps)
    reference = jax.tree_util.tree_map(lambda x: np.asarray(x, dtype=float), reference)
    from fricjax.simulate import _check_inputs

    _check_inputs(joint, fused(ctrls), reference, dt, substeps, None)

    pcount = jax.process_count() if process_count is None else int(process_count)
    pindex = jax.process_index() if process_index is None else int(process_index)
    if not 0 <= pindex < pcount:
        raise SpecError(
            message(
                "process_index", f"an index in [0, {pcount})", pindex, "pass jax.process_index()"
            )
        )
    start = (n_samples * pindex) // pcount
    stop = (n_samples * (pindex + 1)) // pcount

    # Every sample of this process is drawn up front (in fixed-size blocks, so one compiled
    # sampler serves any N) and every drawn joint is checked, e.g. the plant sub-step against
    # the stiffest combination of sigma0 and inertia, before the first simulation.
    n_local = stop - start
    values, keys = _draw_all(vspec, seed, start, n_local)
    for lo in range(0, n_local, _DRAW_BLOCK):
        take = min(_DRAW_BLOCK, n_local - lo)
        plant = {
            n: values[lo : lo + take, c]
            for c, n in enumerate(vspec.names)
            if n not in ("ref_amplitude", "ref_frequency")
        }
        try:
            validate_joint(perturb(joint, plant), dt_sub=dt / substeps)
        except FricjaxError as err:  # name the spec as the culprit, keep the joint's message
            raise SpecError(f"spec: a drawn joint is not valid: {err}") from None

    devices = list(jax.local_devices() if devices is None else devices)
    ndev = len(devices)
    K = len(names)
    if fuse is None:
        fuse = n_local * K <= FUSE_BELOW_RUNS
    groups = [tuple(range(K))] if fuse else [(k,) for k in range(K)]
    G = len(groups[0])
    chunk = default_chunk(G, ndev) if chunk is None else int(chunk)
    chunk = max(1, min(chunk, n_local))
    # The runs divide evenly over the devices, in a multiple of _LANES per device: XLA's CPU
    # code rounds a run differently in a vector lane and in the scalar remainder loop (measured
    # 5e-14 relative in RMS), so full lanes make every result independent of chunk and devices.
    while (chunk * G) % (ndev * _LANES):
        chunk += 1
    from fricjax.batch import AXIS, device_mesh

    mesh = device_mesh(devices)
    sharding = NamedSharding(mesh, P(AXIS))
    replicated = NamedSharding(mesh, P())
    try:
        hash(joint)
        static_joint, joint_d = joint, None
    except TypeError:  # array-valued fields: pass it as data
        static_joint = None
        from fricjax.friction import static_exponents

        joint_d = jax.device_put(
            jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=float), static_exponents(joint)),
            replicated,
        )
    ref_d = jax.device_put(reference, replicated)
    cidx = np.tile(np.arange(G), chunk)

    def inputs(lo):
        idx = np.minimum(np.arange(lo, lo + chunk), n_local - 1)  # pad with the last sample
        runs = (np.repeat(values[idx], G, axis=0), np.repeat(keys[idx], G, axis=0), cidx)
        return [jax.device_put(x, sharding) for x in runs]

    t_compile = time.perf_counter()
    lowered = []
    for group in groups if n_local else []:
        setup = _Setup(
            vspec,
            tuple(ctrls[k] for k in group),
            float(dt),
            int(substeps),
            paper_args,
            static_joint,
        )
        gains_d = jax.device_put(tuple(gains[k] for k in group), replicated)
        lowered.append(
            (group, _evaluate_jit.lower(setup, joint_d, gains_d, ref_d, *inputs(0), mesh), gains_d)
        )
    # XLA compiles outside the GIL: the programs compile side by side on the cores.
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=max(1, len(lowered))) as pool:
        done = list(pool.map(lambda t: t[1].compile(), lowered))
    programs = [(group, compiled, gains_d) for (group, _, gains_d), compiled in zip(lowered, done)]
    t_compile = time.perf_counter() - t_compile

    from tqdm.auto import tqdm

    bar = tqdm(
        total=n_local,
        unit="sample",
        desc="sweep",
        disable=not progress,
        file=sys.stderr,
        leave=False,
    )
    fields = RunMetrics._fields
    metrics = RunMetrics(
        *(np.zeros((n_local, K), dtype=np.int64 if f == "status" else float) for f in fields)
    )
    t_run = time.perf_counter()

    def fetch(ms, lo):
        take = min(chunk, n_local - lo)
        for group, m in ms:
            for f, x in zip(fields, m):
                getattr(metrics, f)[lo : lo + take, list(group)] = np.asarray(x).reshape(
                    chunk, len(group)
                )[:take]
        bar.update(take)

    try:
        pending = None
        for lo in range(0, n_local, chunk):
            args = inputs(lo)
            ms = [
                (group, compiled(joint_d, gains_d, ref_d, *args))  # asynchronous dispatch
                for group, compiled, gains_d in programs
            ]
            if pending is not None:  # fetch the previous chunk while this one runs
                fetch(*pending)
            pending = (ms, lo)
        if pending is not None:
            fetch(*pending)
    finally:
        bar.close()
    t_run = time.perf_counter() - t_run
    if pcount > 1:
        metrics, values = _gather(metrics, values, n_samples, pcount)
    n_periods = len(reference.t)
    timing = {
        "compile_s": t_compile,
        "run_s": t_run,
        "n_devices": ndev,
        "chunk": chunk,
        "n_processes": pcount,
        "fused": bool(fuse),
        "substeps_per_s": n_local * K * n_periods * substeps / max(t_run, 1e-12),
    }
    return SweepResult(
        names,
        vspec.names,
        values,
        metrics,
        seed,
        spec_to_json(spec if isinstance(spec, Spec) else spec_from_json(spec)),
        timing,
    )


def _gather(metrics: RunMetrics, values: np.ndarray, n_samples: int, pcount: int):
    """All-gather the per-process blocks (padded to a common length) in process order."""
    from jax.experimental import multihost_utils

    width = -(-n_samples // pcount) + 1
    sizes = [(n_samples * (p + 1)) // pcount - (n_samples * p) // pcount for p in range(pcount)]

    def pad(x):
        out = np.zeros((width,) + x.shape[1:], dtype=x.dtype)
        out[: len(x)] = x
        return out

    local = (pad(values),) + tuple(pad(np.asarray(getattr(metrics, f))) for f in RunMetrics._fields)
    gathered = multihost_utils.process_allgather(local, tiled=False)
    joined = [
        np.concatenate([np.asarray(g)[p, : sizes[p]] for p in range(pcount)]) for g in gathered
    ]
    return RunMetrics(*joined[1:]), joined[0]


# --------------------------------------------------------------------------------------------
# Summary, files and plots
# --------------------------------------------------------------------------------------------


def _rankdata(x):
    from scipy.stats import rankdata

    return rankdata(x)


def spearman(x, y) -> float:
    """Spearman rank correlation of two 1-D arrays ``x``, ``y`` of shape ``(n,)`` (``nan`` if
    either is constant)."""
    rx, ry = _rankdata(np.asarray(x)), _rankdata(np.asarray(y))
    if np.std(rx) == 0 or np.std(ry) == 0:
        return math.nan
    return float(np.corrcoef(rx, ry)[0, 1])


def _quantile(x, q):
    x = np.asarray(x, dtype=float)
    return (
        float(np.quantile(x, q))
        if np.all(np.isfinite(x)) or np.mean(np.isinf(x)) < 1 - q
        else math.inf
    )


def p_beats(result: SweepResult, a: str, b: str) -> tuple[float, tuple[float, float]]:
    """Fraction of samples on which controller ``a`` has a lower RMS than ``b`` (a diverged run
    has infinite RMS, two diverged runs are no win), and its 95 % Wilson interval."""
    i, j = result.controllers.index(a), result.controllers.index(b)
    ra, rb = result.metrics.rms[:, i], result.metrics.rms[:, j]
    wins = int(np.sum(ra < rb))
    n = len(ra)
    p = wins / n
    z = 1.959963984540054
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return p, (max(0.0, centre - half), min(1.0, centre + half))


def summarize(result: SweepResult, *, chatter_bound: float | None = None, joint=None) -> dict:
    """The ``summary.json`` content: per controller the quantiles of RMS (and of max error, peak
    torque, chatter), the fractions diverged / saturated / over the chatter bound
    (``chatter_over_bound``), the rank correlation of RMS with each parameter;
    ``p_proposed_beats_dob`` (None unless both are in the set) and ``p_beats_dob``
    ``{name: P}`` (with ``p_beats_dob_ci95``, the Wilson intervals) for every controller against
    the one named ``"dob"``. ``chatter_bound`` [N m] defaults to
    :func:`fricjax.compare.default_chatter_bound` of ``joint`` (default ``paper_joint()``)."""
    from fricjax.compare import default_chatter_bound

    if chatter_bound is None:
        chatter_bound = default_chatter_bound(paper_joint() if joint is None else joint)
    chatter_bound = float(chatter_bound)
    m = result.metrics
    ctrls = {}
    for k, name in enumerate(result.controllers):
        rms = m.rms[:, k]
        entry = {
            "rms_median": _quantile(rms, 0.5),
            "rms_p05": _quantile(rms, 0.05),
            "rms_p95": _quantile(rms, 0.95),
            "rms_mean": float(np.mean(rms)) if np.all(np.isfinite(rms)) else math.inf,
            "max_error_median": _quantile(m.max_error[:, k], 0.5),
            "max_error_p95": _quantile(m.max_error[:, k], 0.95),
            "peak_torque_median": _quantile(m.peak_torque[:, k], 0.5),
            "peak_torque_p95": _quantile(m.peak_torque[:, k], 0.95),
            "chatter_median": _quantile(m.chatter[:, k], 0.5),
            "chatter_p95": _quantile(m.chatter[:, k], 0.95),
            "chatter_over_bound": float(np.mean(~(m.chatter[:, k] <= chatter_bound))),
            "diverged_fraction": float(np.mean(m.status[:, k] == DIVERGED)),
            "saturated_fraction": float(np.mean(m.status[:, k] == SATURATED)),
        }
        ok = np.isfinite(rms)
        entry["rank_correlation"] = {
            n: (spearman(result.params[ok, p], rms[ok]) if ok.sum() > 2 else math.nan)
            for p, n in enumerate(result.names)
        }
        ctrls[name] = entry
    out = {
        "controllers": ctrls,
        "p_proposed_beats_dob": None,
        "p_proposed_beats_dob_ci95": None,
        "n_samples": int(len(result.params)),
        "seed": result.seed,
        "spec": result.spec,
    }
    out["chatter_bound"] = chatter_bound
    if "proposed" in result.controllers and "dob" in result.controllers:
        p, ci = p_beats(result, "proposed", "dob")
        out["p_proposed_beats_dob"], out["p_proposed_beats_dob_ci95"] = p, list(ci)
    out["p_beats_dob"], out["p_beats_dob_ci95"] = {}, {}
    if "dob" in result.controllers:
        for a in result.controllers:
            if a != "dob":
                p, ci = p_beats(result, a, "dob")
                out["p_beats_dob"][a], out["p_beats_dob_ci95"][a] = p, list(ci)
    wins = {}
    for a in result.controllers:
        for b in result.controllers:
            if a != b:
                wins[f"{a}<{b}"] = p_beats(result, a, b)[0]
    out["p_lower_rms"] = wins
    return out


def csv_rows(result: SweepResult) -> tuple[list[str], list[list]]:
    """Header and rows of the per-sample CSV: sample, parameter values, then per controller
    rms, max_error, peak_torque, chatter, saturated_fraction, status."""
    fields = ("rms", "max_error", "peak_torque", "chatter", "saturated_fraction", "status")
    header = ["sample", *result.names] + [f"{c}_{f}" for c in result.controllers for f in fields]
    rows = []
    m = result.metrics
    for i in range(len(result.params)):
        row = [i, *(repr(float(x)) for x in result.params[i])]
        for k in range(len(result.controllers)):
            row += [repr(float(getattr(m, f)[i, k])) for f in fields[:-1]]
            row.append(STATUS_NAMES[int(m.status[i, k])])
        rows.append(row)
    return header, rows


def influential(result: SweepResult, controller: str, n: int = 3) -> list[str]:
    """The ``n`` parameters with the largest |Spearman correlation| with ``controller``'s RMS."""
    k = result.controllers.index(controller)
    rms = result.metrics.rms[:, k]
    ok = np.isfinite(rms)
    if ok.sum() < 3:
        return []
    scores = [
        (abs(c) if math.isfinite(c := spearman(result.params[ok, p], rms[ok])) else -1, name)
        for p, name in enumerate(result.names)
    ]
    scores.sort(reverse=True)
    return [name for s, name in scores[:n] if s >= 0]


def plot_sweep(result: SweepResult, n_params: int = 3):
    """A figure: the ECDF of RMS per controller (left) and RMS against the ``n_params`` most
    influential parameters of the last controller (by rank correlation). Returns the figure."""
    import matplotlib.pyplot as plt

    focus = result.controllers[-1]
    top = influential(result, focus, n_params)
    fig, axes = plt.subplots(
        1, 1 + max(len(top), 1), figsize=(4.2 * (1 + max(len(top), 1)), 3.6), squeeze=False
    )
    ax = axes[0, 0]
    n = len(result.params)
    for k, name in enumerate(result.controllers):
        x = np.sort(result.metrics.rms[:, k])
        fin = np.isfinite(x)
        ax.step(
            x[fin],
            np.arange(1, fin.sum() + 1) / n,
            where="post",
            label=f"{name} (diverged {np.mean(~fin):.0%})" if (~fin).any() else name,
        )
    ax.set_xscale("log")
    ax.set_xlabel("RMS tracking error [rad]")
    ax.set_ylabel("fraction of samples")
    ax.set_title(f"ECDF over {n} joints")
    ax.legend(fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    for a, name in zip(axes[0, 1:], top):
        p = result.names.index(name)
        for k, cname in enumerate(result.controllers):
            rms = result.metrics.rms[:, k]
            ok = np.isfinite(rms)
            a.scatter(result.params[ok, p], rms[ok], s=6, alpha=0.5, label=cname)
        a.set_yscale("log")
        a.set_xlabel(name)
        a.set_ylabel("RMS [rad]")
        k = result.controllers.index(focus)
        ok = np.isfinite(result.metrics.rms[:, k])
        a.set_title(
            f"{focus}: rank corr. {spearman(result.params[ok, p], result.metrics.rms[ok, k]):+.2f}"
        )
        a.grid(True, which="both", alpha=0.3)
    if not top:
        axes[0, 1].axis("off")
    fig.tight_layout()
    return fig


def write_outputs(result: SweepResult, out_dir, *, chatter_bound: float | None = None) -> dict:
    """Write ``samples.csv``, ``summary.json`` and ``sweep.png`` into ``out_dir`` atomically;
    returns the summary (``chatter_bound`` as in :func:`summarize`)."""
    from pathlib import Path

    from fricjax.io import save_figure_atomic, write_atomic, write_json_atomic

    out = Path(out_dir)
    header, rows = csv_rows(result)

    def write_csv(tmp):
        with open(tmp, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(header)
            w.writerows(rows)

    write_atomic(out / "samples.csv", write_csv)
    summary = summarize(result, chatter_bound=chatter_bound)
    summary["timing"] = result.timing
    write_json_atomic(out / "summary.json", summary)
    import matplotlib.pyplot as plt

    fig = plot_sweep(result)
    try:
        save_figure_atomic(fig, out / "sweep.png", dpi=120)
    finally:
        plt.close(fig)
    return summary
