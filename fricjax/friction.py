"""Ground-truth friction models: static Stribeck map, Dahl and LuGre (paper eq. 2).

Every model is a NamedTuple of parameters; the functions dispatch on its type at trace time, so a
joint's friction model is chosen by the parameters it carries:

* ``friction_init(p)`` -> internal state ``z`` (rad; 0 for static models),
* ``friction_step(p, z, v, dt)`` -> ``(z_new, F_avg)``: the state advanced over ``dt`` seconds with
  the velocity ``v`` held, and the friction force averaged over that interval (N m),
* ``steady_state(p, v)`` -> the friction at constant velocity (N m).

The single-state models share ``z' = v - a(v) z`` with ``a >= 0``; ``exp_step`` integrates it
exactly (DESIGN.md point 8), so it is stable at any step and any stiffness (sigma0 up to 1e6 and
beyond). Sign convention: ``F > 0`` for ``v > 0`` (the joint is ``J qdd = tau - F``).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from fricjax._util import concrete, phi1, phi2, safe_pow_abs
from fricjax.errors import ParameterError, message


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


def _rate(p, v):
    """``a(v) >= 0`` of the single-state models [1/s]."""
    if isinstance(p, LuGreParams):
        return p.sigma0 * jnp.abs(v) / stribeck_level(p.stribeck, v)
    if isinstance(p, DahlParams):
        return p.sigma0 * jnp.abs(v) / p.fc
    from fricjax.fuzzy import FuzzyParams, fuzzy_alpha

    if isinstance(p, FuzzyParams):
        return -fuzzy_alpha(p, v)
    raise TypeError(f"friction: unknown model {type(p).__name__}")


def friction_init(p):
    """Initial internal state (rad): 0 (unloaded bristles / relaxed spring)."""
    del p
    return jnp.zeros(())


def friction_step(p, z, v, dt):
    """Advance the friction state over ``dt`` [s] at velocity ``v`` [rad/s].

    Returns ``(z_new, F_avg)``, ``F_avg`` the friction averaged over the step [N m]. For the
    static map ``z`` is carried unchanged and ``F_avg = stribeck(p, v)``.
    """
    if isinstance(p, StribeckParams):
        return z, stribeck(p, v)
    z_new, z_avg = exp_step(z, v, _rate(p, v), dt)
    return z_new, _force(p, z, z_new, z_avg, v, dt)


def friction_step_ramp(p, z, v0, v1, dt):
    """Like :func:`friction_step` for a velocity ramping linearly from ``v0`` to ``v1``.

    When the ramp crosses zero (a motion reversal inside the step) the interval is split at the
    crossing and each part advanced exactly at its mean velocity, so the bristles are unloaded
    and reloaded as the true path does; otherwise one step at the mean velocity. This keeps the
    simulator second-order accurate through reversals. Returns ``(z_new, F_avg)``.
    """
    if isinstance(p, StribeckParams):
        return z, stribeck(p, 0.5 * (v0 + v1))
    cross = v0 * v1 < 0
    denom = jnp.where(cross, v0 - v1, 1.0)
    theta = jnp.where(cross, v0 / denom, 1.0)  # fraction of the step before the reversal
    vm = 0.5 * (v0 + v1)
    u1 = jnp.where(cross, 0.5 * v0, vm)
    u2 = jnp.where(cross, 0.5 * v1, 0.0)
    d1, d2 = theta * dt, (1.0 - theta) * dt
    z1, za1 = exp_step(z, u1, _rate(p, u1), d1)
    z2, za2 = exp_step(z1, u2, _rate(p, u2), d2)
    z_avg = theta * za1 + (1.0 - theta) * za2
    v_avg = theta * u1 + (1.0 - theta) * u2
    return z2, _force(p, z, z2, z_avg, v_avg, dt)


def _force(p, z, z_new, z_avg, v, dt):
    """Mean friction over a step from the state's start, end and mean, and the mean velocity."""
    if isinstance(p, LuGreParams):
        return p.sigma0 * z_avg + p.sigma1 * (z_new - z) / dt + p.stribeck.fv * v
    if isinstance(p, DahlParams):
        return p.sigma0 * z_avg
    return p.sigma0 * z_avg + p.d0 * v  # fuzzy model, eq. 9


def steady_state(p, v):
    """Friction at constant velocity ``v`` [N m] (shape of ``v``)."""
    if isinstance(p, StribeckParams):
        return stribeck(p, v)
    if isinstance(p, LuGreParams):
        return stribeck(p.stribeck, v)
    if isinstance(p, DahlParams):
        return jnp.sign(v) * p.fc
    from fricjax.fuzzy import FuzzyParams, fuzzy_steady_state

    if isinstance(p, FuzzyParams):
        return fuzzy_steady_state(p, v)
    raise TypeError(f"steady_state: unknown model {type(p).__name__}")


def validate_friction(p, name: str = "friction") -> None:
    """Raise :class:`ParameterError` for non-physical concrete parameters (before tracing)."""
    import numpy as np

    def check(field, x, ok, expected, fix):
        a = concrete(x)
        if a is not None and not np.all(ok(a)):
            raise ParameterError(message(f"{name}.{field}", expected, a.tolist(), fix))

    if isinstance(p, LuGreParams):
        check(
            "sigma0",
            p.sigma0,
            lambda a: a > 0,
            "a positive stiffness in N m/rad",
            "pass the presliding stiffness (typ. 1e3..1e6)",
        )
        check(
            "sigma1",
            p.sigma1,
            lambda a: a >= 0,
            "a damping >= 0 in N m s/rad",
            "pass 0 or a positive bristle damping",
        )
        validate_friction(p.stribeck, f"{name}.stribeck")
    elif isinstance(p, StribeckParams):
        for f in ("fc_pos", "fc_neg"):
            check(
                f,
                getattr(p, f),
                lambda a: a >= 0,
                "a level >= 0 in N m",
                "pass Coulomb levels as magnitudes",
            )
        for f in ("fs_pos", "fs_neg"):
            check(
                f,
                getattr(p, f),
                lambda a: a >= 0,
                "a level >= 0 in N m",
                "pass static levels as magnitudes",
            )
        check(
            "vs", p.vs, lambda a: a > 0, "a positive Stribeck velocity in rad/s", "pass e.g. 0.01"
        )
        check("delta", p.delta, lambda a: a > 0, "a positive shape exponent", "pass e.g. 2")
        check("fv", p.fv, lambda a: a >= 0, "a viscous coefficient >= 0", "pass 0 or more")
        if isinstance(p, StribeckParams):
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
    elif isinstance(p, DahlParams):
        check(
            "sigma0",
            p.sigma0,
            lambda a: a > 0,
            "a positive stiffness in N m/rad",
            "pass the presliding stiffness",
        )
        check("fc", p.fc, lambda a: a > 0, "a positive Coulomb level in N m", "pass e.g. 0.05")
    else:
        from fricjax.fuzzy import FuzzyParams, validate_fuzzy

        if isinstance(p, FuzzyParams):
            validate_fuzzy(p, name)
        else:
            from fricjax.errors import FricjaxTypeError

            raise FricjaxTypeError(
                message(
                    name,
                    "StribeckParams, DahlParams, LuGreParams or FuzzyParams",
                    type(p).__name__,
                    "build one of the fricjax.friction models",
                )
            )
