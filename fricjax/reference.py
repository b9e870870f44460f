"""Reference trajectories, sampled at the control rate.

A :class:`Reference` holds ``t, q, qd, qdd``, each of shape ``(n,)``: the simulator reads sample
k at control period k. Builders return analytic derivatives, not finite differences.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import numpy as np

from fricjax.errors import ParameterError, message, require_positive


class Reference(NamedTuple):
    """Reference position [rad], velocity [rad/s], acceleration [rad/s^2] at times ``t`` [s]."""

    t: jax.Array  # (n,)
    q: jax.Array  # (n,)
    qd: jax.Array  # (n,)
    qdd: jax.Array  # (n,)


def _quintic(t, T, q0, q1, v1, a1):
    """Quintic from rest at ``(0, q0)`` to ``(T, q1, v1, a1)``: positions, velocities, accel."""
    A = np.array(
        [[T**3, T**4, T**5], [3 * T**2, 4 * T**3, 5 * T**4], [6 * T, 12 * T**2, 20 * T**3]]
    )
    c3, c4, c5 = np.linalg.solve(A, [q1 - q0, v1, a1])
    q = q0 + c3 * t**3 + c4 * t**4 + c5 * t**5
    qd = 3 * c3 * t**2 + 4 * c4 * t**3 + 5 * c5 * t**4
    qdd = 6 * c3 * t + 12 * c4 * t**2 + 20 * c5 * t**3
    return q, qd, qdd


def paper_reference(
    dt: float = 1e-3,
    *,
    f: float = 0.1,
    t0: float = 0.5,
    duration: float = 10.0,
    warmup: bool = True,
) -> Reference:
    """The paper's trajectory ``q = (1 - 0.1 (t - t0)) sin(2 pi f (t - t0))`` on ``[t0, t0+T]``.

    With ``warmup`` (default) the samples start at ``t = 0`` and a quintic brings the joint from
    rest onto the trajectory (position, velocity and acceleration matched at ``t0``), so a run
    scored over ``[t0, t0 + duration]`` measures friction, not a start-up transient. Without it
    the samples start at ``t0`` (the reference then starts moving at ``2 pi f`` rad/s).
    """
    require_positive("dt", dt, "pass the control period in seconds, e.g. 1e-3")
    require_positive("f", f, "pass the frequency in Hz, e.g. 0.1")
    require_positive("duration", duration, "pass the scored duration in seconds")
    t_start = 0.0 if warmup else t0
    n = int(round((t0 + duration - t_start) / dt)) + 1
    t = t_start + dt * np.arange(n)
    s = t - t0
    w = 2 * np.pi * f
    amp = 1 - 0.1 * s
    q = amp * np.sin(w * s)
    qd = -0.1 * np.sin(w * s) + amp * w * np.cos(w * s)
    qdd = -0.2 * w * np.cos(w * s) - amp * w**2 * np.sin(w * s)
    if warmup and t0 > 0:
        pre = t < t0
        v1, a1 = w, -0.2 * w
        qw, qdw, qddw = _quintic(t[pre], t0, -v1 * t0 / 2, 0.0, v1, a1)
        q[pre], qd[pre], qdd[pre] = qw, qdw, qddw
    return Reference(t, q, qd, qdd)


def _smooth_steps(t, times, levels, ramp):
    """Piecewise-constant ``levels`` switched at ``times`` with raised-cosine ramps of ``ramp`` s;
    returns the value and its first two derivatives."""
    x = np.zeros_like(t)
    dx = np.zeros_like(t)
    ddx = np.zeros_like(t)
    prev = 0.0
    for ts, lv in zip(times, levels):
        u = np.clip((t - ts) / ramp, 0.0, 1.0)
        x += (lv - prev) * (0.5 - 0.5 * np.cos(np.pi * u))
        inside = (t > ts) & (t < ts + ramp)
        k = np.pi / ramp
        dx += np.where(inside, (lv - prev) * 0.5 * k * np.sin(np.pi * u), 0.0)
        ddx += np.where(inside, (lv - prev) * 0.5 * k * k * np.cos(np.pi * u), 0.0)
        prev = lv
    return x, dx, ddx


def constant_velocity(
    velocities, *, hold: float = 2.0, ramp: float = 0.3, dt: float = 1e-3, rest: float = 0.5
) -> Reference:
    """Constant-velocity holds (Stribeck experiments): each velocity [rad/s] held ``hold`` s,
    reached by a smooth (raised-cosine) ``ramp`` from the previous one, after ``rest`` s at rest.
    """
    velocities = np.asarray(velocities, dtype=float)
    if velocities.ndim != 1 or velocities.size == 0:
        raise ParameterError(
            message(
                "velocities",
                "a non-empty 1-D list of velocities",
                velocities.tolist(),
                "pass e.g. [0.01, 0.1, -0.01]",
            )
        )
    for name, x in (("hold", hold), ("ramp", ramp), ("dt", dt)):
        require_positive(name, x)
    times = rest + np.arange(velocities.size) * (hold + ramp)
    t_end = times[-1] + ramp + hold + ramp + rest
    t = dt * np.arange(int(round(t_end / dt)) + 1)
    levels = np.append(velocities, 0.0)
    times = np.append(times, times[-1] + ramp + hold)
    qd, qdd, _ = _smooth_steps(t, times, levels, ramp)
    q = np.concatenate([[0.0], np.cumsum((qd[1:] + qd[:-1]) / 2 * dt)])
    return Reference(t, q, qd, qdd)


def reversals(
    amplitude: float, frequency: float, *, cycles: int = 5, dt: float = 1e-3, rest: float = 0.2
) -> Reference:
    """Small-amplitude sinusoidal reversals (Dahl / presliding experiments):
    ``q = A sin(2 pi f t) w(t)`` with a smooth one-period fade-in ``w`` and fade-out.
    ``amplitude`` A [rad], ``frequency`` f [Hz], ``dt`` [s], ``rest`` [s] before and after."""
    require_positive("amplitude", amplitude, "pass the amplitude in rad, e.g. 1e-4")
    require_positive("frequency", frequency, "pass the frequency in Hz, e.g. 1")
    period = 1.0 / frequency
    t = dt * np.arange(int(round((2 * rest + cycles * period) / dt)) + 1)
    s = t - rest
    w = 2 * np.pi * frequency
    total = cycles * period
    env, denv, ddenv = _smooth_steps(s, [0.0, total - period], [1.0, 0.0], period)
    inside = (s >= 0) & (s <= total)
    sn, cs = np.sin(w * s), np.cos(w * s)
    q = np.where(inside, amplitude * sn * env, 0.0)
    qd = np.where(inside, amplitude * (w * cs * env + sn * denv), 0.0)
    qdd = np.where(inside, amplitude * (-w * w * sn * env + 2 * w * cs * denv + sn * ddenv), 0.0)
    return Reference(t, q, qd, qdd)
