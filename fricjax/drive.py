"""The drive and sensor stage between a controller and the mechanics, as pure functions.

:func:`fricjax.simulate.simulate` runs exactly these functions; another simulator, a recorded
plant or a hardware-in-the-loop test can run them too and see the same drive as fricjax's joint.
Per control period ``k`` (period ``dt``), in this order:

1. **sense** (:func:`sense`): the encoder quantizes the true motor position,
   ``q_meas[k] = round(q[k] / res) res`` with ``res = 2 pi / counts_per_rev``; the velocity is
   the backward difference low-passed, ``qd_meas[k] = beta qd_meas[k-1] + (1 - beta)
   (q_meas[k] - q_meas[k-1]) / dt``, ``beta = exp(-2 pi f_c dt)``. At ``k = 0`` the filter is
   not run: ``qd_meas[0]`` is the filter's initial value (the reference velocity
   ``qd_ref[0]``), and ``q_meas[-1] = q_meas[0]``.
2. **control**: the controller gets ``Observation(t, dt, q_meas, qd_meas, q_ref, qd_ref,
   qdd_ref)`` and returns the command ``tau_cmd[k]``. It was initialized (``init``) on
   :func:`first_observation`: the reference's position (quantized) and velocity at ``t[0]``,
   which is what period 0 sees when the plant starts on the reference.
3. **delay** (:func:`delay_command`): with ``delay = 1`` the drive sends the previous *command*
   ``tau_cmd[k-1]`` (0 at ``k = 0``), taken before the limit; with 0 it sends ``tau_cmd[k]``.
4. **limit** (:func:`limit_effort`): ``clip(sent, -effort_limit, effort_limit)``.
5. **noise** (:func:`applied_effort`): the amplifier noise ``noise[k]`` (:func:`effort_noise`,
   ``effort_noise`` RMS per period) and the disturbance are added *after* the clip:
   ``tau[k] = clip(sent) + noise[k] + disturbance[k]``, held over the period (zero-order hold).
6. **current lag** (:func:`current_lag_step`): over each plant sub-step of ``h = dt/substeps``
   the motor effort follows ``tau[k]`` through a first-order lag of time constant
   ``current_lag`` (exact discretization ``tau_m += (1 - exp(-h / T)) (tau - tau_m)``, applied
   before the sub-step; ``current_lag = 0``: ``tau_m = tau``), starting from the last sub-step's
   value (0 at ``k = 0``).

The saturated fraction counts periods with ``|tau_cmd[k]| > effort_limit`` (the command, not
the delayed one). Scores (:func:`fricjax.simulate.rms_error`) use the true motor position.

Units follow the joint: rad, rad/s, N m for a revolute joint (m, m/s, N for a prismatic one);
"effort" is the torque or the force. Every function is a pure ``jax.numpy`` function of scalars
(``jit``/``vmap``/``grad``-safe); :class:`fricjax.runner.SimulatedDrive` wraps them for a loop
outside JAX.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from fricjax._util import concrete
from fricjax.errors import FricjaxTypeError, ParameterError, message
from fricjax.sensor import Sensor, filter_coefficient, quantize, velocity_filter


class Observation(NamedTuple):
    """What a controller sees at one control period (scalars)."""

    t: jax.Array  # time [s]
    dt: jax.Array  # control period [s]
    q: jax.Array  # measured (quantized) position [rad]
    qd: jax.Array  # estimated (filtered) velocity [rad/s]
    q_ref: jax.Array  # reference position [rad]
    qd_ref: jax.Array  # reference velocity [rad/s]
    qdd_ref: jax.Array  # reference acceleration [rad/s^2]


class Drive(NamedTuple):
    """What sits between a controller and the mechanics: amplifier, computation and encoder.

    The fields mean what the :class:`fricjax.plant.Joint` fields of the same role mean
    (:func:`drive_of` copies them); the defaults are the ``Joint`` defaults. This is the one
    place a drive is described; fields a future drive description adds (control rate, joint
    kind, ...) belong here.
    """

    effort_limit: float = math.inf  # |tau| <= effort_limit [N m or N]; inf: none
    effort_noise: float = 0.0  # amplifier noise, RMS per control period [N m or N]; 0: none
    delay: float = 0.0  # 1: the command of period k is applied at k+1; 0: none [samples]
    current_lag: float = 0.0  # current-loop time constant [s]; 0: none
    sensor: Sensor = Sensor()  # encoder resolution and velocity filter


class DriveState(NamedTuple):
    """Memory of the stage between periods (scalars)."""

    q_meas_prev: jax.Array  # last encoder reading [rad]
    qd_filt: jax.Array  # last filtered velocity [rad/s]
    tau_prev: jax.Array  # last command tau_cmd, before the limit [N m]
    tau_lag: jax.Array  # motor effort at the end of the last sub-step [N m]
    first: jax.Array  # bool: the next period is period 0 (the filter is not run)


def drive_of(joint) -> Drive:
    """The :class:`Drive` of a :class:`fricjax.plant.Joint` (its limit, noise, delay, current
    lag and sensor)."""
    return Drive(
        joint.torque_limit, joint.torque_noise, joint.delay, joint.current_lag, joint.sensor
    )


def drive_init(drive: Drive, q0, qd0) -> DriveState:
    """State before period 0 for a plant starting at position ``q0`` [rad] with the filter's
    initial velocity ``qd0`` [rad/s] (the simulator passes the reference's ``q[0]``, ``qd[0]``)."""
    z = jnp.zeros(())
    qd0 = jnp.asarray(qd0, dtype=float)
    return DriveState(quantize(q0, drive.sensor.counts_per_rev), qd0, z, z, jnp.asarray(True))


def first_observation(t0, dt, q_ref0, qd_ref0, qdd_ref0, drive: Drive):
    """The observation a controller is initialized on (``controller.init(gains, obs0)``): the
    reference at ``t0`` with the quantized reference position as the measurement and the
    reference velocity as the velocity estimate. Returns an :class:`Observation`."""
    qm = quantize(q_ref0, drive.sensor.counts_per_rev)
    return Observation(t0, jnp.asarray(dt), qm, qd_ref0, q_ref0, qd_ref0, qdd_ref0)


def sense(drive: Drive, state: DriveState, q, dt, beta=None):
    """Encoder reading and velocity estimate of period k from the true motor position ``q``
    [rad]: ``(q_meas, qd_meas)`` (step 1 of the module docstring; at period 0 the filter is not
    run and ``qd_meas`` is ``state.qd_filt``). ``beta``: the filter pole
    :func:`fricjax.sensor.filter_coefficient` ``(velocity_cutoff, dt)``, computed here if None
    (a loop passes it once)."""
    q_meas = quantize(q, drive.sensor.counts_per_rev)
    if beta is None:
        beta = filter_coefficient(drive.sensor.velocity_cutoff, dt)
    qd_meas = jnp.where(
        state.first,
        state.qd_filt,
        velocity_filter(state.qd_filt, q_meas, state.q_meas_prev, beta, dt),
    )
    return q_meas, qd_meas


def delay_command(drive: Drive, state: DriveState, tau_cmd):
    """The command the drive sends in this period: the previous one if ``delay`` is 1."""
    return jnp.where(drive.delay > 0.5, state.tau_prev, tau_cmd)


def limit_effort(drive: Drive, tau):
    """``clip(tau, -effort_limit, effort_limit)``."""
    return jnp.clip(tau, -drive.effort_limit, drive.effort_limit)


def applied_effort(drive: Drive, state: DriveState, tau_cmd, noise=0.0, disturbance=0.0):
    """The effort held over period k: ``clip(delayed command) + noise + disturbance`` (steps 3
    to 5): the delay acts on the command before the limit, the noise comes after the limit."""
    return limit_effort(drive, delay_command(drive, state, tau_cmd)) + noise + disturbance


def effort_noise(drive: Drive, key, n: int):
    """The amplifier noise of ``n`` periods, ``effort_noise * normal(key, (n,))`` [N m] (the
    sequence :func:`fricjax.simulate.simulate` draws from its ``key``)."""
    return drive.effort_noise * jax.random.normal(key, (n,))


def lag_gain(drive: Drive, h):
    """``1 - exp(-h / current_lag)`` for a sub-step of ``h`` s (1 if there is no lag)."""
    on = drive.current_lag > 0
    return jnp.where(on, -jnp.expm1(-h / jnp.where(on, drive.current_lag, 1.0)), 1.0)


def current_lag_step(tau_m, tau, gain):
    """Motor effort over the next sub-step [N m]: ``tau_m + gain (tau - tau_m)`` (``gain`` [-]
    from :func:`lag_gain`; efforts in N m, or N for a prismatic axis; scalars)."""
    return tau_m + gain * (tau - tau_m)


def drive_update(state: DriveState, q_meas, qd_meas, tau_cmd, tau_lag) -> DriveState:
    """State after a period: this period's readings ``q_meas`` [rad], ``qd_meas`` [rad/s], its
    command ``tau_cmd`` [N m] and the motor effort ``tau_lag`` [N m] at the end of its last
    sub-step (scalars)."""
    return DriveState(q_meas, qd_meas, tau_cmd, tau_lag, jnp.zeros((), dtype=bool))


def saturated(drive: Drive, tau_cmd):
    """1.0 if the command exceeds the limit (counted in ``Status.saturated_fraction``), else 0."""
    return jnp.where(jnp.abs(tau_cmd) > drive.effort_limit, 1.0, 0.0)


__all__ = [
    "Drive",
    "DriveState",
    "drive_of",
    "drive_init",
    "first_observation",
    "sense",
    "delay_command",
    "limit_effort",
    "applied_effort",
    "effort_noise",
    "lag_gain",
    "current_lag_step",
    "drive_update",
    "saturated",
    "validate_drive",
]


def validate_drive(drive: Drive) -> None:
    """Raise a one-line :class:`fricjax.errors.ParameterError` for a concrete drive no real
    drive has (checked before tracing)."""

    if not isinstance(drive, Drive):
        raise FricjaxTypeError(
            message(
                "drive", "a fricjax.drive.Drive", type(drive).__name__, "build one with Drive(...)"
            )
        )
    checks = (
        (
            "effort_limit",
            drive.effort_limit,
            lambda a: a > 0,
            "a positive limit",
            "pass math.inf for none",
        ),
        ("effort_noise", drive.effort_noise, lambda a: a >= 0, "an RMS >= 0", "pass 0 for none"),
        ("delay", drive.delay, lambda a: (a == 0) | (a == 1), "0 or 1 (samples)", "pass 1 or 0"),
        (
            "current_lag",
            drive.current_lag,
            lambda a: a >= 0,
            "a time constant >= 0 in s",
            "pass 0 for none",
        ),
        (
            "sensor.counts_per_rev",
            drive.sensor.counts_per_rev,
            lambda a: a > 0,
            "a positive count",
            "pass math.inf for a perfect encoder",
        ),
        (
            "sensor.velocity_cutoff",
            drive.sensor.velocity_cutoff,
            lambda a: a > 0,
            "a positive cut-off in Hz",
            "pass math.inf for no filter",
        ),
    )
    for name, x, ok, expected, fix in checks:
        a = concrete(x)
        if a is not None and not np.all(ok(a)):
            raise ParameterError(message(f"drive.{name}", expected, a.tolist(), fix))
