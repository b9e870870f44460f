"""The cost of a tuning run, written once: every tuning method of :func:`fricjax.tune.tune` and
the fair comparison (:mod:`fricjax.compare`) score a run by

    c = rms (1 + CHATTER_WEIGHT h(chatter / bound - 1)),    c = DIVERGED_COST if it diverged,

``rms`` the RMS tracking error [rad], ``chatter`` :func:`fricjax.metrics.chatter` [N m] and
``bound`` the chatter bound [N m] (:func:`fricjax.metrics.default_chatter_bound`). The hinge ``h``
is ``max(0, x)`` (``smooth = 0``: the derivative-free methods, which need no gradient) or that
hinge with its kink rounded over ``smooth`` *above* the bound (:func:`chatter_hinge`: the gradient
tuner's objective, :mod:`fricjax.tune.objective`), so at or under the bound the cost is the RMS
alone in both.
"""

from __future__ import annotations

import jax.numpy as jnp

#: Slope of the chatter penalty above the bound [-] (one constant for every method).
CHATTER_WEIGHT = 100.0
#: Width (in chatter / bound) over which the gradient tuner's penalty kink is rounded [-].
CHATTER_SMOOTH = 0.02
#: Cost of a diverged run [rad].
DIVERGED_COST = 1.0


def chatter_hinge(x, s: float = CHATTER_SMOOTH):
    """``max(0, x)`` (``x = chatter / bound - 1``) with its kink rounded above the bound: ``0``
    for ``x <= 0`` (no cost at or under the bound), ``x^2 / (2 s)`` for ``0 < x < s``, ``x - s /
    2`` beyond (continuous with its first derivative); ``s = 0``: ``max(0, x)`` itself."""
    if s == 0:
        return max(x, 0.0) if isinstance(x, float) else jnp.maximum(x, 0.0)
    xp = jnp.maximum(x, 0.0)
    return jnp.where(xp < s, xp * xp / (2.0 * s), xp - 0.5 * s)


def penalized(rms, ratio, smooth: float = CHATTER_SMOOTH):
    """``rms (1 + CHATTER_WEIGHT h(ratio - 1))`` (module docstring), ``ratio = chatter /
    bound`` [-]; Python floats stay Python floats when ``smooth = 0``."""
    return rms * (1.0 + CHATTER_WEIGHT * chatter_hinge(ratio - 1.0, smooth))
