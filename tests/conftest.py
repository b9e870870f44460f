"""Suite-wide settings: float64 everywhere (as diffrax's test suite does), and fricjax's XLA
options (one kernel per closed-loop scan, one CPU device per core): ``import fricjax`` sets them
before anything starts JAX's backend (fricjax/_xla.py; importing jax does not start it)."""

import jax

import fricjax  # noqa: F401  (its XLA options must precede the backend's start)

jax.config.update("jax_enable_x64", True)
