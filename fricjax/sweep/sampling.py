"""Drawing sweep samples: counter-based streams per sample, nominal values, ``perturb`` of a joint
by a drawn sample.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from fricjax.errors import FricjaxTypeError, SpecError, message
from fricjax.friction import LuGreParams, StribeckParams
from fricjax.plant import Joint, paper_joint
from fricjax.sweep.specs import _JSON_KEYS, _RANGE, PARAMETERS, Dist, Spec, spec_from_json

_NOISE_STREAM = 1_000_003  # fold_in id of a sample's torque-noise key (far from parameter ids)


_DRAW_BLOCK = 4096  # samples drawn per call of the (compiled once) sampler


_LANES = 8  # runs per device are a multiple of this (8 float64 lanes: AVX-512)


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
    if name == "load":
        need(
            joint.load is not None and len(joint.load.sin) > 0,
            "a joint with a position-dependent load",
            "remove load for a joint without one (identify --load finds it)",
        )
        return load_magnitude(joint.load)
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


def load_magnitude(load) -> float:
    """The magnitude of a position-dependent load [N m]: ``sqrt(sum_k sin_k^2 + cos_k^2)``
    (``m g l`` for gravity, ``m g l sin(q + q0)`` having ``sin_1 = m g l cos q0``, ``cos_1 =
    m g l sin q0``)."""
    return float(math.sqrt(sum(float(a) ** 2 + float(b) ** 2 for a, b in zip(load.sin, load.cos))))


def _describe(joint):
    kind = "rigid" if joint.transmission is None else "two-mass"
    return f"a {kind} joint with {type(joint.friction).__name__} friction"


def perturb(joint: Joint, values: Mapping[str, Any]) -> Joint:
    """``joint`` with the parameters in ``values`` (name -> value, any shape, traceable) set.

    Two-sided levels (``coulomb``, ``static``) are the mean of the two sides: both sides are
    scaled by ``value / nominal`` so the joint's asymmetry is kept (set to ``value`` if the
    nominal is 0). ``payload`` is added to the link inertia (to ``inertia`` if rigid). ``load``
    scales every coefficient of the joint's position-dependent load to that magnitude.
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
    if "load" in v and j.load is not None and len(j.load.sin) > 0:
        r = v["load"] / load_magnitude(j.load)  # every coefficient scaled: the shape kept
        j = j._replace(
            load=type(j.load)(tuple(a * r for a in j.load.sin), tuple(b * r for b in j.load.cos))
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
                "a fricjax.sweep.Spec or its JSON dict",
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
                    "build it with fricjax.sweep.uniform(...) etc.",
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
