"""Batches of closed-loop runs: :func:`fricjax.simulate.simulate` vmapped, sharded over devices.

``jax.vmap(simulate)`` runs a batch on one device. On a CPU host JAX exposes one device unless
the process starts with ``XLA_FLAGS=--xla_force_host_platform_device_count=N`` (set before jax is
imported); with N devices :func:`simulate_batch` splits the batch's leading axis over them, so the
N cores each run a slice (measured in benchmarks/bench_simulate.py). The batch is processed in
chunks so memory stays bounded for large batches.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from fricjax.errors import ParameterError, ShapeError, message
from fricjax.plant import Joint
from fricjax.reference import Reference
from fricjax.simulate import Controller, Trajectory, _check_inputs, _simulate


@functools.partial(jax.jit, static_argnames=("controller", "dt", "substeps", "axes"))
def _vmapped(joint, controller, gains, reference, keys, disturbance, dt, substeps, axes):
    (tree_j, leaves_j), (tree_g, leaves_g), axis_d = axes
    in_axes = (
        jax.tree_util.tree_unflatten(tree_j, leaves_j),
        jax.tree_util.tree_unflatten(tree_g, leaves_g),
        0,
        axis_d,
    )

    def one(j, g, k, d):
        return _simulate(j, controller, g, reference, k, d, dt, substeps)

    return jax.vmap(one, in_axes=in_axes)(joint, gains, keys, disturbance)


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
    chunk_size: int = 1024,
    devices=None,
) -> Trajectory:
    """``B`` closed-loop runs of :func:`fricjax.simulate.simulate`, sharded over ``devices``.

    Args:
      joint, gains: pytrees whose array leaves of shape ``(B,)`` are batched (scalar leaves are
        shared by every run): e.g. a joint stacked from ``B`` perturbed joints, or gains for a
        sweep. At least one of them, ``keys`` or ``disturbance`` must carry the batch.
      controller, reference, dt, substeps: as for :func:`~fricjax.simulate.simulate` (shared).
      keys: ``(B, 2)`` PRNG keys of the torque noise (default: ``split(PRNGKey(0), B)``).
      disturbance: ``(n,)`` shared or ``(B, n)`` per run [N m].
      chunk_size: runs per call (memory bound); rounded up to a multiple of the device count.
      devices: devices to shard over (default ``jax.devices()``).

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
    devices = list(jax.devices() if devices is None else devices)
    nd = len(devices)
    chunk = -(-min(chunk_size, B) // nd) * nd
    mesh = Mesh(np.asarray(devices), ("batch",))
    shard, rep = NamedSharding(mesh, PartitionSpec("batch")), NamedSharding(mesh, PartitionSpec())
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
        )
        outs.append(jax.tree_util.tree_map(lambda x, m=hi - lo: x[:m], out))
    if len(outs) == 1:
        return outs[0]
    return jax.tree_util.tree_map(lambda *xs: jnp.concatenate(xs), *outs)
