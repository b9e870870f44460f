"""The sweep runner: every controller on every perturbed joint, chunked and sharded over devices
(``run_sweep``).
"""

from __future__ import annotations

import functools
import sys
import time
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.experimental import multihost_utils
from jax.sharding import NamedSharding
from jax.sharding import PartitionSpec as P

from fricjax._xla import batch_compiler_options
from fricjax.batch import AXIS, device_mesh, sharded
from fricjax.errors import FricjaxError, FricjaxTypeError, SpecError, message
from fricjax.friction import static_exponents
from fricjax.metrics import chatter as torque_chatter
from fricjax.plant import Joint, paper_joint, validate_joint
from fricjax.reference import Reference, paper_reference
from fricjax.simulate import Controller, _check_inputs, check_layout, rms_error, simulate_runs
from fricjax.sweep.sampling import (
    _DRAW_BLOCK,
    _LANES,
    ValidSpec,
    _check_seed,
    _draw_all,
    perturb,
    validate_spec,
)
from fricjax.sweep.specs import Spec, default_spec, spec_from_json, spec_to_json

# --------------------------------------------------------------------------------------------
# Evaluation
# --------------------------------------------------------------------------------------------

#: Status codes of a run (``SweepResult.status``).
FINITE, SATURATED, DIVERGED = 0, 1, 2


STATUS_NAMES = ("finite", "saturated", "diverged")


@functools.cache
def fused(controllers: tuple[Controller, ...]) -> Controller:
    """One controller that runs all of ``controllers`` and applies the torque of one of them.

    Its gains are ``(index, (gains_0, gains_1, ...))``; ``index`` (an int, batched under vmap)
    selects whose torque is applied. The others run on the same observations and are discarded
    (a ``where``, so a NaN in a discarded one never reaches the plant), so one compiled plant
    serves every controller of a sweep. Aux outputs are dropped (the sweep logs none).
    """

    def init(gains, obs0):
        _, gs = gains
        return tuple(c.init(g, obs0) for c, g in zip(controllers, gs))

    def step(gains, state, obs):
        index, gs = gains
        outs = [c.step(g, s, obs) for c, g, s in zip(controllers, gs, state)]
        tau = outs[-1][1]
        for k in range(len(controllers) - 2, -1, -1):
            tau = jnp.where(index == k, outs[k][1], tau)
        return tuple(o[0] for o in outs), tau, ()

    return Controller(init, step)


class RunMetrics(NamedTuple):
    """Scalars of one closed-loop run (``(...,)`` under vmap)."""

    rms: jax.Array  # RMS of q - q_ref over t >= t0 [rad] (fricjax.simulate.rms_error)
    max_error: jax.Array  # max |q - q_ref| over t >= t0 [rad]
    peak_torque: jax.Array  # max |tau_cmd| over the whole run [N m]
    chatter: jax.Array  # RMS of tau_cmd[k] - tau_cmd[k-1] over t >= t0 [N m] (compare.chatter)
    saturated_fraction: jax.Array  # fraction of periods with |tau_cmd| above the limit
    status: jax.Array  # FINITE, SATURATED or DIVERGED


def run_metrics(traj, t0: float) -> RunMetrics:
    """Reduce a :class:`fricjax.simulate.Trajectory` to :class:`RunMetrics`. A diverged run gets
    ``inf`` for its error, torque and chatter figures (its state was frozen at divergence)."""

    mask = traj.t >= t0 - 1e-9
    e = traj.q - traj.q_ref
    rms = rms_error(traj, t0)
    max_err = jnp.max(jnp.where(mask, jnp.abs(e), 0.0), axis=-1)
    peak = jnp.max(jnp.abs(traj.tau_cmd), axis=-1)
    chatter = torque_chatter(traj, t0)
    st = traj.status
    bad = st.diverged | ~jnp.isfinite(rms)
    status = jnp.where(bad, DIVERGED, jnp.where(st.saturated_fraction > 0, SATURATED, FINITE))
    inf = jnp.inf
    return RunMetrics(
        jnp.where(bad, inf, rms),
        jnp.where(bad, inf, max_err),
        jnp.where(bad, inf, peak),
        jnp.where(bad, inf, chatter),
        st.saturated_fraction,
        status,
    )


def _paper_reference_jnp(t, f, amplitude, t0):
    """:func:`fricjax.reference.paper_reference` (with warm-up) at times ``t`` for a traced
    frequency ``f`` [Hz] and amplitude scale; returns ``(q, qd, qdd)``."""
    s = t - t0
    w = 2 * jnp.pi * f
    amp = 1 - 0.1 * s
    sn, cs = jnp.sin(w * s), jnp.cos(w * s)
    q = amp * sn
    qd = -0.1 * sn + amp * w * cs
    qdd = -0.2 * w * cs - amp * w**2 * sn
    if t0 > 0:
        T = t0
        A = jnp.array(
            [[T**3, T**4, T**5], [3 * T**2, 4 * T**3, 5 * T**4], [6 * T, 12 * T**2, 20 * T**3]]
        )
        q0, v1, a1 = -w * t0 / 2, w, -0.2 * w
        c3, c4, c5 = jnp.linalg.solve(A, jnp.stack([-q0, v1, a1]))
        qw = q0 + c3 * t**3 + c4 * t**4 + c5 * t**5
        qdw = 3 * c3 * t**2 + 4 * c4 * t**3 + 5 * c5 * t**4
        qddw = 6 * c3 * t + 12 * c4 * t**2 + 20 * c5 * t**3
        pre = t < t0
        q, qd, qdd = jnp.where(pre, qw, q), jnp.where(pre, qdw, qd), jnp.where(pre, qddw, qdd)
    return amplitude * q, amplitude * qd, amplitude * qdd


class _Setup(NamedTuple):
    """Static description of an evaluation (hashable: the jit cache key)."""

    vspec: ValidSpec
    controllers: tuple[Controller, ...]
    dt: float
    substeps: int
    paper: tuple[float, float] | None  # (f, t0) of the paper reference, None: custom
    joint: Joint | None  # the nominal joint as a compile-time constant when it is hashable
    layout: str = "vmap"  # fricjax.simulate.LAYOUTS


def _evaluate(setup: _Setup, joint, gains, reference, values, keys, index, mesh=None):
    """Metrics of the runs ``(values[r], keys[r], controller index[r])``: the runs of
    :func:`fricjax.simulate.simulate_runs` in ``setup.layout``, split over ``mesh``'s devices
    (:func:`fricjax.batch.sharded`; one device when None). The runs must divide evenly over
    the mesh's devices."""

    names = setup.vspec.names
    if setup.joint is not None:  # constants fold into the compiled loop
        joint = setup.joint
    ctrl = fused(setup.controllers)

    def make(vals, key, cidx):  # one run: its joint, gains and reference
        v = {n: vals[k] for k, n in enumerate(names)}
        amp = v.pop("ref_amplitude", 1.0)
        fscale = v.pop("ref_frequency", 1.0)
        jj = static_exponents(perturb(joint, v))
        if setup.paper is not None:
            f, t0 = setup.paper
            q, qd, qdd = _paper_reference_jnp(reference.t, f * fscale, amp, t0)
            ref = Reference(reference.t, q, qd, qdd)
        else:
            ref = Reference(reference.t, amp * reference.q, amp * reference.qd, amp * reference.qdd)
        return jj, (cidx, gains), ref, key, jnp.zeros_like(jnp.asarray(reference.t, dtype=float))

    def run(values, keys, index):  # the batch as the scan's trailing axis (fricjax.simulate)
        traj = simulate_runs(
            make, (0, 0, 0), (values, keys, index), ctrl, setup.dt, setup.substeps, setup.layout
        )
        return jax.vmap(lambda tr: run_metrics(tr, setup.vspec.t0))(traj)

    mesh = device_mesh(jax.local_devices()[:1]) if mesh is None else mesh
    # joint, gains, reference: closed over (passed through vmap as unbatched arguments, the
    # results changed with the device count at ~4e-16; closed over they are bit-identical)
    return sharded(run, (0, 0, 0), mesh)(values, keys, index)


_evaluate_jit = jax.jit(
    _evaluate, static_argnums=(0, 7), compiler_options=batch_compiler_options()
)  # 512-bit vectors (fricjax._xla)


class SweepResult(NamedTuple):
    """Per-sample results of a sweep. Arrays ``(N, K)`` have one column per controller."""

    controllers: tuple[str, ...]  # K controller names
    names: tuple[str, ...]  # P perturbed parameter names
    params: np.ndarray  # (N, P) drawn values
    metrics: RunMetrics  # fields (N, K)
    seed: int
    spec: dict  # JSON form of the spec
    timing: dict  # compile_s, run_s, n_devices, chunk, substeps_per_s


def _controller_set(controllers):
    if not isinstance(controllers, Mapping) or not controllers:
        raise FricjaxTypeError(
            message(
                "controllers",
                "a non-empty mapping name -> (Controller, gains)",
                type(controllers).__name__,
                "pass e.g. {'pd': (pd(), TABLE2_PD)}",
            )
        )
    names, ctrls, gains = [], [], []
    for name, pair in controllers.items():
        if not (isinstance(pair, tuple) and len(pair) == 2 and isinstance(pair[0], Controller)):
            raise FricjaxTypeError(
                message(
                    f"controllers[{name!r}]",
                    "a (Controller, gains) pair",
                    type(pair).__name__,
                    "pass (pd(), TABLE2_PD)",
                )
            )
        names.append(str(name))
        ctrls.append(pair[0])
        gains.append(jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=float), pair[1]))
    return tuple(names), tuple(ctrls), tuple(gains)


#: Default ``fuse`` threshold in runs (samples x controllers). Measured on the 2-core CPU with
#: the three controllers: fused compile ~1.4x one controller's but its runs ~1.7x slower.
FUSE_BELOW_RUNS = 300


def default_chunk(n_controllers: int, n_devices: int) -> int:
    """Samples per chunk: about 64 runs per device (measured best on CPU; ~1 MB per run)."""
    return max(1, (64 * n_devices) // max(n_controllers, 1))


def run_sweep(
    controllers: Mapping[str, tuple[Controller, Any]],
    n_samples: int,
    spec: Spec | Mapping | None = None,
    *,
    seed: int = 0,
    joint: Joint | None = None,
    reference: Reference | None = None,
    duration: float = 10.0,
    dt: float = 1e-3,
    substeps: int = 10,
    chunk: int | None = None,
    devices=None,
    progress: bool = True,
    process_index: int | None = None,
    process_count: int | None = None,
    fuse: bool | None = None,
    layout: str = "vmap",
) -> SweepResult:
    """Run every controller on ``n_samples`` joints drawn from ``spec``.

    Args:
      controllers: name -> ``(Controller, gains)``, e.g. ``{"pd": (pd(), TABLE2_PD)}``.
      n_samples: N >= 1. spec: a :class:`Spec` or its JSON dict (default :func:`default_spec`).
      seed: the sweep's seed. joint: the nominal joint (default ``paper_joint()``).
      reference: default the paper reference over ``duration`` s after its warm-up (then
        ``ref_frequency`` may be swept); or any :class:`fricjax.reference.Reference`.
      dt, substeps: control period [s] and plant sub-steps per period, as in ``simulate``.
      chunk: samples per compiled call (default :func:`default_chunk`); rounded up so the runs
        divide evenly over the devices.
      devices: default ``jax.local_devices()``; the runs axis is sharded over them.
      process_index, process_count: this host's share of a multi-host sweep (default
        ``jax.process_index()``/``jax.process_count()``): it evaluates a contiguous block of the
        samples and, when ``process_count > 1``, the blocks are all-gathered so every process
        returns the full result (``docs/sweep.md``).
      fuse: run all controllers in one compiled program (:func:`fused`: one compile, but every
        run carries every controller's arithmetic) or one program per controller. Default:
        fused for at most :data:`FUSE_BELOW_RUNS` runs (samples x controllers), where compile
        time dominates.
      layout: how a chunk's runs are laid out in the simulation's scan
        (:data:`fricjax.simulate.LAYOUTS`): ``"vmap"`` (default) or ``"trailing"``
        (:func:`fricjax.simulate.simulate_trailing`). At the sweep's 64 runs per device both
        ran as fast (docs/performance.md); the default keeps the results of earlier versions
        bit for bit ("trailing" moves the RMS by up to ~5e-13 relative: XLA simplifies the
        joint's perturbation inside the scan's body).

    Returns a :class:`SweepResult`. A diverged run is a row with status ``DIVERGED`` (never an
    exception). Bad input raises a :class:`fricjax.errors.FricjaxError` before anything runs.
    """
    joint = paper_joint() if joint is None else joint
    seed = _check_counts(n_samples, seed, chunk)
    check_layout(layout, SpecError)
    names, ctrls, gains = _controller_set(controllers)
    paper = reference is None
    if paper:
        reference = paper_reference(dt, duration=duration)
    paper_args = (0.1, 0.5) if paper else None  # paper_reference's default f and t0
    spec = default_spec() if spec is None else spec
    vspec = validate_spec(spec, joint, paper=paper)
    # simulate's own checks (dt, substeps, reference, nominal joint) before anything runs:
    validate_joint(joint, dt_sub=dt / substeps)
    reference = jax.tree_util.tree_map(lambda x: np.asarray(x, dtype=float), reference)

    _check_inputs(joint, fused(ctrls), reference, dt, substeps, None)
    pcount, start, stop = _process_block(n_samples, process_index, process_count)
    n_local = stop - start
    values, keys = _draw_checked(vspec, joint, seed, start, n_local, dt / substeps)

    devices = list(jax.local_devices() if devices is None else devices)
    K = len(names)
    if fuse is None:
        fuse = n_local * K <= FUSE_BELOW_RUNS
    groups = [tuple(range(K))] if fuse else [(k,) for k in range(K)]
    chunk = _run_chunk(chunk, len(groups[0]), len(devices), n_local)
    feed = _feed(joint, reference, values, keys, n_local, chunk, len(groups[0]), devices)
    t0 = time.perf_counter()
    setups = [
        _Setup(vspec, tuple(ctrls[k] for k in g), float(dt), int(substeps), paper_args,
               feed.static_joint, layout)
        for g in groups
    ] if n_local else []  # fmt: skip
    programs = _compile(feed, setups, groups, gains)
    t_compile = time.perf_counter() - t0
    t0 = time.perf_counter()
    metrics = _run_chunks(feed, programs, n_local, chunk, K, progress)
    t_run = time.perf_counter() - t0
    if pcount > 1:
        metrics, values = _gather(metrics, values, n_samples, pcount)
    timing = {
        "compile_s": t_compile,
        "run_s": t_run,
        "n_devices": len(devices),
        "chunk": chunk,
        "n_processes": pcount,
        "fused": bool(fuse),
        "substeps_per_s": n_local * K * len(reference.t) * substeps / max(t_run, 1e-12),
    }
    return SweepResult(
        names,
        vspec.names,
        values,
        metrics,
        seed,
        spec_to_json(spec if isinstance(spec, Spec) else spec_from_json(spec)),
        timing,
    )


def _check_counts(n_samples, seed, chunk) -> int:
    """Check ``n_samples`` (an integer >= 1) and ``chunk``; returns the checked seed."""
    if not isinstance(n_samples, (int, np.integer)) or isinstance(n_samples, bool) or n_samples < 1:
        raise SpecError(
            message(
                "n_samples",
                "an integer >= 1",
                n_samples,
                "pass the number of samples, e.g. --samples 1000",
            )
        )
    if chunk is not None and (not isinstance(chunk, (int, np.integer)) or chunk < 1):
        raise SpecError(message("chunk", "an integer >= 1", chunk, "pass e.g. --chunk 64"))
    return _check_seed(seed)


def _process_block(n_samples: int, process_index, process_count):
    """``(process count, start, stop)``: this host's contiguous block of the sample indices."""
    pcount = jax.process_count() if process_count is None else int(process_count)
    pindex = jax.process_index() if process_index is None else int(process_index)
    if not 0 <= pindex < pcount:
        raise SpecError(
            message(
                "process_index", f"an index in [0, {pcount})", pindex, "pass jax.process_index()"
            )
        )
    return pcount, (n_samples * pindex) // pcount, (n_samples * (pindex + 1)) // pcount


def _draw_checked(vspec, joint, seed: int, start: int, n_local: int, dt_sub: float):
    """``(values (n_local, p), keys)``: every sample of this process drawn up front (in
    fixed-size blocks, so one compiled sampler serves any N) and every drawn joint checked,
    e.g. the plant sub-step against the stiffest combination of sigma0 and inertia, before the
    first simulation."""
    values, keys = _draw_all(vspec, seed, start, n_local)
    for lo in range(0, n_local, _DRAW_BLOCK):
        take = min(_DRAW_BLOCK, n_local - lo)
        plant = {
            n: values[lo : lo + take, c]
            for c, n in enumerate(vspec.names)
            if n not in ("ref_amplitude", "ref_frequency")
        }
        try:
            validate_joint(perturb(joint, plant), dt_sub=dt_sub)
        except FricjaxError as err:  # name the spec as the culprit, keep the joint's message
            raise SpecError(f"spec: a drawn joint is not valid: {err}") from None
    return values, keys


def _run_chunk(chunk, G: int, ndev: int, n_local: int) -> int:
    """Samples per compiled call: ``chunk`` (default :func:`default_chunk`), at most the
    samples, rounded up so the runs divide evenly over the devices in a multiple of
    ``_LANES`` per device (XLA's CPU code rounds a run differently in a vector lane and in the
    scalar remainder loop, 5e-14 relative in RMS measured: full lanes make every result
    independent of chunk and devices)."""
    chunk = default_chunk(G, ndev) if chunk is None else int(chunk)
    chunk = max(1, min(chunk, n_local))
    while (chunk * G) % (ndev * _LANES):
        chunk += 1
    return chunk


class _Feed(NamedTuple):
    """What every compiled call reads: the mesh, the joint (static when hashable, else data),
    the reference (replicated) and ``inputs(lo)``, the sharded runs of chunk ``lo``."""

    mesh: Any
    replicated: Any
    static_joint: Any
    joint_d: Any
    ref_d: Any
    inputs: Any


def _feed(joint, reference, values, keys, n_local, chunk, G, devices) -> _Feed:
    """The :class:`_Feed` of a sweep on ``devices`` (the runs axis sharded over them)."""

    mesh = device_mesh(devices)
    sharding = NamedSharding(mesh, P(AXIS))
    replicated = NamedSharding(mesh, P())
    try:
        hash(joint)
        static_joint, joint_d = joint, None
    except TypeError:  # array-valued fields: pass it as data
        static_joint = None
        joint_d = jax.device_put(
            jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=float), static_exponents(joint)),
            replicated,
        )
    cidx = np.tile(np.arange(G), chunk)

    def inputs(lo):
        idx = np.minimum(np.arange(lo, lo + chunk), n_local - 1)  # pad with the last sample
        runs = (np.repeat(values[idx], G, axis=0), np.repeat(keys[idx], G, axis=0), cidx)
        return [jax.device_put(x, sharding) for x in runs]

    ref_d = jax.device_put(reference, replicated)
    return _Feed(mesh, replicated, static_joint, joint_d, ref_d, inputs)


def _compile(feed: _Feed, setups, groups, gains) -> list:
    """``[(group, compiled, gains_d)]``: one program per controller group, lowered in turn and
    compiled side by side (XLA compiles outside the GIL, on every core)."""

    lowered = []
    for setup, group in zip(setups, groups):
        gains_d = jax.device_put(tuple(gains[k] for k in group), feed.replicated)
        low = _evaluate_jit.lower(
            setup, feed.joint_d, gains_d, feed.ref_d, *feed.inputs(0), feed.mesh
        )
        lowered.append((group, low, gains_d))
    with ThreadPoolExecutor(max_workers=max(1, len(lowered))) as pool:
        done = list(pool.map(lambda t: t[1].compile(), lowered))
    return [(group, compiled, gains_d) for (group, _, gains_d), compiled in zip(lowered, done)]


def _run_chunks(feed: _Feed, programs, n_local: int, chunk: int, K: int, progress: bool):
    """The :class:`RunMetrics` ``(n_local, K)`` of every run, chunk by chunk: each chunk
    dispatched asynchronously and the previous one fetched while it runs."""
    from tqdm.auto import tqdm

    bar = tqdm(
        total=n_local, unit="sample", desc="sweep", disable=not progress, file=sys.stderr,
        leave=False,
    )  # fmt: skip
    fields = RunMetrics._fields
    metrics = RunMetrics(
        *(np.zeros((n_local, K), dtype=np.int64 if f == "status" else float) for f in fields)
    )

    def fetch(ms, lo):
        take = min(chunk, n_local - lo)
        for group, m in ms:
            for f, x in zip(fields, m):
                getattr(metrics, f)[lo : lo + take, list(group)] = np.asarray(x).reshape(
                    chunk, len(group)
                )[:take]
        bar.update(take)

    try:
        pending = None
        for lo in range(0, n_local, chunk):
            args = feed.inputs(lo)
            ms = [
                (group, compiled(feed.joint_d, gains_d, feed.ref_d, *args))  # asynchronous
                for group, compiled, gains_d in programs
            ]
            if pending is not None:  # fetch the previous chunk while this one runs
                fetch(*pending)
            pending = (ms, lo)
        if pending is not None:
            fetch(*pending)
    finally:
        bar.close()
    return metrics


def _gather(metrics: RunMetrics, values: np.ndarray, n_samples: int, pcount: int):
    """All-gather the per-process blocks (padded to a common length) in process order."""

    width = -(-n_samples // pcount) + 1
    sizes = [(n_samples * (p + 1)) // pcount - (n_samples * p) // pcount for p in range(pcount)]

    def pad(x):
        out = np.zeros((width,) + x.shape[1:], dtype=x.dtype)
        out[: len(x)] = x
        return out

    local = (pad(values),) + tuple(pad(np.asarray(getattr(metrics, f))) for f in RunMetrics._fields)
    gathered = multihost_utils.process_allgather(local, tiled=False)
    joined = [
        np.concatenate([np.asarray(g)[p, : sizes[p]] for p in range(pcount)]) for g in gathered
    ]
    return RunMetrics(*joined[1:]), joined[0]
