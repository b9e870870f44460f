"""One batch runner for every batch of closed-loop runs: ``vmap``, sharded over the devices.

:func:`sharded_vmap` maps a function over the leading axis of its batched arguments, with the
batch split over every local device (``jax.local_devices()``): ``jax.vmap`` with the batched
inputs and the outputs constrained to be split along the devices, so XLA's SPMD partitioner
gives each device the loop over its own slice. :func:`simulate_batch` (batches of
:func:`fricjax.simulate.simulate`), the Monte Carlo sweep (``fricjax.sweep``) and the
tuner's batch of starts (``fricjax.tune.tuner``, through :func:`batched`) all run through it;
:func:`sharded` is the same for a function already batched (``simulate_batch``'s default
trailing-axis layout, :func:`fricjax.simulate.simulate_trailing`). Every program here is
compiled with 512-bit vectors (:func:`fricjax._xla.batch_compiler_options`) but
:func:`batched`'s (not measured there: 512-bit code ran slower on 1024 runs per device).

Why this layout (measured in benchmarks/bench_simulate.py, docs/performance.md): with fricjax's
XLA options (:mod:`fricjax._xla`) a closed-loop scan compiles into one kernel, which runs on one
thread; so a batch uses every core only when it is split over several CPU devices, one per core
(``import fricjax`` asks for them). Each device runs its slice with no cross-device
communication (the batch is the vector axis of its loop). The batch size must divide evenly
over the devices: callers pad (:func:`pad_batch`). Results do not depend on the device count
when every device's slice is a multiple of the vector width (``fricjax.sweep`` pads so;
XLA's CPU code may round a run in the scalar remainder loop differently from one in a vector
lane, at ~1e-14 relative).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from fricjax._xla import batch_compiler_options
from fricjax.errors import ParameterError, ShapeError, message
from fricjax.friction import static_exponents
from fricjax.plant import Joint
from fricjax.reference import Reference
from fricjax.simulate import Controller, Trajectory, _check_inputs, check_layout, simulate_runs

#: Name of the batch axis of :func:`device_mesh`.
AXIS = "batch"
#: Default runs per device of a :func:`simulate_batch` call: 1024 runs as 8 calls of 64 per
#: device ran 8 % faster than one call of 512 per device (2 devices, trailing layout, 512-bit
#: vectors, 5 of 6 interleaved pairs; docs/performance.md), the sweep's default as well.
CHUNK_PER_DEVICE = 64


def device_mesh(devices=None) -> Mesh:
    """A 1-D :class:`jax.sharding.Mesh` (axis :data:`AXIS`) over ``devices`` (default
    ``jax.local_devices()``: every core of a CPU host with fricjax's XLA options)."""
    devices = list(jax.local_devices() if devices is None else devices)
    if not devices:
        raise ParameterError(message("devices", "at least one device", devices, "pass None"))
    return Mesh(np.asarray(devices), (AXIS,))


def sharded_vmap(fn, in_axes, mesh: Mesh):
    """``jax.vmap(fn, in_axes)`` with the batch split over ``mesh``'s devices.

    ``in_axes``: as for ``vmap``, 0 (batched along the leading axis) or None (shared) per
    argument or per leaf (a prefix tree of the arguments). Every output is batched along its
    leading axis. The batch size must be a multiple of ``mesh.size`` (see :func:`pad_batch`).
    Returns a function of the same arguments, to be traced inside ``jax.jit``: the batched
    inputs and every output are constrained to be split along :data:`AXIS`
    (``with_sharding_constraint``), the shared ones replicated, and XLA's SPMD partitioner gives
    each device the loop over its contiguous slice of ``B / mesh.size`` runs (no communication).
    Shared values that ``fn`` closes over are better than unbatched arguments: passed through
    ``vmap`` with axis None, the sweep's results changed with the device count at ~4e-16
    (closed over, they are bit-identical; tests/test_sweep.py).
    """
    return sharded(jax.vmap(fn, in_axes=in_axes), in_axes, mesh)


def sharded(batched_fn, in_axes, mesh: Mesh):
    """:func:`sharded_vmap` for a function that is already batched: ``batched_fn`` maps over
    the leading axis of the arguments ``in_axes`` marks 0 and returns outputs batched along
    their leading axis (e.g. :func:`fricjax.simulate.simulate_trailing`, a ``vmap`` nested
    inside its scan). The same sharding constraints as :func:`sharded_vmap`."""
    if mesh.size == 1:  # nothing to split
        return batched_fn
    split, rep = NamedSharding(mesh, PartitionSpec(AXIS)), NamedSharding(mesh, PartitionSpec())
    in_axes = tuple(in_axes) if isinstance(in_axes, list) else in_axes

    def run(*args):
        axes = in_axes if isinstance(in_axes, tuple) else (in_axes,) * len(args)
        args = tuple(
            jax.tree_util.tree_map(
                lambda ax, sub: jax.tree_util.tree_map(
                    lambda x: jax.lax.with_sharding_constraint(x, rep if ax is None else split),
                    sub,
                ),
                ax_tree,
                arg,
                is_leaf=lambda a: a is None,
            )
            for ax_tree, arg in zip(axes, args)
        )
        out = batched_fn(*args)
        return jax.tree_util.tree_map(lambda y: jax.lax.with_sharding_constraint(y, split), out)

    return run


def pad_batch(tree, size: int):
    """Pad every leaf's leading axis up to ``size`` by repeating its last row (a padded run is
    a copy of the last real one; drop it from the outputs)."""

    def one(x):
        x = jnp.asarray(x)
        if x.shape[0] == size:
            return x
        return jnp.concatenate([x, jnp.repeat(x[-1:], size - x.shape[0], axis=0)])

    return jax.tree_util.tree_map(one, tree)


def batched(fn, devices=None):
    """``jax.jit(jax.vmap(fn))`` over the leading axis of every argument (one batch size ``B``),
    run by :func:`sharded_vmap` over ``devices`` (default ``jax.local_devices()``; at most ``B``
    of them). The batch is padded to a multiple of the device count (:func:`pad_batch`) and the
    outputs cut back to ``B``. One compiled program per device count and input shape."""
    devs = list(jax.local_devices() if devices is None else devices)
    programs = {}

    def call(*args):
        sizes = {int(np.shape(x)[0]) for x in jax.tree_util.tree_leaves(args)}
        if len(sizes) != 1:
            raise ShapeError(
                message("arguments", "one leading batch size", sorted(sizes), "stack the batch")
            )
        B = sizes.pop()
        nd = max(1, min(B, len(devs)))
        if nd not in programs:
            programs[nd] = jax.jit(sharded_vmap(fn, 0, device_mesh(devs[:nd])))
        size = -(-B // nd) * nd
        out = programs[nd](*pad_batch(args, size))
        return out if size == B else jax.tree_util.tree_map(lambda x: x[:B], out)

    return call


@functools.partial(
    jax.jit,
    static_argnames=("controller", "dt", "substeps", "axes", "mesh", "layout"),
    compiler_options=batch_compiler_options(),  # 512-bit vectors (fricjax._xla)
)
def _vmapped(
    joint, controller, gains, reference, keys, disturbance, dt, substeps, axes, mesh, layout
):
    (tree_j, leaves_j), (tree_g, leaves_g), axis_d = axes
    in_axes = (
        jax.tree_util.tree_unflatten(tree_j, leaves_j),
        jax.tree_util.tree_unflatten(tree_g, leaves_g),
        0,
        axis_d,
    )

    def run(j, g, k, d):  # default: the batch as the scan's trailing axis (fricjax.simulate)
        return simulate_runs(
            lambda j1, g1, k1, d1: (j1, g1, reference, k1, d1),
            in_axes,
            (j, g, k, d),
            controller,
            dt,
            substeps,
            layout,
        )

    return sharded(run, in_axes, mesh)(joint, gains, keys, disturbance)


def _batch_size(tree, name):
    sizes = {np.shape(x)[0] if np.ndim(x) else None for x in jax.tree_util.tree_leaves(tree)}
    sizes.discard(None)
    if len(sizes) > 1:
        raise ShapeError(
            message(
                name,
                "leaves batched along one leading axis of one size",
                sorted(sizes),
                "stack B samples of every batched field",
            )
        )
    return sizes.pop() if sizes else None


def _axes_of(tree):
    """Hashable vmap axes of a partly batched pytree: ``(treedef, axes)``, 0 for leaves with a
    leading axis and None for shared scalars."""
    leaves, treedef = jax.tree_util.tree_flatten(tree)
    return treedef, tuple(0 if np.ndim(x) else None for x in leaves)


def simulate_batch(
    joint: Joint,
    controller: Controller,
    gains,
    reference: Reference,
    *,
    keys: jax.Array | None = None,
    disturbance: jax.Array | None = None,
    dt: float = 1e-3,
    substeps: int = 10,
    chunk_size: int | None = None,
    devices=None,
    layout: str = "trailing",
) -> Trajectory:
    """``B`` closed-loop runs of :func:`fricjax.simulate.simulate`, sharded over ``devices``.

    Args:
      joint, gains: pytrees whose array leaves of shape ``(B,)`` are batched (scalar leaves are
        shared by every run): e.g. a joint stacked from ``B`` perturbed joints, or gains for a
        sweep. At least one of them, ``keys`` or ``disturbance`` must carry the batch.
      controller, reference, dt, substeps: as for :func:`~fricjax.simulate.simulate` (shared).
      keys: ``(B, 2)`` PRNG keys of the torque noise (default: ``split(PRNGKey(0), B)``).
      disturbance: ``(n,)`` shared or ``(B, n)`` per run [N m].
      chunk_size: runs per call (memory bound: ~1 MB per run of 10 s); rounded up to a
        multiple of the device count. Default :data:`CHUNK_PER_DEVICE` runs per device.
      devices: devices to shard over (default ``jax.local_devices()``), by
        :func:`sharded`.
      layout: ``"trailing"`` (default: the batch as the trailing axis of the scan's per-period
        arrays, :func:`fricjax.simulate.simulate_trailing`) or ``"vmap"`` (``vmap`` of the
        scan); the same results bit for bit, and as fast at the default chunk
        (docs/performance.md).

    Returns a :class:`~fricjax.simulate.Trajectory` whose fields have a leading ``(B,)`` axis,
    identical (to rounding) to ``jax.vmap(simulate)`` over the same inputs.
    """
    n = int(np.shape(reference.t)[0]) if np.ndim(reference.t) == 1 else None
    _check_inputs(joint, controller, reference, dt, substeps, None)
    b_sizes = {_batch_size(joint, "joint"), _batch_size(gains, "gains")}
    if keys is not None:
        b_sizes.add(int(np.shape(keys)[0]))
    if disturbance is not None and np.ndim(disturbance) == 2:
        b_sizes.add(int(np.shape(disturbance)[0]))
    b_sizes.discard(None)
    if len(b_sizes) != 1:
        raise ShapeError(
            message(
                "joint/gains/keys/disturbance",
                "one batch size B",
                sorted(b_sizes) or "no batched input",
                "stack B samples along the leading axis of what varies",
            )
        )
    B = b_sizes.pop()
    joint = static_exponents(joint)  # one integer Stribeck exponent: products, no pow
    check_layout(layout)
    if chunk_size is None:
        chunk_size = CHUNK_PER_DEVICE * device_mesh(devices).size
    if not (isinstance(chunk_size, (int, np.integer)) and chunk_size >= 1):
        raise ParameterError(message("chunk_size", "an integer >= 1", chunk_size, "pass e.g. 1024"))
    if keys is None:
        keys = jax.random.split(jax.random.PRNGKey(0), B)
    if disturbance is None:
        disturbance = jnp.zeros((n,))
    if np.shape(disturbance) not in ((n,), (B, n)):
        raise ShapeError(
            message(
                "disturbance",
                f"shape ({n},) or ({B}, {n})",
                np.shape(disturbance),
                "give one torque per control period",
            )
        )
    mesh = device_mesh(devices)
    nd = mesh.size
    chunk = -(-min(chunk_size, B) // nd) * nd
    shard, rep = NamedSharding(mesh, PartitionSpec(AXIS)), NamedSharding(mesh, PartitionSpec())
    axes = (_axes_of(joint), _axes_of(gains), 0 if np.ndim(disturbance) == 2 else None)

    def take(tree, lo, hi):
        def one(x):
            if not np.ndim(x):
                return jax.device_put(jnp.asarray(x, dtype=float), rep)
            part = jnp.asarray(x)[lo:hi]
            if hi - lo < chunk:  # pad the last chunk to a multiple of the devices
                pad = jnp.repeat(part[-1:], chunk - (hi - lo), axis=0)
                part = jnp.concatenate([part, pad])
            return jax.device_put(part, shard)

        return jax.tree_util.tree_map(one, tree)

    ref = jax.device_put(
        jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=float), reference), rep
    )
    outs = []
    for lo in range(0, B, chunk):
        hi = min(B, lo + chunk)
        dist = (
            take(disturbance, lo, hi)
            if np.ndim(disturbance) == 2
            else jax.device_put(jnp.asarray(disturbance, dtype=float), rep)
        )
        out = _vmapped(
            take(joint, lo, hi),
            controller,
            take(gains, lo, hi),
            ref,
            take(keys, lo, hi),
            dist,
            float(dt),
            int(substeps),
            axes,
            mesh,
            layout,
        )
        outs.append(jax.tree_util.tree_map(lambda x, m=hi - lo: x[:m], out))
    if len(outs) == 1:
        return outs[0]
    return jax.tree_util.tree_map(lambda *xs: jnp.concatenate(xs), *outs)
