"""Derivative-free tuning (Nelder-Mead) of any controller's gains under the same score, starts and
budget (:func:`nelder_mead`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from fricjax.errors import ParameterError, SpecError, message
from fricjax.metrics import Score, default_chatter_bound, score
from fricjax.simulate import Controller, simulate


def scale_gains(base, fields: Sequence[str], x):
    """``base`` with each named field multiplied by ``exp(x_f)`` (log-scale parameters).

    ``x``: ``(len(fields),)`` log-scales [-]; an array field (e.g. ``l``, ``(n,)``) is scaled
    as a whole.
    """
    upd = {}
    for f, xf in zip(fields, x):
        upd[f] = (
            jnp.asarray(getattr(base, f)) * jnp.exp(xf)
            if np.ndim(getattr(base, f))
            else float(getattr(base, f) * math.exp(float(xf)))
        )
    return base._replace(**upd)


class TuneResult(NamedTuple):
    """Outcome of :func:`nelder_mead`: the best feasible ``gains``, its :class:`Score`, its
    log-scales ``x`` ``(len(fields),)`` [-] relative to the start, the simulations used and the
    history ``(x, cost, Score)`` of every simulation."""

    gains: Any  # the best feasible gains found
    score: Score  # its score
    x: np.ndarray  # its log-scales relative to the start
    n_sims: int  # simulations used
    history: list  # (x, cost, Score) of every simulation


def nelder_mead(
    joint,
    controller: Controller,
    start,
    fields: Sequence[str],
    reference,
    *,
    budget: int = 120,
    chatter_bound: float | None = None,
    starts: Sequence[float] = (0.0, math.log(3.0)),
    key=None,
    t0: float = 0.5,
    progress=None,
) -> TuneResult:
    """Tune the named fields of ``start`` by Nelder-Mead on log-scales (module docstring).

    ``budget`` simulations in all, split evenly over ``starts`` (log-offsets applied to every
    tuned field). ``chatter_bound`` [N m] defaults to ``CHATTER_FRACTION * torque_limit``.
    ``progress`` (a tqdm bar or None) is advanced by one per simulation.
    """
    from scipy.optimize import minimize

    fields = tuple(fields)
    if not fields:
        raise SpecError(
            message(
                "fields",
                "at least one gain field to tune",
                fields,
                "name fields of the gains, e.g. ('kp', 'kd')",
            )
        )
    for f in fields:
        if f not in start._fields:
            raise SpecError(
                message(
                    "fields",
                    f"fields of {type(start).__name__} {start._fields}",
                    f,
                    "name an existing gain field",
                )
            )
    if not (isinstance(budget, int) and budget >= 2 * len(starts)):
        raise ParameterError(
            message(
                "budget",
                f"an integer >= {2 * len(starts)}",
                budget,
                "give a few simulations per start",
            )
        )
    bound = default_chatter_bound(joint) if chatter_bound is None else float(chatter_bound)
    key = jax.random.PRNGKey(0) if key is None else key
    history: list = []
    best = [None]

    def cost(x):
        if len(history) >= budget:  # hard budget: further calls return the worst cost
            return 1.0
        g = scale_gains(start, fields, x)
        s = score(simulate(joint, controller, g, reference, key=key), t0)
        if s.diverged or not math.isfinite(s.rms):
            c = 1.0
        elif s.chatter > bound:
            c = s.rms * (1.0 + 100.0 * (s.chatter / bound - 1.0))
        else:
            c = s.rms
            if best[0] is None or s.rms < best[0][1].rms:
                best[0] = (np.array(x, dtype=float), s)
        history.append((np.array(x, dtype=float), c, s))
        if progress is not None:
            progress.update(1)
        return c

    n = len(fields)
    per_start = budget // len(starts)
    for off in starts:
        x0 = np.full(n, float(off))
        simplex = np.vstack([x0] + [x0 + math.log(2.0) * np.eye(n)[i] for i in range(n)])
        used = len(history)
        minimize(
            cost,
            x0,
            method="Nelder-Mead",
            options={"maxfev": per_start, "initial_simplex": simplex, "xatol": 1e-3, "fatol": 1e-9},
        )
        del used
    if best[0] is None:
        raise ParameterError(
            message(
                "start",
                "a start from which some run meets the chatter "
                f"bound {bound:g} N m without diverging",
                "none found",
                "start from gains that run stably, or relax the bound",
            )
        )
    x, s = best[0]
    return TuneResult(scale_gains(start, fields, x), s, x, len(history), history)


def fair_starts(joint, *, dob_cutoff: float | None = None):
    """The start of each controller and the fields tuned (the same procedure for all three).

    Every start has the acceleration feed-forward of the joint's total inertia, the DOB uses
    the joint's inertia, viscous coefficient and delay as its nominal model, the proposed
    controller Table II's gains on the fuzzy model of the joint's Stribeck curve.
    """
    from fricjax.controllers.presets import (
        TABLE2_DOB_CUTOFF,
        TABLE2_PD,
        table2_dob,
        table2_proposed,
    )
    from fricjax.plant import total_inertia

    J = float(total_inertia(joint))
    cutoff = TABLE2_DOB_CUTOFF if dob_cutoff is None else dob_cutoff
    return {
        "pd": (TABLE2_PD._replace(ff_inertia=J), ("kp", "kd")),
        "dob": (table2_dob(joint, cutoff=cutoff, ff_inertia=J), ("kp", "kd", "cutoff")),
        "proposed": (
            table2_proposed(joint, ff_inertia=J),
            ("k_p", "k_d", "k_z", "l", "kappa_prime"),
        ),
    }
