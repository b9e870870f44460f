"""``validate_gains``: one-line errors for bad controller gains of every controller type."""

from __future__ import annotations

import numpy as np

from fricjax.controllers.dob_control import DOBGains
from fricjax.controllers.fuzzy_observer import ProposedGains
from fricjax.controllers.pd_control import PDGains
from fricjax.errors import FricjaxTypeError, ParameterError, ShapeError, message

__all__ = ["validate_gains"]


def validate_gains(gains, *, dt: float = 1e-3) -> None:
    """Raise a one-line :mod:`fricjax.errors` exception for gains no controller can run.

    Checks concrete values only (call it before tracing): ``l``/``kappa``/``kappa_prime`` of the
    node count, ``lambda > 0``, finite gains, a DOB cut-off in ``(0, 1/(2 dt))`` and a positive
    nominal inertia. ``dt``: the control period [s].
    """

    def conc(x):
        try:
            return np.asarray(x, dtype=float)
        except Exception:  # traced
            return None

    def finite(name, x, fix):
        a = conc(x)
        if a is not None and not np.all(np.isfinite(a)):
            raise ParameterError(message(name, "finite values", a.tolist(), fix))

    if isinstance(gains, PDGains):
        for f in PDGains._fields:
            finite(f, getattr(gains, f), "pass finite gains")
        return
    if isinstance(gains, DOBGains):
        for f in DOBGains._fields:
            finite(f, getattr(gains, f), "pass finite gains")
        c = conc(gains.cutoff)
        nyq = 0.5 / dt
        if c is not None and not np.all((c > 0) & (c < nyq)):
            raise ParameterError(
                message(
                    "cutoff",
                    f"a Q-filter cut-off in (0, {nyq:g}) Hz "
                    f"(below the Nyquist rate of dt = {dt:g} s)",
                    c.tolist(),
                    f"lower it below {nyq:g} Hz, typically to 5..100 Hz",
                )
            )
        jn = conc(gains.inertia)
        if jn is not None and not np.all(jn > 0):
            raise ParameterError(
                message(
                    "inertia",
                    "a positive nominal inertia J_n in kg m^2",
                    jn.tolist(),
                    "pass the joint's (identified) inertia",
                )
            )
        d = conc(gains.delay)
        if d is not None and not np.all((d == 0) | (d == 1)):
            raise ParameterError(
                message("delay", "0 or 1 samples", d.tolist(), "pass the joint's computation delay")
            )
        return
    if isinstance(gains, ProposedGains):
        from fricjax.fuzzy import validate_fuzzy

        validate_fuzzy(gains.fuzzy, "fuzzy")
        nodes = conc(gains.fuzzy.nodes)
        for f in ("l", "kappa", "kappa_prime"):
            a = conc(getattr(gains, f))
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
            finite(f, a, "pass finite gains")
        lam = conc(gains.lam)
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
            finite(f, getattr(gains, f), "pass finite gains")
        return
    from fricjax.controllers.feedforward import FuzzyFFGains, validate_fuzzy_ff

    if isinstance(gains, FuzzyFFGains):
        validate_fuzzy_ff(gains, dt=dt)
        return
    raise FricjaxTypeError(
        message(
            "gains",
            "PDGains, DOBGains, ProposedGains or FuzzyFFGains",
            type(gains).__name__,
            "build gains with fricjax.controllers",
        )
    )
