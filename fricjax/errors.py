"""The exception tree of fricjax.

Every error a user can trigger by bad input is one of these. Each message is one line that names
the argument, the value received and the fix, e.g. ``inertia: expected a positive value in kg m^2,
got -0.01; pass the joint's inertia``. They subclass ``ValueError``/``TypeError`` so that callers
catching the builtins keep working.
"""

from __future__ import annotations


class FricjaxError(Exception):
    """Base of every fricjax error.

    ``exit_code`` is the exit status the command line (:func:`fricjax.app.cli.main`) returns for
    it: 2, bad input, unless a subclass says otherwise.
    """

    exit_code = 2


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


class NoAnswerError(SolverError):
    """A valid request that has no answer: no verified certificate, an infeasible LMI, a target
    the search could not reach. The command line exits with code 3 for it (not 2: the input
    was fine)."""

    exit_code = 3


class CheckpointError(FricjaxError, ValueError):
    """A checkpoint that does not belong to the problem being resumed."""


class FricjaxTypeError(FricjaxError, TypeError):
    """An argument of the wrong type."""


def message(name: str, expected: str, got: object, fix: str) -> str:
    """One-line error text: ``name: expected X, got Y; fix``.

    ``got`` is printed as a user reads it (:func:`plain`): ``4.0``, not ``np.float64(4.0)``; a
    string in quotes; a long array as its shape. Newlines are folded so the text stays one line.
    """
    text = f"{name}: expected {expected}, got {plain(got)}; {fix}"
    return " ".join(text.split())


def plain(value) -> str:
    """``value`` as plain text for a message: NumPy/JAX scalars and arrays as Python numbers and
    lists (``4.0``, ``[0.1, 0.2]``), strings quoted, arrays of more than 8 elements as
    ``array of shape (n, m)``; non-finite floats as ``nan``/``inf``."""
    return _plain(value, 0)


def _plain(value, depth: int) -> str:
    import numpy as np

    if isinstance(value, str):
        return repr(value)
    if value is None or isinstance(value, bool):
        return repr(value)
    if isinstance(value, (int, float)) and not isinstance(value, np.generic):
        return _num(value)
    if isinstance(value, dict):
        if depth > 2 or len(value) > 8:
            return f"an object with {len(value)} keys"
        inner = ", ".join(f"{k!r}: {_plain(v, depth + 1)}" for k, v in value.items())
        return "{" + inner + "}"
    if isinstance(value, (list, tuple)) and not hasattr(value, "_asdict"):
        if len(value) > 8 or depth > 2:
            return f"a list of {len(value)} items"
        inner = ", ".join(_plain(v, depth + 1) for v in value)
        if isinstance(value, list):
            return f"[{inner}]"
        return f"({inner}{',' if len(value) == 1 else ''})"
    try:
        arr = np.asarray(value)
    except Exception:
        return repr(value)
    if arr.dtype == object:
        return repr(value)
    if arr.ndim == 0:
        return _num(arr.item())
    if arr.size > 8:
        return f"array of shape {arr.shape}"
    return _plain(arr.tolist(), depth)


def _num(x) -> str:
    if isinstance(x, int) and abs(x) > 10**15:
        return f"an integer of {len(str(abs(x)))} digits"
    return repr(x)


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
