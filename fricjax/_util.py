"""Numerical helpers safe under ``grad`` at the singular points (docs/design.md point 9)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np


def concrete(x):
    """``np.asarray(x, float)`` for a concrete value, None for a traced one (nothing to check
    before tracing)."""
    try:
        return np.asarray(x, dtype=float)
    except Exception:
        return None


def safe_pow_abs(x, p):
    """``|x|**p`` with finite gradients at ``x = 0`` for any ``p > 0`` (double-``where``)."""
    ax = jnp.abs(x)
    nz = ax > 0
    safe = jnp.where(nz, ax, 1.0)
    return jnp.where(nz, safe**p, 0.0)


def phi1(x):
    """``(1 - exp(-x)) / x``, with its series near 0; for ``x >= 0``. Equals 1 at 0."""
    small = x < 1e-4
    xs = jnp.where(small, 1.0, x)
    return jnp.where(small, 1.0 - x / 2.0 + x * x / 6.0, -jnp.expm1(-xs) / xs)


def phi2(x):
    """``(x - 1 + exp(-x)) / x**2``, with its series near 0; for ``x >= 0``. Equals 1/2 at 0."""
    small = x < 1e-2
    xs = jnp.where(small, 1.0, x)
    series = 0.5 - x / 6.0 + x**2 / 24.0 - x**3 / 120.0 + x**4 / 720.0
    return jnp.where(small, series, (xs + jnp.expm1(-xs)) / (xs * xs))
