"""fricjax: differentiable friction identification and fuzzy friction compensation in JAX.

Importing fricjax turns on float64 (friction stiffness ~1e4..1e5 next to positions of 1e-6 rad
needs it). Without JAX installed, the plain-JSON readers (:mod:`fricjax.plainjson`) still work.
"""

try:
    import jax
except ModuleNotFoundError:  # numpy-only use: reading params/controller files
    jax = None
else:
    jax.config.update("jax_enable_x64", True)

__version__ = "0.1.0"
