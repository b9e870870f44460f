"""Ground-truth friction models: static Stribeck map, Dahl and LuGre (paper eq. 2).

Every model is a NamedTuple of parameters; the functions dispatch on its type at trace time through
one registry (:data:`MODELS`, :func:`register_model`: this module's models here, the fuzzy model in
:mod:`fricjax.fuzzy`), so a joint's friction model is chosen by the parameters it carries:

* ``friction_init(p)`` -> internal state ``z`` (rad; 0 for static models),
* ``friction_step(p, z, v, dt)`` -> ``(z_new, F_avg)``: the state advanced over ``dt`` seconds with
  the velocity ``v`` held, and the friction force averaged over that interval (N m),
* ``steady_state(p, v)`` -> the friction at constant velocity (N m).

The single-state models share ``z' = v - a(v) z`` with ``a >= 0``; ``exp_step`` integrates it
exactly (docs/design.md point 8), so it is stable at any step and any stiffness (sigma0 up to 1e6
and beyond). Sign convention: ``F > 0`` for ``v > 0`` (the joint is ``J qdd = tau - F``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from fricjax._util import concrete, phi1, phi2, safe_pow_abs
from fricjax.errors import FricjaxTypeError, ParameterError, message


class StribeckParams(NamedTuple):
    """Static Stribeck map, separate levels for positive and negative velocity.

    ``F(v) = sign(v) g(v) + fv v``, ``g(v) = fc + (fs - fc) exp(-(|v|/vs)**delta)`` with the
    ``_pos`` levels for ``v > 0`` and the ``_neg`` levels (magnitudes, > 0) for ``v < 0``.
    """

    fc_pos: float  # Coulomb level, v > 0 [N m]
    fc_neg: float  # Coulomb level, v < 0 (magnitude) [N m]
    fs_pos: float  # static (break-away) level, v > 0 [N m]
    fs_neg: float  # static level, v < 0 (magnitude) [N m]
    vs: float  # Stribeck velocity [rad/s]
    delta: float = 2.0  # shape exponent [-]
    fv: float = 0.0  # viscous coefficient [N m s/rad]

    @classmethod
    def symmetric(cls, fc, fs, vs, delta=2.0, fv=0.0) -> StribeckParams:
        """The same levels for both directions."""
        return cls(fc, fc, fs, fs, vs, delta, fv)


class DahlParams(NamedTuple):
    """Dahl model: ``z' = v - sigma0 |v| z / fc``, ``F = sigma0 z`` (presliding spring)."""

    sigma0: float  # presliding stiffness [N m/rad]
    fc: float  # Coulomb level [N m]


class LuGreParams(NamedTuple):
    """LuGre model on top of a Stribeck map.

    ``z' = v - sigma0 |v| z / g(v)``, ``F = sigma0 z + sigma1 z' + sigma2 v``, where ``g`` is the
    Coulomb + Stribeck level of ``stribeck`` and ``sigma2`` is its viscous coefficient ``fv``: the
    steady state is exactly ``stribeck(p.stribeck, v)``.
    """

    stribeck: StribeckParams
    sigma0: float  # bristle stiffness [N m/rad]
    sigma1: float  # bristle damping [N m s/rad]

    @property
    def sigma2(self):
        """Viscous coefficient [N m s/rad] (the Stribeck map's ``fv``)."""
        return self.stribeck.fv


def stribeck_level(p: StribeckParams, v):
    """Coulomb + Stribeck level ``g(v) > 0`` of the side of ``v`` [N m]; shape of ``v``."""
    pos = v >= 0
    fc = jnp.where(pos, p.fc_pos, p.fc_neg)
    fs = jnp.where(pos, p.fs_pos, p.fs_neg)
    return fc + (fs - fc) * jnp.exp(-abs_pow(v / p.vs, p.delta))


class StaticExponent(float):
    """A Stribeck exponent known when the program is traced: a float that JAX treats as part of
    the pytree structure (no leaves), so ``jit`` compiles :func:`abs_pow` for its value.

    Made by :func:`static_exponents`; arithmetic is a Python float's. A jit cache entry per value.
    """

    def __repr__(self):
        return f"StaticExponent({float(self)!r})"


jax.tree_util.register_pytree_node(
    StaticExponent, lambda x: ((), float(x)), lambda aux, _: StaticExponent(aux)
)


def _integer_exponent(p):
    """``p`` as a Python int when it is concrete at trace time and one integer value >= 1
    (all entries equal for an array), else None."""
    if isinstance(p, jax.core.Tracer):
        return None
    a = concrete(p)
    if a is None or a.size == 0:
        return None
    k = float(a.flat[0])
    if not (np.all(a == k) and k == round(k) and 1 <= k <= 16):
        return None
    return int(k)


def abs_pow(x, p):
    """``|x|**p`` (shape of ``x``), specialized at trace time for an integer exponent.

    ``p`` concrete (a float, a NumPy value or :class:`StaticExponent`) and integer-valued: ``x*x``
    for 2 and ``lax.integer_pow`` otherwise (multiplications, no ``pow``: the paper's
    ``delta = 2`` costs three vectorized ``pow`` per plant sub-step in the general form); the
    results agree with the general :func:`fricjax._util.safe_pow_abs` to rounding (~1e-16
    relative). Any other ``p`` (traced, e.g. under ``grad`` with respect to ``delta``): the
    general form, with finite gradients at ``x = 0``.
    """
    k = _integer_exponent(p)
    if k is None:
        return safe_pow_abs(x, p)
    if k == 2:
        return x * x
    if k % 2:  # |x|, with the general form's derivative 0 at x = 0
        ax = jnp.abs(x)
        x = jnp.where(ax > 0, ax, 0.0)
    return jax.lax.integer_pow(x, k)


def static_exponents(p):
    """``p`` (a friction model, a :class:`fricjax.plant.Joint` or any NamedTuple holding one)
    with every concrete, integer-valued Stribeck ``delta`` replaced by a
    :class:`StaticExponent`, so that a jitted simulation compiles :func:`abs_pow` for it. An
    array of one repeated value (a stacked batch of joints) becomes one scalar. Traced or
    non-integer exponents are left as they are."""
    if isinstance(p, StribeckParams):
        k = _integer_exponent(p.delta)
        return p if k is None else p._replace(delta=StaticExponent(k))
    if isinstance(p, tuple) and hasattr(p, "_fields"):
        new = [static_exponents(x) for x in p]
        if any(a is not b for a, b in zip(new, p)):
            return type(p)(*new)
    return p


def stribeck(p: StribeckParams, v):
    """Static friction map ``sign(v) g(v) + fv v`` [N m]; ``F(0) = 0``."""
    return jnp.sign(v) * stribeck_level(p, v) + p.fv * v


def exp_step(z, v, a, dt):
    """Exact solution of ``z' = v - a z`` over ``dt`` with ``v, a >= 0`` held.

    Returns ``(z_new, z_avg)``: the state after ``dt`` and its mean over the interval. Uses
    ``expm1`` and series forms so ``a -> 0`` (pure integrator) and ``a dt >> 1`` are both exact.
    """
    x = a * dt
    r = v - a * z
    return z + r * dt * phi1(x), z + r * dt * phi2(x)


# ------------------------------------------------------------------------------------------
# The model registry: the one place that says which functions a parameter type uses.


class Model(NamedTuple):
    """The functions of one friction model, registered for its parameter type.

    * ``rate(p, v)``: ``a(v) >= 0`` [1/s] of the single-state ``z' = v - a(v) z``, or ``None``
      for a static map (no state; the force is then ``steady``);
    * ``force(p, z, z_new, z_avg, v, dt)``: the mean friction over a step [N m] from the state's
      start, end and mean [rad] and the mean velocity [rad/s];
    * ``steady(p, v)``: the friction at constant velocity [N m] (shape of ``v``);
    * ``validate(p, name)``: raise for non-physical concrete parameters (before tracing).
    """

    rate: Callable | None
    force: Callable | None
    steady: Callable
    validate: Callable


#: parameter type -> :class:`Model`; the models of this module register below, the fuzzy model
#: in :mod:`fricjax.fuzzy` (so this module imports nothing of it).
MODELS: dict = {}


def register_model(param_type: type, model: Model) -> None:
    """Make ``param_type`` (a NamedTuple of parameters) a friction model of every function here."""
    MODELS[param_type] = model


def model_of(p, name: str = "friction") -> Model:
    """The registered :class:`Model` of parameters ``p`` (by type, base classes too)."""
    for t in type(p).__mro__:
        if t in MODELS:
            return MODELS[t]
    raise FricjaxTypeError(
        message(
            name,
            " or ".join(t.__name__ for t in MODELS) or "a registered friction model",
            type(p).__name__,
            "build one of the fricjax.friction / fricjax.fuzzy models "
            "(or register_model(type, Model(...)))",
        )
    )


def _rate(p, v):
    """``a(v) >= 0`` of the single-state models [1/s]."""
    return model_of(p).rate(p, v)


def friction_init(p):
    """Initial internal state (rad): 0 (unloaded bristles / relaxed spring)."""
    del p
    return jnp.zeros(())


def friction_step(p, z, v, dt):
    """Advance the friction state over ``dt`` [s] at velocity ``v`` [rad/s].

    Returns ``(z_new, F_avg)``, ``F_avg`` the friction averaged over the step [N m]. For the
    static map ``z`` is carried unchanged and ``F_avg = stribeck(p, v)``.
    """
    m = model_of(p)
    if m.rate is None:
        return z, m.steady(p, v)
    z_new, z_avg = exp_step(z, v, m.rate(p, v), dt)
    return z_new, m.force(p, z, z_new, z_avg, v, dt)


def friction_step_ramp(p, z, v0, v1, dt):
    """Like :func:`friction_step` for a velocity ramping linearly from ``v0`` to ``v1``.

    When the ramp crosses zero (a motion reversal inside the step) the interval is split at the
    crossing and each part advanced exactly at its mean velocity, so the bristles are unloaded
    and reloaded as the true path does; otherwise one step at the mean velocity. This keeps the
    simulator second-order accurate through reversals. Returns ``(z_new, F_avg)``.
    """
    m = model_of(p)
    if m.rate is None:
        return z, m.steady(p, 0.5 * (v0 + v1))
    cross = v0 * v1 < 0
    denom = jnp.where(cross, v0 - v1, 1.0)
    theta = jnp.where(cross, v0 / denom, 1.0)  # fraction of the step before the reversal
    vm = 0.5 * (v0 + v1)
    u1 = jnp.where(cross, 0.5 * v0, vm)
    u2 = jnp.where(cross, 0.5 * v1, 0.0)
    d1, d2 = theta * dt, (1.0 - theta) * dt
    z1, za1 = exp_step(z, u1, m.rate(p, u1), d1)
    z2, za2 = exp_step(z1, u2, m.rate(p, u2), d2)
    z_avg = theta * za1 + (1.0 - theta) * za2
    v_avg = theta * u1 + (1.0 - theta) * u2
    return z2, m.force(p, z, z2, z_avg, v_avg, dt)


def _force(p, z, z_new, z_avg, v, dt):
    """Mean friction over a step from the state's start, end and mean, and the mean velocity."""
    return model_of(p).force(p, z, z_new, z_avg, v, dt)


def steady_state(p, v):
    """Friction at constant velocity ``v`` [N m] (shape of ``v``)."""
    return model_of(p, "steady_state").steady(p, v)


def validate_friction(p, name: str = "friction") -> None:
    """Raise :class:`ParameterError` for non-physical concrete parameters (before tracing)."""
    model_of(p, name).validate(p, name)


def _check(name, field, x, ok, expected, fix):

    a = concrete(x)
    if a is not None and not np.all(ok(a)):
        raise ParameterError(message(f"{name}.{field}", expected, a.tolist(), fix))


def _validate_lugre(p: LuGreParams, name: str) -> None:
    _check(
        name,
        "sigma0",
        p.sigma0,
        lambda a: a > 0,
        "a positive stiffness in N m/rad",
        "pass the presliding stiffness (typ. 1e3..1e6)",
    )
    _check(
        name,
        "sigma1",
        p.sigma1,
        lambda a: a >= 0,
        "a damping >= 0 in N m s/rad",
        "pass 0 or a positive bristle damping",
    )
    validate_friction(p.stribeck, f"{name}.stribeck")


def _validate_stribeck(p: StribeckParams, name: str) -> None:

    for f in ("fc_pos", "fc_neg"):
        _check(
            name,
            f,
            getattr(p, f),
            lambda a: a >= 0,
            "a level >= 0 in N m",
            "pass Coulomb levels as magnitudes",
        )
    for f in ("fs_pos", "fs_neg"):
        _check(
            name,
            f,
            getattr(p, f),
            lambda a: a >= 0,
            "a level >= 0 in N m",
            "pass static levels as magnitudes",
        )
    _check(
        name, "vs", p.vs, lambda a: a > 0, "a positive Stribeck velocity in rad/s", "pass e.g. 0.01"
    )
    _check(name, "delta", p.delta, lambda a: a > 0, "a positive shape exponent", "pass e.g. 2")
    _check(name, "fv", p.fv, lambda a: a >= 0, "a viscous coefficient >= 0", "pass 0 or more")
    for s in ("pos", "neg"):
        fc, fs = concrete(getattr(p, f"fc_{s}")), concrete(getattr(p, f"fs_{s}"))
        if fc is not None and fs is not None and np.any(fc + fs <= 0):
            raise ParameterError(
                message(
                    f"{name}.fc_{s}",
                    "fc + fs > 0",
                    (fc.tolist(), fs.tolist()),
                    "a LuGre/Dahl model needs a positive level",
                )
            )


def _validate_dahl(p: DahlParams, name: str) -> None:
    _check(
        name,
        "sigma0",
        p.sigma0,
        lambda a: a > 0,
        "a positive stiffness in N m/rad",
        "pass the presliding stiffness",
    )
    _check(name, "fc", p.fc, lambda a: a > 0, "a positive Coulomb level in N m", "pass e.g. 0.05")


register_model(StribeckParams, Model(None, None, stribeck, _validate_stribeck))
register_model(
    DahlParams,
    Model(
        rate=lambda p, v: p.sigma0 * jnp.abs(v) / p.fc,
        force=lambda p, z, z_new, z_avg, v, dt: p.sigma0 * z_avg,
        steady=lambda p, v: jnp.sign(v) * p.fc,
        validate=_validate_dahl,
    ),
)
register_model(
    LuGreParams,
    Model(
        rate=lambda p, v: p.sigma0 * jnp.abs(v) / stribeck_level(p.stribeck, v),
        force=lambda p, z, z_new, z_avg, v, dt: (
            p.sigma0 * z_avg + p.sigma1 * (z_new - z) / dt + p.stribeck.fv * v
        ),
        steady=lambda p, v: stribeck(p.stribeck, v),
        validate=_validate_lugre,
    ),
)
