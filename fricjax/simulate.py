"""One closed-loop simulator for every joint and controller: a single ``lax.scan``.

Per control period k (rate ``1/dt``), in this order (the public functions of
:mod:`fricjax.drive`, whose docstring states every detail: the filter at step 0, the first
observation, the delay on the command before the limit, the noise after it):

1. the encoder reads the true position (quantized), the velocity is its filtered backward
   difference (:func:`fricjax.drive.sense`);
2. the controller computes ``tau_cmd[k]`` from :class:`Observation`;
3. the drive applies ``tau[k] = clip(tau_cmd[k - delay], +-limit) + noise[k] + disturbance[k]``;
4. the plant advances ``substeps`` sub-steps with ``tau[k]`` held (zero-order hold), through the
   current-loop lag if one is set.

The plant is fricjax's :class:`fricjax.plant.Joint` or any :class:`Plant` (a pure step of state,
applied effort and time step): another simulator's model or a recorded plant.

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

from fricjax.drive import (
    Drive,
    DriveState,
    Observation,
    applied_effort,
    current_lag_step,
    drive_init,
    drive_of,
    drive_update,
    effort_noise,
    first_observation,
    lag_gain,
    saturated,
    sense,
    validate_drive,
)
from fricjax.errors import FricjaxTypeError, ParameterError, ShapeError, message
from fricjax.friction import friction_init, static_exponents
from fricjax.plant import Joint, PlantState, plant_substep, validate_joint
from fricjax.reference import Reference
from fricjax.sensor import filter_coefficient

#: A run is declared diverged when |q| or |qd| exceeds these (rad, rad/s), or turns non-finite.
DIVERGENCE_POSITION = 1e3
DIVERGENCE_VELOCITY = 1e4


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
    plant: Any  # the plant's state (PlantState for the built-in joint)
    drive: DriveState
    ctrl: Any
    diverged_at: jax.Array


def _check_inputs(joint, controller, reference, dt, substeps, disturbance, plant=None, drive=None):
    if not isinstance(controller, Controller):
        raise FricjaxTypeError(
            message(
                "controller",
                "a fricjax.simulate.Controller",
                type(controller).__name__,
                "use fricjax.controllers.pd() or another (init, step) pair",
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
    if plant is not None and not isinstance(plant, Plant):
        raise FricjaxTypeError(
            message(
                "plant",
                "a fricjax.simulate.Plant (init, step) pair",
                type(plant).__name__,
                "wrap your simulator's step as Plant(init, step), or pass plant=None",
            )
        )
    if drive is not None:
        validate_drive(drive)
    if plant is None or isinstance(joint, Joint):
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
    plant: Plant | None = None,
    drive: Drive | None = None,
) -> Trajectory:
    """Simulate the closed loop over the reference's samples.

    Each period runs the stage of :mod:`fricjax.drive` in its documented order: sense (encoder,
    velocity filter), control, delay, limit, noise after the limit, then ``substeps`` plant
    steps of ``dt / substeps`` through the current lag.

    Args:
      joint: the plant (:class:`fricjax.plant.Joint`), or, with ``plant``, that plant's
        parameters (any pytree).
      controller: an ``(init, step)`` pair; ``gains`` its parameters (any pytree).
      reference: :class:`fricjax.reference.Reference` at the control rate, ``(n,)`` each.
      dt: control period [s] (static); substeps: plant sub-steps per period (static).
      key: PRNG key of the amplifier torque noise (default ``PRNGKey(0)``).
      disturbance: optional torque ``delta`` of eq. 1, ``(n,)`` [N m], added at the motor.
      plant: another plant (:class:`Plant`: pure ``init``/``step`` of state, applied effort and
        time step) in place of the built-in joint's mechanics; static, so keep one ``Plant``
        object per plant (a new one compiles again).
      drive: the drive and sensor stage (:class:`fricjax.drive.Drive`); default
        :func:`fricjax.drive.drive_of` ``(joint)`` for a ``Joint``, else ``Drive()``.

    Returns a :class:`Trajectory`. Differentiable with respect to any float in ``joint`` and
    ``gains``; ``vmap`` over any of the array arguments. Bad concrete inputs raise before tracing.
    """
    _check_inputs(joint, controller, reference, dt, substeps, disturbance, plant, drive)
    if key is None:
        key = jax.random.PRNGKey(0)
    if disturbance is None:
        disturbance = jnp.zeros_like(jnp.asarray(reference.t, dtype=float))
    if drive is None and plant is not None and not isinstance(joint, Joint):
        drive = Drive()
    if plant is None and drive is None:  # the call every existing caller makes
        return _simulate(
            static_exponents(joint),
            controller,
            gains,
            reference,
            key,
            disturbance,
            float(dt),
            int(substeps),
        )
    return _simulate(
        static_exponents(joint),  # an integer Stribeck exponent compiles to products
        controller,
        gains,
        reference,
        key,
        disturbance,
        float(dt),
        int(substeps),
        plant,
        drive,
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


class Plant(NamedTuple):
    """Mechanics as a pair of pure functions (like :class:`Controller`), so that another
    simulator, a recorded plant or a surrogate can stand in for fricjax's joint.

    ``init(params, q0, qd0) -> state`` (the plant at rest on the reference's start ``q0`` [rad],
    ``qd0`` [rad/s]); ``step(params, state, tau, h) -> (state, friction)``: advance ``h`` s under
    the applied effort ``tau`` [N m] held, and the mean friction over the step (logged only;
    return 0.0 if unknown). ``state`` is any pytree with fields ``q`` and ``qd`` (the true motor
    position and velocity: the encoder reads ``q``, the divergence check and the score use
    both) and optionally ``q_link``. ``params`` is any pytree (traced: ``grad``/``vmap`` act on
    it). :func:`joint_plant` is fricjax's own joint.
    """

    init: Callable[[Any, jax.Array, jax.Array], Any]
    step: Callable[[Any, Any, jax.Array, float], tuple[Any, jax.Array]]


@functools.cache
def joint_plant() -> Plant:
    """The built-in mechanics: params a :class:`fricjax.plant.Joint`, state a
    :class:`fricjax.plant.PlantState`, one explicit-midpoint sub-step
    (:func:`fricjax.plant.plant_substep`)."""

    def init(joint, q0, qd0):
        return PlantState(q0, qd0, friction_init(joint.friction), q0, qd0)

    def step(joint, state, tau, h):
        return plant_substep(joint, state, tau, h)

    return Plant(init, step)


def _finite(state):
    """All of the plant state that must stay finite (the built-in joint: ``q``, ``qd``, ``z``)."""
    if isinstance(state, PlantState):
        leaves = (state.q, state.qd, state.z)
    else:
        leaves = [
            x for x in jax.tree_util.tree_leaves(state) if jnp.issubdtype(x.dtype, jnp.inexact)
        ]
    ok = jnp.asarray(True)
    for x in leaves:
        ok = ok & jnp.all(jnp.isfinite(x))
    return ok


class _Loop(NamedTuple):
    """The closed loop of one run, in pieces: ``lax.scan(period, carry0, xs)`` is the run and
    ``finish(last, rows, rest)`` its :class:`Trajectory` (:func:`_closed_loop`)."""

    carry0: Any
    xs: Any  # (k (n,), rows (n, 6)): period index; t, q, qd, qdd of the reference, noise, dist.
    period: Callable
    finish: Callable


@functools.partial(jax.jit, static_argnames=("controller", "dt", "substeps", "plant"))
def _simulate(
    joint, controller, gains, reference, key, disturbance, dt, substeps, plant=None, drive=None
):
    """The scan of :func:`simulate` (``joint`` the plant's params; ``plant`` None: the built-in
    joint; ``drive`` None: the joint's own, :func:`fricjax.drive.drive_of`)."""
    loop = _closed_loop(
        joint, controller, gains, reference, key, disturbance, dt, substeps, plant, drive
    )
    last, (rows, rest) = jax.lax.scan(loop.period, loop.carry0, loop.xs, unroll=_UNROLL)
    return loop.finish(last, rows, rest)


def _closed_loop(joint, controller, gains, reference, key, disturbance, dt, substeps, plant, drive):
    """The :class:`_Loop` of :func:`_simulate`: the one place of the closed loop's semantics
    (the batched layout of :func:`simulate_trailing` scans the same ``period``)."""
    plant = joint_plant() if plant is None else plant
    drive = drive_of(joint) if drive is None else drive
    ref = jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=float), reference)
    n = ref.t.shape[0]
    h = dt / substeps
    noise = effort_noise(drive, key, n)
    lag = lag_gain(drive, h)
    beta = filter_coefficient(drive.sensor.velocity_cutoff, dt)

    plant0 = plant.init(joint, ref.q[0], ref.qd[0])
    obs0 = first_observation(ref.t[0], dt, ref.q[0], ref.qd[0], ref.qdd[0], drive)
    carry0 = _Carry(
        plant0,
        drive_init(drive, ref.q[0], ref.qd[0]),
        controller.init(gains, obs0),
        jnp.asarray(-1),
    )
    aux_def = jax.eval_shape(lambda: controller.step(gains, carry0.ctrl, obs0)[2])

    def period(c: _Carry, xs):
        k, row = xs
        t, qr, qdr, qddr, nz, dist = (row[i] for i in range(6))
        # ``first`` from the period index: the same value as the carried flag, and the same
        # compiled arithmetic (bit for bit) as the simulator had before the stage was public.
        p, ds = c.plant, c.drive._replace(first=k == 0)
        # 1. sense, 2. control, 3.-5. delay, limit, noise (fricjax.drive's docstring)
        q_meas, qd_meas = sense(drive, ds, p.q, dt, beta)
        obs = Observation(t, jnp.asarray(dt), q_meas, qd_meas, qr, qdr, qddr)
        ctrl, tau_cmd, aux = controller.step(gains, c.ctrl, obs)
        tau_app = applied_effort(drive, ds, tau_cmd, nz, dist)

        def substep(_, sub):
            state, tau_m, f_sum = sub
            tau_m = current_lag_step(tau_m, tau_app, lag)  # 6. current lag
            state, f = plant.step(joint, state, tau_m, h)
            return state, tau_m, f_sum + f

        # A loop, not unrolled: a 10x smaller program compiles several times faster, and on
        # the CPU the run time is set by kernel launches either way (docs/performance.md).
        new, tau_m, f_sum = jax.lax.fori_loop(0, substeps, substep, (p, ds.tau_lag, jnp.zeros(())))
        bad = ~(
            _finite(new)
            & (jnp.abs(new.q) < DIVERGENCE_POSITION)
            & (jnp.abs(new.qd) < DIVERGENCE_VELOCITY)
        )
        first = bad & (c.diverged_at < 0)
        frozen = (c.diverged_at >= 0) | bad
        # After divergence the state is frozen so no NaN/inf leaks into the batch or gradients.
        keep = lambda old, nw: jnp.where(frozen, old, nw)  # noqa: E731
        ds_new = drive_update(ds, q_meas, qd_meas, tau_cmd, tau_m)
        ds_new = ds_new._replace(
            tau_prev=keep(ds.tau_prev, ds_new.tau_prev), tau_lag=keep(ds.tau_lag, ds_new.tau_lag)
        )
        carry = _Carry(
            jax.tree_util.tree_map(keep, p, new),
            ds_new,
            jax.tree_util.tree_map(keep, c.ctrl, ctrl),
            jnp.where(first, k, c.diverged_at),
        )
        sat = saturated(drive, tau_cmd)
        logged, rest = _pack(aux)
        q_link = getattr(p, "q_link", p.q)
        # One stacked row per period: one dynamic-update-slice per step instead of one per
        # field (on the CPU each is a separate kernel launch, which dominates a single run).
        row = jnp.stack(
            [p.q, p.qd, q_link, q_meas, qd_meas, tau_cmd, tau_app, f_sum / substeps, sat, *logged]
        )
        return carry, (row, rest)

    # The inputs of a period as one (n, 6) array: one slice per step instead of six.
    xs = (jnp.arange(n), jnp.stack([ref.t, ref.q, ref.qd, ref.qdd, noise, disturbance], axis=1))

    def finish(last, rows, rest):
        q, qd, ql, qm, qdm, tc, ta, fr, sat = (rows[:, i] for i in range(9))
        aux = _unpack(aux_def, rows[:, 9:], rest)
        status = Status(last.diverged_at >= 0, last.diverged_at, jnp.mean(sat))
        return Trajectory(ref.t, q, qd, ql, qm, qdm, tc, ta, fr, ref.q, ref.qd, aux, status)

    return _Loop(carry0, xs, period, finish)


#: Layouts of a batch of runs (:func:`simulate_runs`): ``"trailing"`` (the default,
#: :func:`simulate_trailing`) or ``"vmap"`` (``jax.vmap`` of the scan; the batch leads every
#: per-period array). The same arithmetic (tests/test_batch_trailing.py; see
#: :func:`simulate_trailing` for when the results are bit for bit the same).
LAYOUTS = ("trailing", "vmap")


def check_layout(layout, error=ParameterError) -> None:
    """``layout`` one of :data:`LAYOUTS`, else ``error`` naming it (the callers check it before
    anything is traced)."""
    if layout not in LAYOUTS:
        raise error(message("layout", f"one of {LAYOUTS}", layout, "pass 'trailing'"))


def simulate_runs(make, axes, args, controller, dt, substeps, layout: str = "trailing"):
    """``B`` runs of the closed loop in ``layout`` (:data:`LAYOUTS`): ``make``, ``axes`` and
    ``args`` as for :func:`simulate_trailing`; returns a :class:`Trajectory` with a leading
    ``(B,)`` axis."""
    check_layout(layout)
    if layout == "trailing":
        return simulate_trailing(make, axes, args, controller, dt, substeps)

    def one(*a):
        j, g, r, k, d = make(*a)
        return _simulate(j, controller, g, r, k, d, dt, substeps)

    return jax.vmap(one, axes)(*args)


def simulate_trailing(make, axes, args, controller: Controller, dt: float, substeps: int):
    """``B`` runs of :func:`_simulate` (the built-in plant and drive) with the batch as the
    trailing axis of every per-period array of the scan; what ``jax.vmap`` of :func:`simulate`
    computes: bit for bit when the runs' joints and gains are arguments
    (:func:`fricjax.batch.simulate_batch`, tests/test_batch_trailing.py); a ``make`` that
    computes them from traced values (the sweep's perturbed joints) is evaluated inside the
    scan's body too, where XLA may simplify its arithmetic differently (~5e-13 relative
    measured in the sweep's RMS).

    ``make(*run_args) -> (joint, gains, reference, key, disturbance)`` builds one run from its
    share of ``args``, which ``vmap`` maps along ``axes`` (0 or None per argument or leaf):
    e.g. a perturbed joint and its reference (the sweep) or the arguments themselves
    (:func:`fricjax.batch.simulate_batch`). ``make`` runs inside every ``vmap``, so what does
    not depend on a batched argument stays one shared (constant-folded) value.

    Computation: the same ``period`` of :func:`_closed_loop`, nested the other way round.
    ``vmap(scan(period))`` slices ``(B, 6)`` inputs and writes ``(B, m)`` rows each period;
    here each run's start is vmapped, then one ``scan`` whose body is ``period`` vmapped over
    the runs (carry along axis 0, the period's inputs ``(6, B)`` and outputs ``(m, B)`` along
    the last axis: contiguous rows of the ``(n, 6, B)`` and ``(n, m, B)`` arrays), then
    ``finish`` vmapped. The parts of ``make`` and of the loop's start that ``period`` does not
    read are dead code in the scan's body (XLA removes them). Returns a :class:`Trajectory`
    with a leading ``(B,)`` axis."""

    def loop(*a):
        j, g, r, k, d = make(*a)
        return _closed_loop(j, controller, g, r, k, d, dt, substeps, None, None)

    def start(*a):
        lp = loop(*a)
        return lp.carry0, lp.xs[1]

    carry0, rows_in = jax.vmap(start, axes)(*args)
    n = rows_in.shape[1]
    xs = (jnp.arange(n), jnp.moveaxis(rows_in, 0, -1))  # (n, 6, B)

    def step(c, x):
        k, row = x

        def one(*a):
            *a, c1, row1 = a
            return loop(*a).period(c1, (k, row1))

        return jax.vmap(one, (*axes, 0, 1), (0, -1))(*args, c, row)

    last, (rows, rest) = jax.lax.scan(step, carry0, xs, unroll=_UNROLL)  # rows (n, m, B)

    def finish(*a):
        *a, l, rw, rs, x = a
        # the reference the scan ran on (a copy), not ``make``'s recomputed one: a traced
        # reference (the sweep's) can round differently in another fusion
        return loop(*a).finish(l, rw, rs)._replace(t=x[:, 0], q_ref=x[:, 1], qd_ref=x[:, 2])

    return jax.vmap(finish, (*axes, 0, -1, -1, 0))(*args, last, rows, rest, rows_in)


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


# fricjax.X(...) runs X's main function (fricjax._api, the top-level API)
from fricjax._api import callable_module  # noqa: E402

callable_module(__name__)
