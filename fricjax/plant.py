"""The robot joint (paper eq. 1): ``J qdd = tau - F(v) - bias - ripple(q) - load(q) + delta``.

``load(q)`` is a position-dependent load torque (gravity ``m g l sin(q + q0)``, cogging), a
Fourier series in the position (:class:`PositionLoad`; what ``fricjax identify`` finds); on a
compliant joint it acts on the link (at the link position), where gravity does.

Optionally a compliant transmission (two-mass joint): the motor inertia ``J`` carries the drive
torque, the friction and the encoder; a gear spring ``k`` and damper ``c`` couple it to the link
inertia ``J_l``, which gives the joint its first resonance
``f_r = sqrt(k (1/J + 1/J_l)) / (2 pi)``. All quantities are on the joint (output) side.

The limits of a real drive are part of the joint, each switchable: a torque limit (``inf`` off),
amplifier torque noise (RMS, 0 off), a one-sample computation delay (``delay`` 1 or 0), a
current-loop lag (time constant, 0 off) and the encoder (``sensor``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from fricjax._util import concrete
from fricjax.errors import FricjaxTypeError, ParameterError, message
from fricjax.friction import (
    LuGreParams,
    StribeckParams,
    friction_step,
    friction_step_ramp,
    validate_friction,
)
from fricjax.sensor import Sensor


class Transmission(NamedTuple):
    """Compliant gear between motor and link (joint side)."""

    link_inertia: float  # J_l [kg m^2]
    stiffness: float  # k [N m/rad]
    damping: float  # c [N m s/rad]


class PositionLoad(NamedTuple):
    """Load torque ``sum_k sin_k sin(k q) + cos_k cos(k q)`` [N m], ``k = 1..len(sin)``
    (one revolution the fundamental; gravity is ``k = 1``: ``m g l sin(q + q0)`` has
    ``sin_1 = m g l cos q0``, ``cos_1 = m g l sin q0``)."""

    sin: tuple  # (N,) [N m]
    cos: tuple  # (N,) [N m]


def load_torque(load: PositionLoad | None, q):
    """The load torque of ``load`` at position ``q`` [rad] (jax; 0 for None)."""
    if load is None:
        return 0.0 * q
    out = 0.0 * q
    for k, (a, b) in enumerate(zip(load.sin, load.cos), start=1):
        out = out + a * jnp.sin(k * q) + b * jnp.cos(k * q)
    return out


class Joint(NamedTuple):
    """A single robot joint with friction and the limits of its drive."""

    inertia: float  # J: rigid joint inertia, or motor-side inertia if compliant [kg m^2]
    friction: object  # a fricjax.friction / fricjax.fuzzy parameter NamedTuple
    bias: float = 0.0  # constant load torque (gravity, offset) [N m]
    ripple_amplitude: float = 0.0  # position-dependent torque ripple amplitude [N m]
    ripple_period: float = 2 * math.pi / 50  # ripple period in position [rad]
    torque_limit: float = math.inf  # |tau| <= torque_limit [N m]
    torque_noise: float = 0.0  # amplifier torque noise, RMS per control sample [N m]
    delay: float = 0.0  # 1: the torque computed at sample k is applied at k+1; 0: none
    current_lag: float = 0.0  # current-loop time constant [s]; 0: none
    transmission: Transmission | None = None  # None: rigid joint
    sensor: Sensor = Sensor()
    load: PositionLoad | None = None  # position-dependent load torque; None: none


class PlantState(NamedTuple):
    """Continuous state of the joint (the link entries equal the motor's for a rigid joint)."""

    q: float  # motor / joint position [rad]
    qd: float  # motor / joint velocity [rad/s]
    z: float  # friction internal state [rad]
    q_link: float  # link position [rad]
    qd_link: float  # link velocity [rad/s]


def total_inertia(joint: Joint):
    """Motor plus link inertia [kg m^2]."""
    if joint.transmission is None:
        return joint.inertia
    return joint.inertia + joint.transmission.link_inertia


def resonance_hz(joint: Joint) -> float:
    """First resonance of the compliant joint [Hz] (``nan`` for a rigid joint)."""
    tr = joint.transmission
    if tr is None:
        return math.nan
    return math.sqrt(tr.stiffness * (1 / joint.inertia + 1 / tr.link_inertia)) / (2 * math.pi)


def _derivatives(joint: Joint, s: PlantState, friction_force, tau):
    """Accelerations of motor and link [rad/s^2] given the friction force over the step."""
    ripple = joint.ripple_amplitude * jnp.sin(2 * jnp.pi * s.q / joint.ripple_period)
    drive = tau - friction_force - joint.bias - ripple
    tr = joint.transmission
    if tr is None:
        acc = (drive - load_torque(joint.load, s.q)) / joint.inertia
        return acc, acc
    spring = tr.stiffness * (s.q - s.q_link) + tr.damping * (s.qd - s.qd_link)
    link = spring - load_torque(joint.load, s.q_link)
    return (drive - spring) / joint.inertia, link / tr.link_inertia


def plant_substep(joint: Joint, s: PlantState, tau, dt):
    """One explicit-midpoint step of ``dt`` s under the held torque ``tau`` [N m].

    The friction state is advanced by its exact exponential along the velocity ramp through the
    midpoint, split at a reversal (:func:`fricjax.friction.friction_step_ramp`), and the force
    used is its exact mean over the step. Returns ``(state, friction_avg)``.
    """
    h = 0.5 * dt
    _, f_half = friction_step(joint.friction, s.z, s.qd, h)
    am, al = _derivatives(joint, s, f_half, tau)
    mid = PlantState(
        s.q + h * s.qd, s.qd + h * am, s.z, s.q_link + h * s.qd_link, s.qd_link + h * al
    )
    # velocity taken linear through the midpoint: v0 -> 2 v_mid - v0
    z_new, f = friction_step_ramp(joint.friction, s.z, s.qd, 2.0 * mid.qd - s.qd, dt)
    am, al = _derivatives(joint, mid, f, tau)
    if joint.transmission is None:
        q_new, qd_new = s.q + dt * mid.qd, s.qd + dt * am
        return PlantState(q_new, qd_new, z_new, q_new, qd_new), f
    return PlantState(
        s.q + dt * mid.qd, s.qd + dt * am, z_new, s.q_link + dt * mid.qd_link, s.qd_link + dt * al
    ), f


def rigid(joint: Joint) -> Joint:
    """The same joint with a rigid transmission of the same total inertia."""
    return joint._replace(inertia=total_inertia(joint), transmission=None)


def without_limits(joint: Joint) -> Joint:
    """The same joint with every drive limit off (ideal actuator and sensor)."""
    return joint._replace(
        torque_limit=math.inf,
        torque_noise=0.0,
        delay=0.0,
        current_lag=0.0,
        sensor=Sensor(math.inf, math.inf),
    )


def without_coulomb(joint: Joint) -> Joint:
    """The same joint with the Coulomb and Stribeck levels set to zero (viscous kept)."""
    fr = joint.friction
    st = fr.stribeck if isinstance(fr, LuGreParams) else fr
    if not isinstance(st, StribeckParams):
        raise FricjaxTypeError(
            message(
                "joint.friction",
                "LuGreParams or StribeckParams",
                type(fr).__name__,
                "use a Stribeck-based model",
            )
        )
    # A tiny level keeps LuGre's rate finite; the force it leaves is < 1e-9 N m.
    zero = st._replace(fc_pos=1e-9, fc_neg=1e-9, fs_pos=1e-9, fs_neg=1e-9)
    return joint._replace(friction=fr._replace(stribeck=zero) if fr is not st else zero)


def paper_joint(**overrides) -> Joint:
    """The built-in joint: a friction-dominated industrial axis (documented in docs/joint.md).

    Two-mass joint (motor 0.004 + link 0.006 kg m^2, first resonance 20 Hz, damping ratio 0.03),
    LuGre friction (Coulomb 0.042, static 0.067 N m, Stribeck velocity 0.02 rad/s, viscous
    0.02 N m s/rad, sigma0 1e4 N m/rad, critically damped bristles), torque limit 1.0 N m, torque
    noise 0.002 N m RMS, one-sample delay, 0.25 ms current lag, encoder 2^20 counts/rev with a
    200 Hz velocity filter. ``overrides`` replace any field of :class:`Joint`.
    """
    jm, jl, fr, zeta = 0.004, 0.006, 20.0, 0.03
    mu = jm * jl / (jm + jl)
    k = (2 * math.pi * fr) ** 2 * mu
    c = 2 * zeta * math.sqrt(k * mu)
    sigma0 = 1e4
    joint = Joint(
        inertia=jm,
        friction=LuGreParams(
            StribeckParams.symmetric(0.042, 0.067, 0.02, 2.0, 0.02),
            sigma0,
            2 * math.sqrt(sigma0 * jm),
        ),
        bias=0.0,
        ripple_amplitude=0.002,
        ripple_period=2 * math.pi / 36,
        torque_limit=1.0,
        torque_noise=0.002,
        delay=1.0,
        current_lag=2.5e-4,
        transmission=Transmission(jl, k, c),
        sensor=Sensor(2.0**20, 200.0),
    )
    return joint._replace(**overrides)


def validate_joint(joint: Joint, *, dt_sub: float | None = None) -> None:
    """Raise a clear :class:`ParameterError` for non-physical concrete joint parameters.

    With ``dt_sub`` (the plant sub-step), also check that the explicit mechanical step resolves
    the fastest mode (bristle and gear springs); the friction state itself is exact at any step.
    """
    if not isinstance(joint, Joint):
        raise FricjaxTypeError(
            message(
                "joint",
                "a fricjax.plant.Joint",
                type(joint).__name__,
                "build one with Joint(...) or paper_joint()",
            )
        )

    def check(name, x, ok, expected, fix):
        a = concrete(x)
        if a is not None and not np.all(ok(a)):
            raise ParameterError(
                message(
                    name, expected, a.tolist() if a.size < 9 else f"array of shape {a.shape}", fix
                )
            )

    pos = lambda a: np.isfinite(a) & (a > 0)  # noqa: E731
    nonneg = lambda a: ~np.isnan(a) & (a >= 0)  # noqa: E731
    check(
        "inertia",
        joint.inertia,
        pos,
        "a positive inertia in kg m^2",
        "pass the joint's (motor-side) inertia, e.g. 0.01",
    )
    check(
        "torque_limit",
        joint.torque_limit,
        lambda a: a > 0,
        "a positive limit in N m",
        "pass math.inf to disable the limit",
    )
    check("torque_noise", joint.torque_noise, nonneg, "an RMS >= 0 in N m", "pass 0 to disable")
    check(
        "delay",
        joint.delay,
        lambda a: (a == 0) | (a == 1),
        "0 or 1 (samples)",
        "pass 1 for a one-sample computation delay, 0 for none",
    )
    check(
        "current_lag", joint.current_lag, nonneg, "a time constant >= 0 in s", "pass 0 to disable"
    )
    check(
        "ripple_period",
        joint.ripple_period,
        pos,
        "a positive period in rad",
        "pass 2*pi/N for N ripple cycles per revolution",
    )
    check(
        "sensor.counts_per_rev",
        joint.sensor.counts_per_rev,
        lambda a: a > 0,
        "a positive count",
        "pass math.inf for a perfect encoder",
    )
    check(
        "sensor.velocity_cutoff",
        joint.sensor.velocity_cutoff,
        lambda a: a > 0,
        "a positive cut-off in Hz",
        "pass math.inf for no filter",
    )
    tr = joint.transmission
    if tr is not None:
        check(
            "transmission.link_inertia",
            tr.link_inertia,
            pos,
            "a positive inertia in kg m^2",
            "pass the link inertia, or transmission=None for a rigid joint",
        )
        check(
            "transmission.stiffness",
            tr.stiffness,
            pos,
            "a positive stiffness in N m/rad",
            "pass the gear stiffness, or transmission=None for a rigid joint",
        )
        check(
            "transmission.damping",
            tr.damping,
            nonneg,
            "a damping >= 0 in N m s/rad",
            "pass 0 or more",
        )
    validate_friction(joint.friction, "joint.friction")
    if dt_sub is not None:
        _check_substep(joint, dt_sub)


def _check_substep(joint: Joint, dt_sub: float) -> None:
    """The midpoint step is stable for ``omega dt < 2``; ask for < 1 to stay accurate."""
    fr = joint.friction
    inertia = concrete(joint.inertia)
    if inertia is None:
        return
    fastest = 0.0
    if isinstance(fr, LuGreParams):
        s0, s1 = concrete(fr.sigma0), concrete(fr.sigma1)
        if s0 is not None and s1 is not None:
            fastest = max(
                fastest, float(np.max(np.sqrt(s0 / inertia))), float(np.max(s1 / inertia))
            )
    tr = joint.transmission
    if tr is not None:
        k, jl = concrete(tr.stiffness), concrete(tr.link_inertia)
        if k is not None and jl is not None:
            fastest = max(fastest, float(np.max(np.sqrt(k * (1 / inertia + 1 / jl)))))
    if fastest * dt_sub > 1.0:
        need = int(math.ceil(fastest * dt_sub))
        raise ParameterError(
            message(
                "substeps",
                f"a plant sub-step below {1 / fastest:.3g} s (fastest mode {fastest:.4g} rad/s)",
                f"{dt_sub:.3g} s",
                f"raise substeps by a factor of at least {need}",
            )
        )
