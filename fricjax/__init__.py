"""fricjax: differentiable friction identification and fuzzy friction compensation in JAX.

Importing fricjax turns on float64 (friction stiffness ~1e4..1e5 next to positions of 1e-6 rad
needs it). Without JAX installed, the plain-JSON readers (:mod:`fricjax.plainjson`) still work.

Importing fricjax turns on JAX's persistent compilation cache in the platform's cache folder
(:mod:`fricjax._cache`; ``FRICJAX_CACHE=0`` turns it off, ``FRICJAX_CACHE=DIR`` moves it), so a
second run of a command skips compilation.

Importing fricjax also sets two XLA options for the CPU (:func:`fricjax._xla.configure`,
docs/performance.md), appended to ``XLA_FLAGS`` before JAX creates its CPU client, unless the
user set them already (a user's value is never overridden) or ``FRICJAX_XLA_FLAGS=0``:

* ``--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=...``: XLA compiles
  each closed-loop ``lax.scan`` into one kernel instead of ~285 kernel launches per period
  (4-5x faster for one trajectory);
* ``--xla_force_host_platform_device_count=N`` (N: the cores this process may use, or
  ``FRICJAX_HOST_DEVICES``): N CPU devices, so batches are sharded over every core
  (:mod:`fricjax.batch`); ``jax.devices()`` then lists N CPU devices.

If JAX's backend was started before fricjax is imported, the options cannot take effect any
more; fricjax then warns once, naming the fix (import fricjax first).

The curated API (:data:`fricjax._api.API`, imported on first use)::

    import fricjax as fj

    joint = fj.paper_joint()
    traj = fj.simulate(joint, fj.pd(), fj.TABLE2_PD, fj.paper_reference())
    params = fj.identify(fj.load_log("log.csv"))            # logs -> friction model
    result = fj.synthesize(joint, kind="proposed")          # certified gains
    sweep = fj.sweep(controllers, 1000)                     # Monte Carlo robustness

``fj.simulate``, ``fj.identify``, ``fj.tune`` and ``fj.sweep`` are also the modules of those
names (callable: :func:`fricjax._api.callable_module`).
"""

from fricjax import _api, _cache, _xla

_xla.exit_on_interrupt_while_starting()
_xla.configure()

try:
    import jax
except ModuleNotFoundError:  # numpy-only use: reading params/controller files
    jax = None
else:
    jax.config.update("jax_enable_x64", True)
    _cache.configure(jax)

__version__ = "0.1.0"

__all__ = sorted(_api.API)


def __getattr__(name):  # PEP 562: the curated API, imported on first use
    obj = _api.resolve(name)
    globals()[name] = obj
    return obj


def __dir__():
    return sorted(set(globals()) | set(_api.API))
