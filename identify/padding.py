"""Padded lengths: logs of similar lengths share one compiled program (issue 28)."""

from __future__ import annotations

import numpy as np


def bucket(n: int) -> int:
    """A padded length for ``n`` samples: the next multiple of a quarter of the power of two
    below ``n`` (at least 64), so logs of similar lengths share one compiled program (at most
    25% padding; padded samples carry zero weight)."""
    n = max(int(n), 1)
    if n <= 64:
        return 64
    step = 2 ** (int(np.floor(np.log2(n))) - 2)
    return int(-(-n // step) * step)


def pad(x, n: int, value: float = 0.0):
    """``x`` ``(m,)`` padded with ``value`` to ``(n,)`` (numpy, float64)."""
    x = np.asarray(x, float)
    return np.concatenate([x, np.full(n - len(x), value)])
