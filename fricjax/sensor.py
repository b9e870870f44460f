"""Encoder and velocity estimation (paper Section IV: differentiation and low-pass filtering).

The controller never sees the true state: position is quantized by an incremental encoder and
velocity is its backward difference, low-pass filtered (first order, exact discretization).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp


class Sensor(NamedTuple):
    """Encoder resolution and velocity filter of the measured axis."""

    counts_per_rev: float = 2.0**20  # encoder counts per revolution of the measured axis [-]
    velocity_cutoff: float = 200.0  # first-order low-pass cut-off of the velocity [Hz]


def quantize(q, counts_per_rev):
    """Encoder reading of ``q`` [rad]: rounded to ``2 pi / counts_per_rev``; ``inf`` disables.

    The gradient is passed straight through (identity), so that closed-loop sensitivities
    survive quantization while the forward value is exactly quantized.
    """
    res = 2.0 * jnp.pi / counts_per_rev
    on = res > 0
    safe = jnp.where(on, res, 1.0)
    qq = jnp.where(on, jnp.round(q / safe) * safe, q)
    return q + jax.lax.stop_gradient(qq - q)


def filter_coefficient(cutoff_hz, dt):
    """Pole ``beta = exp(-2 pi f_c dt)`` of the discretized first-order low-pass (0 if inf);
    ``cutoff_hz`` f_c [Hz], ``dt`` [s]; the shape of the broadcast inputs."""
    return jnp.exp(-2.0 * jnp.pi * cutoff_hz * dt)


def velocity_filter(qd_filt, q_meas, q_meas_prev, beta, dt):
    """One step of ``qd = LPF((q_k - q_{k-1}) / dt)`` [rad/s]; ``beta`` from
    :func:`filter_coefficient`."""
    raw = (q_meas - q_meas_prev) / dt
    return beta * qd_filt + (1.0 - beta) * raw
