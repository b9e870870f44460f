"""The fuzzy local friction model (paper eq. 3 to 9, Fig. 1).

Local linear models ``z' = alpha_i z + v``, ``F = sigma0 z + d0 v`` at node velocities ``v_i``,
blended by normalized memberships ``mu_i(v)`` (singleton fuzzifier, product inference and
centre-average defuzzifier reduce to these, docs/design.md point 2):

    z' = (sum_i mu_i(v) alpha_i) z + v,     F = sigma0 z + d0 v          (eq. 9)

The steady state of the simulated dynamics (eq. 9, docs/design.md point 1) is
``F_ss(v) = -sigma0 v / alpha(v) + d0 v``; ``alpha_i = -sigma0 |v_i| / F_i`` (eq. 8 with ``|v_i|``)
puts ``F_ss(v_i) = sign(v_i) F_i + d0 v_i`` exactly on the Stribeck levels ``F_i`` at the nodes.
At the node ``v = 0``, ``alpha = 0`` (pure Dahl spring, ``z ~ q``).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from fricjax.errors import ParameterError, ShapeError, message
from fricjax.friction import Model, StribeckParams, register_model, stribeck_level

#: The paper's seven local models, rad/s (docs/design.md point 6: Table II's 9-value row is a typo).
PAPER_NODES = (-0.5, -0.1, -0.01, 0.0, 0.01, 0.1, 0.5)


class Triangular(NamedTuple):
    """Triangular memberships: a partition of unity over sorted nodes (piecewise-linear
    interpolation), saturating at 1 on the outer nodes beyond them."""


class Gaussian(NamedTuple):
    """Normalized Gaussian memberships; ``width`` [-] is the standard deviation of node i relative
    to its mean distance to its neighbours."""

    width: float = 0.5


class FuzzyParams(NamedTuple):
    """Parameters of eq. 9. ``nodes``/``alpha`` have shape ``(n,)``; nodes sorted, distinct."""

    nodes: jax.Array  # node velocities v_i [rad/s], (n,)
    alpha: jax.Array  # local rates alpha_i <= 0 [1/s], (n,)
    sigma0: float  # stiffness [N m/rad]
    d0: float  # viscous coefficient [N m s/rad]
    membership: Triangular | Gaussian = Triangular()


def memberships(nodes, v, membership=Triangular()):
    """Normalized memberships ``mu_i(v)``: shape ``v.shape + (n,)``, summing to 1 everywhere."""
    nodes = jnp.asarray(nodes)
    v = jnp.asarray(v)[..., None]
    if nodes.shape[0] == 1:
        return jnp.ones(v.shape[:-1] + (1,))
    if isinstance(membership, Gaussian):
        gaps = jnp.diff(nodes)
        spacing = jnp.concatenate([gaps[:1], (gaps[1:] + gaps[:-1]) / 2, gaps[-1:]])
        s = membership.width * spacing
        return jax.nn.softmax(-0.5 * ((v - nodes) / s) ** 2, axis=-1)
    if not isinstance(membership, Triangular):
        raise TypeError(f"memberships: unknown membership {type(membership).__name__}")
    # Hat functions; the outer hats are extended flat so the sum is 1 beyond the outer nodes.
    left = jnp.concatenate([nodes[:1] - 1.0, nodes[:-1]])
    right = jnp.concatenate([nodes[1:], nodes[-1:] + 1.0])
    rise = (v - left) / (nodes - left)
    fall = (right - v) / (right - nodes)
    rise = rise.at[..., 0].set(1.0)
    fall = fall.at[..., -1].set(1.0)
    return jnp.clip(jnp.minimum(rise, fall), 0.0, 1.0)


def fuzzy_alpha(p: FuzzyParams, v):
    """Blended rate ``alpha(v) = sum_i mu_i(v) alpha_i`` [1/s] (eq. 9); shape of ``v``."""
    return memberships(p.nodes, v, p.membership) @ jnp.asarray(p.alpha)


def fuzzy_steady_state(p: FuzzyParams, v):
    """Steady state of eq. 9: ``F_ss = -sigma0 v / alpha(v) + d0 v`` [N m]; 0 where alpha = 0."""
    v = jnp.asarray(v)
    a = fuzzy_alpha(p, v)
    nz = a < 0
    safe = jnp.where(nz, a, -1.0)
    return jnp.where(nz, -p.sigma0 * v / safe, 0.0) + p.d0 * v


def alpha_from_levels(nodes, levels, sigma0):
    """Eq. 8 with ``|v_i|``: ``alpha_i = -sigma0 |v_i| / F_i`` [1/s]; ``levels`` F_i > 0 [N m]."""
    return -sigma0 * jnp.abs(jnp.asarray(nodes)) / jnp.asarray(levels)


def fuzzy_from_stribeck(
    stribeck: StribeckParams, nodes=PAPER_NODES, sigma0=1e4, membership=Triangular()
) -> FuzzyParams:
    """Fuzzy model whose steady state passes through the Stribeck map at the nodes.

    ``F_i = g(v_i)`` (the Coulomb + Stribeck level of that side), ``d0 = fv``. ``nodes``
    ``(n,)`` [rad/s], ``sigma0`` [N m/rad].
    """
    nodes = jnp.asarray(nodes, dtype=float)
    levels = stribeck_level(stribeck, nodes)
    return FuzzyParams(
        nodes, alpha_from_levels(nodes, levels, sigma0), sigma0, stribeck.fv, membership
    )


def alpha_bounds(nodes, sigma0, fc, fs):
    """Eq. 8's bounds on ``alpha_i``: ``-sigma0 |v_i| / F_S <= alpha_i <= -sigma0 |v_i| / F_C``.

    Returns ``(lower, upper)``, each ``(n,)`` [1/s] (both 0 at the node ``v = 0``).
    """
    av = jnp.abs(jnp.asarray(nodes, dtype=float))
    return -sigma0 * av / fc, -sigma0 * av / fs


def check_alpha_bounds(alpha, nodes, sigma0, fc, fs, rtol=1e-9):
    """Boolean mask ``(n,)``: which ``alpha_i`` satisfy :func:`alpha_bounds`."""
    lo, hi = alpha_bounds(nodes, sigma0, fc, fs)
    lo, hi = jnp.minimum(lo, hi), jnp.maximum(lo, hi)
    alpha = jnp.asarray(alpha)
    tol = rtol * jnp.abs(lo)
    return (alpha >= lo - tol) & (alpha <= hi + tol)


def validate_fuzzy(p: FuzzyParams, name: str = "fuzzy") -> None:
    """Raise a clear error for unsorted/duplicate nodes, positive rates, bad shapes."""
    try:
        nodes = np.asarray(p.nodes, dtype=float)
        alpha = np.asarray(p.alpha, dtype=float)
    except Exception:  # traced
        return
    if nodes.ndim != 1 or nodes.size == 0:
        raise ShapeError(
            message(
                f"{name}.nodes",
                "a 1-D array of node velocities",
                f"shape {nodes.shape}",
                "pass e.g. fuzzy.PAPER_NODES",
            )
        )
    if alpha.shape != nodes.shape:
        raise ShapeError(
            message(
                f"{name}.alpha",
                f"shape {nodes.shape} (one rate per node)",
                f"shape {alpha.shape}",
                "give one alpha_i per node",
            )
        )
    if not np.all(np.isfinite(nodes)) or np.any(np.diff(nodes) <= 0):
        raise ParameterError(
            message(
                f"{name}.nodes",
                "sorted, distinct, finite velocities",
                nodes.tolist(),
                "sort them and remove duplicates",
            )
        )
    if not np.all(np.isfinite(alpha)) or np.any(alpha > 0):
        raise ParameterError(
            message(
                f"{name}.alpha",
                "rates <= 0 (stable local models)",
                alpha.tolist(),
                "use eq. 8: alpha_i = -sigma0 |v_i| / F_i",
            )
        )
    s0 = np.asarray(p.sigma0, dtype=float)
    if not (np.all(np.isfinite(s0)) and np.all(s0 > 0)):
        raise ParameterError(
            message(
                f"{name}.sigma0",
                "a positive stiffness in N m/rad",
                s0.tolist(),
                "pass the presliding stiffness",
            )
        )


# the fuzzy model (eq. 9) as a friction model of fricjax.friction: z' = v + alpha(v) z,
# F = sigma0 z + d0 v
register_model(
    FuzzyParams,
    Model(
        rate=lambda p, v: -fuzzy_alpha(p, v),
        force=lambda p, z, z_new, z_avg, v, dt: p.sigma0 * z_avg + p.d0 * v,
        steady=fuzzy_steady_state,
        validate=validate_fuzzy,
    ),
)
