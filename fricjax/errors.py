"""The exception tree of fricjax.

Every error a user can trigger by bad input is one of these. Each message is one line that names
the argument, the value received and the fix, e.g. ``inertia: expected a positive value in kg m^2,
got -0.01; pass the joint's inertia``. They subclass ``ValueError``/``TypeError`` so that callers
catching the builtins keep working.
"""

from __future__ import annotations


class FricjaxError(Exception):
    """Base of every fricjax error."""


class ParameterError(FricjaxError, ValueError):
    """A parameter value is out of its physical or numerical range."""


class ShapeError(FricjaxError, ValueError):
    """Arrays whose shapes do not agree (e.g. ``l`` count differing from the node count)."""


class DataError(FricjaxError, ValueError):
    """A log or data file that cannot be used as given (missing column, NaN, bad timestamps)."""


class SpecError(FricjaxError, ValueError):
    """A sweep, tuning or CLI specification that is malformed."""


class SolverError(FricjaxError, ValueError):
    """A numerical solver that is missing, failed or returned an unverifiable result."""


class CheckpointError(FricjaxError, ValueError):
    """A checkpoint that does not belong to the problem being resumed."""


class FricjaxTypeError(FricjaxError, TypeError):
    """An argument of the wrong type."""


def message(name: str, expected: str, got: object, fix: str) -> str:
    """One-line error text: ``name: expected X, got Y; fix``."""
    return f"{name}: expected {expected}, got {got!r}; {fix}"


def require_positive(name: str, value, fix: str = "pass a positive value") -> None:
    """Raise :class:`ParameterError` unless every element of ``value`` is finite and > 0.

    Only for concrete (non-traced) values; call it before tracing.
    """
    import numpy as np

    try:
        arr = np.asarray(value, dtype=float)
    except Exception:  # tracers and other non-concrete values are checked elsewhere
        return
    if not (np.all(np.isfinite(arr)) and np.all(arr > 0)):
        raise ParameterError(message(name, "a positive finite value", _short(value), fix))


def require_nonnegative(name: str, value, fix: str = "pass a value >= 0") -> None:
    """Raise :class:`ParameterError` unless every element of ``value`` is >= 0 (inf allowed)."""
    import numpy as np

    try:
        arr = np.asarray(value, dtype=float)
    except Exception:
        return
    if np.any(np.isnan(arr)) or np.any(arr < 0):
        raise ParameterError(message(name, "a value >= 0", _short(value), fix))


def _short(value):
    import numpy as np

    try:
        arr = np.asarray(value)
    except Exception:
        return value
    if arr.ndim == 0:
        return arr.item()
    if arr.size <= 8:
        return arr.tolist()
    return f"array of shape {arr.shape}"
