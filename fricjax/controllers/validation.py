"""``validate_gains``: one-line errors for bad controller gains of every registered kind (the
``validate`` of its :class:`fricjax.controllers.registry.Kind`); the checks of pd, dob and
proposed are here, fuzzy_ff's in :mod:`fricjax.controllers.feedforward`."""

from __future__ import annotations

import numpy as np

from fricjax.controllers import registry
from fricjax.controllers.load_ff import validate_load
from fricjax.errors import ParameterError, ShapeError, message
from fricjax.fuzzy import validate_fuzzy

__all__ = ["validate_gains", "validate_pd", "validate_dob", "validate_proposed"]


def validate_gains(gains, *, dt: float = 1e-3) -> None:
    """Raise a one-line :mod:`fricjax.errors` exception for gains no controller can run.

    Checks concrete values only (call it before tracing): ``l``/``kappa``/``kappa_prime`` of the
    node count, ``lambda > 0``, finite gains, a DOB cut-off in ``(0, 1/(2 dt))`` and a positive
    nominal inertia; each kind's own ``validate`` (:mod:`fricjax.controllers.registry`).
    ``dt``: the control period [s]. Gains of no registered kind: a
    :class:`fricjax.errors.FricjaxTypeError`.
    """
    registry.kind_of(gains).validate(gains, dt=dt)


def _conc(x):
    try:
        return np.asarray(x, dtype=float)
    except Exception:  # traced
        return None


def _finite(name, x, fix="pass finite gains"):
    a = _conc(x)
    if a is not None and not np.all(np.isfinite(a)):
        raise ParameterError(message(name, "finite values", a.tolist(), fix))


def validate_pd(gains, *, dt: float = 1e-3) -> None:
    """Finite PD gains, a valid load feed-forward (``dt`` [s] unused)."""
    validate_load(gains.ff_load, "ff_load")
    for f in gains._fields:
        if f != "ff_load":
            _finite(f, getattr(gains, f))


def validate_dob(gains, *, dt: float = 1e-3) -> None:
    """Finite DOB gains, a cut-off below the Nyquist rate of ``dt`` [s], ``J_n > 0``, a delay of
    0 or 1 samples, ``observer_ff`` 0 or 1, a valid load feed-forward."""
    validate_load(gains.ff_load, "ff_load")
    for f in gains._fields:
        if f != "ff_load":
            _finite(f, getattr(gains, f))
    c = _conc(gains.cutoff)
    nyq = 0.5 / dt
    if c is not None and not np.all((c > 0) & (c < nyq)):
        raise ParameterError(
            message(
                "cutoff",
                f"a Q-filter cut-off in (0, {nyq:g}) Hz (below the Nyquist rate of dt = {dt:g} s)",
                c.tolist(),
                f"lower it below {nyq:g} Hz, typically to 5..100 Hz",
            )
        )
    jn = _conc(gains.inertia)
    if jn is not None and not np.all(jn > 0):
        raise ParameterError(
            message(
                "inertia",
                "a positive nominal inertia J_n in kg m^2",
                jn.tolist(),
                "pass the joint's (identified) inertia",
            )
        )
    d = _conc(gains.delay)
    if d is not None and not np.all((d == 0) | (d == 1)):
        raise ParameterError(
            message("delay", "0 or 1 samples", d.tolist(), "pass the joint's computation delay")
        )
    o = _conc(gains.observer_ff)
    if o is not None and not np.all((o == 0) | (o == 1)):
        raise ParameterError(
            message(
                "observer_ff",
                "0 (the observer's f_v on the measured qd) or 1 (on qd_ref)",
                o.tolist(),
                "pass 0 or 1 ('measured' or 'reference' in JSON)",
            )
        )


def validate_proposed(gains, *, dt: float = 1e-3) -> None:
    """A valid fuzzy model, ``l``/``kappa``/``kappa_prime`` one per node and finite,
    ``lambda > 0``, finite scalars (``dt`` [s] unused)."""

    validate_fuzzy(gains.fuzzy, "fuzzy")
    validate_load(gains.ff_load, "ff_load")
    nodes = _conc(gains.fuzzy.nodes)
    for f in ("l", "kappa", "kappa_prime"):
        a = _conc(getattr(gains, f))
        if a is None or nodes is None:
            continue
        if a.shape != nodes.shape:
            raise ShapeError(
                message(
                    f,
                    f"shape {nodes.shape} (one value per node)",
                    f"shape {a.shape}",
                    f"give {nodes.size} values, one per node of {nodes.tolist()}",
                )
            )
        _finite(f, a)
    lam = _conc(gains.lam)
    if lam is not None and not np.all(lam > 0):
        raise ParameterError(
            message(
                "lam",
                "lambda > 0 (eq. 11)",
                lam.tolist(),
                "pass a positive lambda, e.g. 0.5 (Table II)",
            )
        )
    for f in ("k_p", "k_d", "k_z", "ff_inertia"):
        _finite(f, getattr(gains, f))
