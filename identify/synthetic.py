"""Synthetic identification logs from a simulated joint (for tests, benchmarks and demos).

:func:`identification_experiment` runs the closed loop of :func:`fricjax.simulate.simulate` with
a PID controller on a reference made of constant-velocity holds (log-spaced speeds, both signs,
Stribeck data), smooth ramps between them (inertia data) and small sinusoidal reversals (Dahl
data), and returns what a real drive would log: the encoder position ``q_meas`` and the
commanded torque ``tau_cmd`` (the amplifier noise, delay and lag are not in the log).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from fricjax.plant import paper_joint, total_inertia
from fricjax.reference import Reference, constant_velocity, reversals
from fricjax.simulate import Controller, simulate


def identification_reference(
    speeds,
    *,
    hold=2.0,
    ramp=0.3,
    dt=1e-3,
    reversal_amplitude=None,
    reversal_frequency=1.0,
    reversal_cycles=3,
    pulses=None,
    pulse_ramp=0.1,
):
    """Reference: optional velocity pulses ``+-pulses`` rad/s with ``pulse_ramp`` s ramps (the
    inertia excitation of :mod:`fricjax.identify.experiment`), holds at ``+s, -s`` for each
    speed in ``speeds`` (rad/s), then optional small reversals of ``reversal_amplitude`` rad.
    Returns a :class:`fricjax.reference.Reference`."""

    vel = []
    for s in speeds:
        vel += [float(s), -float(s)]
    ref = constant_velocity(vel, hold=hold, ramp=ramp, dt=dt)
    if pulses:
        from .experiment import _velocity_profile

        vp = float(pulses)
        levels = [vp, 0.0, -vp, 0.0, -vp, 0.0, vp]
        pq, pqd, pqdd = _velocity_profile(levels, [0.3, 0.0] * 3 + [0.3], pulse_ramp, dt)
        q = np.concatenate([pq, pq[-1] + np.asarray(ref.q)[1:]])
        qd = np.concatenate([pqd, np.asarray(ref.qd)[1:]])
        qdd = np.concatenate([pqdd, np.asarray(ref.qdd)[1:]])
        ref = Reference(dt * np.arange(len(q)), q, qd, qdd)
    if reversal_amplitude:
        rv = reversals(reversal_amplitude, reversal_frequency, cycles=reversal_cycles, dt=dt)
        q = np.concatenate([ref.q, ref.q[-1] + rv.q[1:]])
        qd = np.concatenate([ref.qd, rv.qd[1:]])
        qdd = np.concatenate([ref.qdd, rv.qdd[1:]])
        t = dt * np.arange(len(q))
        ref = Reference(t, q, qd, qdd)
    return ref


class PIDGains(NamedTuple):
    """PID position-loop gains (integral action lets the loop hold low speeds through stiction)."""

    kp: float  # [N m/rad]
    kd: float  # [N m s/rad]
    ki: float  # [N m/(rad s)]


def pid():
    """A PID position controller in the :class:`fricjax.simulate.Controller` protocol:
    ``tau = -kp e - kd e_dot - ki int(e)``, ``e = q - q_ref``; state: the integral of ``e``."""

    def init(gains, obs0):
        return jnp.zeros(())

    def step(gains, integ, obs):
        e = obs.q - obs.q_ref
        integ = integ + e * obs.dt
        tau = -gains.kp * e - gains.kd * (obs.qd - obs.qd_ref) - gains.ki * integ
        return integ, tau, ()

    return Controller(init, step)


def identification_experiment(
    joint=None,
    *,
    speeds=None,
    hold=3.0,
    ramp=0.5,
    dt=1e-3,
    bandwidth=8.0,
    reversal_amplitude=2e-4,
    pulses=None,
    seed=0,
):
    """Simulate an identification experiment on ``joint`` (default :func:`paper_joint`).

    ``pulses`` [rad/s]: speed of velocity pulses that excite the inertia at the start (default
    None: holds and reversals only, which hardly excite ``J``; on the built-in joint pulses of
    0.5 rad/s gave J +4.1% but a Stribeck map 34% off at 0.002 rad/s, so they are not the
    default).

    Returns ``(log, truth)``: ``log`` a dict ``{"t", "q", "tau"}`` of ``(n,)`` arrays (encoder
    position [rad], commanded torque [N m]); ``truth`` a dict with the joint, its total inertia,
    the true friction parameters and the trajectory.
    """

    if joint is None:
        joint = paper_joint()
    if speeds is None:
        speeds = np.geomspace(0.002, 0.5, 9)
    J = float(total_inertia(joint))
    w = 2 * np.pi * bandwidth  # PID on the total inertia: poles near -w (triple)
    gains = PIDGains(3 * J * w * w, 3 * J * w, J * w**3)
    ref = identification_reference(
        speeds, hold=hold, ramp=ramp, dt=dt, reversal_amplitude=reversal_amplitude, pulses=pulses
    )
    traj = simulate(joint, pid(), gains, ref, dt=dt, key=jax.random.PRNGKey(seed))
    log = {"t": np.asarray(traj.t), "q": np.asarray(traj.q_meas), "tau": np.asarray(traj.tau_cmd)}
    truth = {
        "joint": joint,
        "inertia": J,
        "friction": joint.friction,
        "bias": joint.bias,
        "trajectory": traj,
    }
    return log, truth
