"""One closed-loop simulator for every joint and controller: a single ``lax.scan``.

Per control period k (rate ``1/dt``), in this order:

1. the encoder reads the true position (quantized), the velocity is its filtered backward
   difference (``fricjax.sensor``);
2. the controller computes ``tau_cmd[k]`` from :class:`Observation`;
3. the drive applies ``tau[k] = clip(tau_cmd[k - delay], +-limit) + noise[k] + disturbance[k]``;
4. the plant advances ``substeps`` sub-steps with ``tau[k]`` held (zero-order hold), through the
   current-loop lag if one is set.

Samples of :class:`Trajectory` are taken at the start of each period (``q[k]`` is the state at
``t[k]``); ``tau[k]`` and ``friction[k]`` are the applied torque and the mean friction over the
period that follows.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from fricjax.errors import FricjaxTypeError, ParameterError, ShapeError, message
from fricjax.friction import friction_init, static_exponents
from fricjax.plant import Joint, PlantState, plant_substep, validate_joint
from fricjax.reference import Reference
from fricjax.sensor import filter_coefficient, quantize, velocity_filter

#: A run is declared diverged when |q| or |qd| exceeds these (rad, rad/s), or turns non-finite.
DIVERGENCE_POSITION = 1e3
DIVERGENCE_VELOCITY = 1e4


class Observation(NamedTuple):
    """What a controller sees at one control period (scalars)."""

    t: jax.Array  # time [s]
    dt: jax.Array  # control period [s]
    q: jax.Array  # measured (quantized) position [rad]
    qd: jax.Array  # estimated (filtered) velocity [rad/s]
    q_ref: jax.Array  # reference position [rad]
    qd_ref: jax.Array  # reference velocity [rad/s]
    qdd_ref: jax.Array  # reference acceleration [rad/s^2]


class Controller(NamedTuple):
    """A controller: a pair of pure functions (like optax's ``GradientTransformation``).

    ``init(gains, obs0) -> state``; ``step(gains, state, obs) -> (state, tau_cmd, aux)`` with
    ``tau_cmd`` the commanded torque [N m] and ``aux`` a NamedTuple of scalars to log.
    """

    init: Callable[[Any, Observation], Any]
    step: Callable[[Any, Any, Observation], tuple[Any, jax.Array, Any]]


class Status(NamedTuple):
    """Outcome of one run: scalars (shape ``(batch,)`` per sample under ``vmap``)."""

    diverged: jax.Array  # bool: the state left the finite range
    diverged_at: jax.Array  # int: first control period that diverged, -1 if none
    saturated_fraction: jax.Array  # fraction of periods with |tau_cmd| above the torque limit


class Trajectory(NamedTuple):
    """Closed-loop trajectories at the control rate, each ``(n,)`` (``aux`` fields too)."""

    t: jax.Array  # time [s]
    q: jax.Array  # true motor / joint position [rad]
    qd: jax.Array  # true velocity [rad/s]
    q_link: jax.Array  # link position [rad] (= q for a rigid joint)
    q_meas: jax.Array  # encoder reading [rad]
    qd_meas: jax.Array  # filtered velocity estimate [rad/s]
    tau_cmd: jax.Array  # controller output [N m]
    tau: jax.Array  # torque applied over the period [N m]
    friction: jax.Array  # mean friction over the period [N m]
    q_ref: jax.Array  # reference [rad]
    qd_ref: jax.Array  # reference velocity [rad/s]
    aux: Any  # controller outputs (NamedTuple of (n,) arrays)
    status: Status


class _Carry(NamedTuple):
    plant: PlantState
    q_meas_prev: jax.Array
    qd_filt: jax.Array
    tau_prev: jax.Array
    tau_lag: jax.Array
    ctrl: Any
    diverged_at: jax.Array


def _check_inputs(joint, controller, reference, dt, substeps, disturbance):
    if not isinstance(controller, Controller):
        raise FricjaxTypeError(
            message(
                "controller",
                "a fricjax.simulate.Controller",
                type(controller).__name__,
                "use fricjax.control.pd() or another (init, step) pair",
            )
        )
    if not isinstance(reference, Reference):
        raise FricjaxTypeError(
            message(
                "reference",
                "a fricjax.reference.Reference",
                type(reference).__name__,
                "build one with fricjax.reference.paper_reference()",
            )
        )
    if not (isinstance(dt, (int, float)) and np.isfinite(dt) and dt > 0):
        raise ParameterError(
            message(
                "dt",
                "a positive control period in s",
                dt,
                "pass e.g. dt=1e-3 for a 1 kHz controller",
            )
        )
    if not (isinstance(substeps, (int, np.integer)) and substeps >= 1):
        raise ParameterError(
            message(
                "substeps",
                "an integer >= 1",
                substeps,
                "pass the number of plant sub-steps per control period",
            )
        )
    shapes = {f: np.shape(getattr(reference, f)) for f in Reference._fields}
    if len(set(shapes.values())) != 1 or len(shapes["t"]) != 1 or shapes["t"][0] < 1:
        raise ShapeError(
            message(
                "reference",
                "t, q, qd, qdd of one shape (n,)",
                shapes,
                "sample all four at the control rate",
            )
        )
    if shapes["t"][0] > 1:
        try:
            step = np.diff(np.asarray(reference.t))
            if not np.allclose(step, dt, rtol=1e-6, atol=1e-12):
                raise ParameterError(
                    message(
                        "reference.t",
                        f"samples spaced by dt = {dt} s",
                        f"spacing {float(np.median(step))} s",
                        "build the reference with the same dt as the simulation",
                    )
                )
        except jax.errors.TracerArrayConversionError:
            pass
    if disturbance is not None and np.shape(disturbance) != shapes["t"]:
        raise ShapeError(
            message(
                "disturbance",
                f"shape {shapes['t']}",
                np.shape(disturbance),
                "give one torque per control period",
            )
        )
    validate_joint(joint, dt_sub=dt / substeps)


def simulate(
    joint: Joint,
    controller: Controller,
    gains,
    reference: Reference,
    *,
    dt: float = 1e-3,
    substeps: int = 10,
    key: jax.Array | None = None,
    disturbance: jax.Array | None = None,
) -> Trajectory:
    """Simulate the closed loop over the reference's samples.

    Args:
      joint: the plant (:class:`fricjax.plant.Joint`).
      controller: an ``(init, step)`` pair; ``gains`` its parameters (any pytree).
      reference: :class:`fricjax.reference.Reference` at the control rate, ``(n,)`` each.
      dt: control period [s] (static); substeps: plant sub-steps per period (static).
      key: PRNG key of the amplifier torque noise (default ``PRNGKey(0)``).
      disturbance: optional torque ``delta`` of eq. 1, ``(n,)`` [N m], added at the motor.

    Returns a :class:`Trajectory`. Differentiable with respect to any float in ``joint`` and
    ``gains``; ``vmap`` over any of the array arguments. Bad concrete inputs raise before tracing.
    """
    _check_inputs(joint, controller, reference, dt, substeps, disturbance)
    if key is None:
        key = jax.random.PRNGKey(0)
    if disturbance is None:
        disturbance = jnp.zeros_like(jnp.asarray(reference.t, dtype=float))
    return _simulate(
        static_exponents(joint),  # an integer Stribeck exponent compiles to products
        controller,
        gains,
        reference,
        key,
        disturbance,
        float(dt),
        int(substeps),
    )


#: ``unroll`` of the period scan: fewer loop iterations (each costs a fixed overhead on the
#: CPU) against a larger program to compile. Measured in benchmarks/bench_simulate.py.
_UNROLL = 1


def _is_scalar_float(x) -> bool:
    return jnp.shape(x) == () and jnp.result_type(x) == jnp.float64


def _pack(aux):
    """Split ``aux``'s leaves into float64 scalars (stacked into the trajectory row) and rest."""
    leaves = jax.tree_util.tree_leaves(aux)
    return (
        [x for x in leaves if _is_scalar_float(x)],
        [x for x in leaves if not _is_scalar_float(x)],
    )


def _unpack(aux_def, stacked, rest):
    """Inverse of :func:`_pack` on the scan's stacked outputs."""
    shapes, treedef = jax.tree_util.tree_flatten(aux_def)
    it_f, it_r = iter(range(stacked.shape[1])), iter(rest)
    leaves = [
        stacked[:, next(it_f)] if s.shape == () and s.dtype == jnp.float64 else next(it_r)
        for s in shapes
    ]
    return jax.tree_util.tree_unflatten(treedef, leaves)


@functools.partial(jax.jit, static_argnames=("controller", "dt", "substeps"))
def _simulate(joint, controller, gains, reference, key, disturbance, dt, substeps):
    ref = jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=float), reference)
    n = ref.t.shape[0]
    h = dt / substeps
    noise = joint.torque_noise * jax.random.normal(key, (n,))
    beta = filter_coefficient(joint.sensor.velocity_cutoff, dt)
    lag_gain = jnp.where(
        joint.current_lag > 0,
        -jnp.expm1(-h / jnp.where(joint.current_lag > 0, joint.current_lag, 1.0)),
        1.0,
    )

    q0 = ref.q[0]
    plant0 = PlantState(q0, ref.qd[0], friction_init(joint.friction), q0, ref.qd[0])
    qm0 = quantize(q0, joint.sensor.counts_per_rev)
    obs0 = Observation(ref.t[0], jnp.asarray(dt), qm0, ref.qd[0], q0, ref.qd[0], ref.qdd[0])
    carry0 = _Carry(
        plant0,
        qm0,
        ref.qd[0],
        jnp.zeros(()),
        jnp.zeros(()),
        controller.init(gains, obs0),
        jnp.asarray(-1),
    )
    aux_def = jax.eval_shape(lambda: controller.step(gains, carry0.ctrl, obs0)[2])

    def period(c: _Carry, xs):
        k, row = xs
        t, qr, qdr, qddr, nz, dist = (row[i] for i in range(6))
        p = c.plant
        q_meas = quantize(p.q, joint.sensor.counts_per_rev)
        qd_meas = jnp.where(
            k == 0, c.qd_filt, velocity_filter(c.qd_filt, q_meas, c.q_meas_prev, beta, dt)
        )
        obs = Observation(t, jnp.asarray(dt), q_meas, qd_meas, qr, qdr, qddr)
        ctrl, tau_cmd, aux = controller.step(gains, c.ctrl, obs)
        tau_sent = jnp.where(joint.delay > 0.5, c.tau_prev, tau_cmd)
        tau_app = jnp.clip(tau_sent, -joint.torque_limit, joint.torque_limit) + nz + dist

        def substep(_, sub):
            state, tau_m, f_sum = sub
            tau_m = tau_m + lag_gain * (tau_app - tau_m)
            state, f = plant_substep(joint, state, tau_m, h)
            return state, tau_m, f_sum + f

        # A loop, not unrolled: a 10x smaller program compiles several times faster, and on
        # the CPU the run time is set by kernel launches either way (docs/performance.md).
        new, tau_m, f_sum = jax.lax.fori_loop(0, substeps, substep, (p, c.tau_lag, jnp.zeros(())))
        bad = ~(
            jnp.isfinite(new.q)
            & jnp.isfinite(new.qd)
            & jnp.isfinite(new.z)
            & (jnp.abs(new.q) < DIVERGENCE_POSITION)
            & (jnp.abs(new.qd) < DIVERGENCE_VELOCITY)
        )
        first = bad & (c.diverged_at < 0)
        frozen = (c.diverged_at >= 0) | bad
        # After divergence the state is frozen so no NaN/inf leaks into the batch or gradients.
        keep = lambda old, nw: jnp.where(frozen, old, nw)  # noqa: E731
        carry = _Carry(
            jax.tree_util.tree_map(keep, p, new),
            q_meas,
            qd_meas,
            keep(c.tau_prev, tau_cmd),
            keep(c.tau_lag, tau_m),
            jax.tree_util.tree_map(keep, c.ctrl, ctrl),
            jnp.where(first, k, c.diverged_at),
        )
        sat = jnp.where(jnp.abs(tau_cmd) > joint.torque_limit, 1.0, 0.0)
        logged, rest = _pack(aux)
        # One stacked row per period: one dynamic-update-slice per step instead of one per
        # field (on the CPU each is a separate kernel launch, which dominates a single run).
        row = jnp.stack(
            [p.q, p.qd, p.q_link, q_meas, qd_meas, tau_cmd, tau_app, f_sum / substeps, sat, *logged]
        )
        return carry, (row, rest)

    # The inputs of a period as one (n, 6) array: one slice per step instead of six.
    xs = (jnp.arange(n), jnp.stack([ref.t, ref.q, ref.qd, ref.qdd, noise, disturbance], axis=1))
    last, (rows, rest) = jax.lax.scan(period, carry0, xs, unroll=_UNROLL)
    q, qd, ql, qm, qdm, tc, ta, fr, sat = (rows[:, i] for i in range(9))
    aux = _unpack(aux_def, rows[:, 9:], rest)
    status = Status(last.diverged_at >= 0, last.diverged_at, jnp.mean(sat))
    return Trajectory(ref.t, q, qd, ql, qm, qdm, tc, ta, fr, ref.q, ref.qd, aux, status)


def rms_error(traj: Trajectory, t0: float = 0.5, t1: float | None = None):
    """RMS of ``q - q_ref`` [rad] over samples with ``t0 <= t <= t1`` (``t1`` default: end).

    Works on batched trajectories (leading axes are kept).
    """
    t = traj.t
    mask = t >= t0 - 1e-9
    if t1 is not None:
        mask = mask & (t <= t1 + 1e-9)
    e2 = jnp.where(mask, (traj.q - traj.q_ref) ** 2, 0.0)
    return jnp.sqrt(jnp.sum(e2, axis=-1) / jnp.sum(mask, axis=-1))
