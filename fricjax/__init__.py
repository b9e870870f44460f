"""fricjax: differentiable friction identification and fuzzy friction compensation in JAX.

Importing fricjax turns on float64 (friction stiffness ~1e4..1e5 next to positions of 1e-6 rad
needs it).
"""

import jax

jax.config.update("jax_enable_x64", True)

__version__ = "0.1.0"
