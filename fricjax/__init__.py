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
"""

from fricjax import _cache, _xla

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
