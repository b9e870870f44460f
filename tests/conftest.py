"""Suite-wide settings: float64 everywhere (as diffrax's test suite does)."""

import jax

jax.config.update("jax_enable_x64", True)
