"""The fair comparison: every controller tuned by one procedure, one budget, one chatter bound.

Procedure (:func:`tune`, the same for PD, DOB and the proposed controller):

* the tuned parameters are log-scales ``x_f`` of named gain fields relative to a start
  (``field = start_field * exp(x_f)``; an array field such as ``l`` is scaled as a whole, which
  keeps its shape over the nodes);
* Nelder-Mead (scipy) from each start in ``starts`` (the same list of log-offsets for every
  controller, default the start itself and the start with every gain x3), initial simplex
  steps of ``log(2)``, the budget split evenly across the starts;
* cost = RMS tracking error over ``[t0, t_end]``; a run whose torque chatter exceeds the bound
  costs ``rms * (1 + 100 (chatter / bound - 1))``, a diverged run costs 1 rad: the search may
  pass through infeasible points but the result is the best *feasible* run seen;
* everything else is fixed and identical for all controllers: the joint (with its torque limit,
  noise, delay, quantization), the reference, the noise key and the acceleration
  feed-forward inertia.

Chatter (:func:`chatter`) is the RMS of the first difference of the commanded torque over the
scored window [N m per sample]: it grows with the high-frequency gain of the controller
(velocity noise, quantization, resonance).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from fricjax.errors import ParameterError, SpecError, message
from fricjax.simulate import Controller, Trajectory, rms_error, simulate

#: Default chatter bound relative to the joint's torque limit (0.2% of rated torque per
#: sample, about 4x the chatter of PD with Table II gains on the built-in joint).
CHATTER_FRACTION = 0.002


def chatter(traj: Trajectory, t0: float = 0.5):
    """RMS of ``tau_cmd[k] - tau_cmd[k-1]`` over ``t >= t0`` [N m] (leading batch axes kept)."""
    d = jnp.diff(traj.tau_cmd, axis=-1)
    mask = traj.t[..., 1:] >= t0 - 1e-9
    return jnp.sqrt(jnp.sum(jnp.where(mask, d * d, 0.0), axis=-1) / jnp.sum(mask, axis=-1))


class Score(NamedTuple):
    """Figures of one run."""

    rms: float  # RMS tracking error [rad]
    chatter: float  # RMS torque first difference [N m]
    diverged: bool
    saturated: float  # fraction of periods with the command above the torque limit


def score(traj: Trajectory, t0: float = 0.5) -> Score:
    """The :class:`Score` of a trajectory (concrete floats)."""
    return Score(
        float(rms_error(traj, t0)),
        float(chatter(traj, t0)),
        bool(traj.status.diverged),
        float(traj.status.saturated_fraction),
    )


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
    """Outcome of :func:`tune`: the best feasible ``gains``, its :class:`Score`, its
    log-scales ``x`` ``(len(fields),)`` [-] relative to the start, the simulations used and the
    history ``(x, cost, Score)`` of every simulation."""

    gains: Any  # the best feasible gains found
    score: Score  # its score
    x: np.ndarray  # its log-scales relative to the start
    n_sims: int  # simulations used
    history: list  # (x, cost, Score) of every simulation


def tune(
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


def default_chatter_bound(joint) -> float:
    """``CHATTER_FRACTION * torque_limit`` [N m] (1e-3 N m if the joint has no limit)."""
    lim = float(joint.torque_limit)
    return CHATTER_FRACTION * lim if math.isfinite(lim) else 1e-3


#: Where the demo's cached tuned gains live (shipped as package data).
TUNED_GAINS_PATH = __import__("pathlib").Path(__file__).parent / "data" / "tuned_gains.json"


def fair_starts(joint, *, dob_cutoff: float | None = None):
    """The start of each controller and the fields tuned (the same procedure for all three).

    Every start has the acceleration feed-forward of the joint's total inertia, the DOB uses
    the joint's inertia, viscous coefficient and delay as its nominal model, the proposed
    controller Table II's gains on the fuzzy model of the joint's Stribeck curve.
    """
    from fricjax.control import TABLE2_DOB_CUTOFF, TABLE2_PD, table2_dob, table2_proposed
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


def fair_comparison(
    joint,
    reference,
    *,
    budget: int = 120,
    chatter_bound: float | None = None,
    key=None,
    progress=None,
) -> dict:
    """Tune PD, DOB and the proposed controller alike (:func:`tune`, :func:`fair_starts`).

    Returns ``{"gains": {name: gains}, "score": {name: Score}, "settings": {...}}``.
    """
    from fricjax.control import controller_for

    bound = default_chatter_bound(joint) if chatter_bound is None else float(chatter_bound)
    out = {
        "gains": {},
        "score": {},
        "settings": {
            "budget": budget,
            "chatter_bound": bound,
            "method": "Nelder-Mead on log-scales",
            "starts": [0.0, math.log(3.0)],
        },
    }
    for name, (start, fields) in fair_starts(joint).items():
        res = tune(
            joint,
            controller_for(start),
            start,
            fields,
            reference,
            budget=budget,
            chatter_bound=bound,
            key=key,
            progress=progress,
        )
        out["gains"][name] = res.gains
        out["score"][name] = res.score
    return out


def save_tuned(path, result: dict) -> None:
    """Write :func:`fair_comparison`'s gains and settings as JSON (atomically)."""
    from fricjax.control import gains_to_dict
    from fricjax.io import write_json_atomic

    write_json_atomic(
        path,
        {
            "about": "gains tuned by fricjax.compare.fair_comparison on paper_joint() "
            "and paper_reference(); regenerate with `fricjax demo --retune`",
            "settings": result["settings"],
            "gains": {k: gains_to_dict(g) for k, g in result["gains"].items()},
            "score": {k: s._asdict() for k, s in result["score"].items()},
        },
    )


def load_tuned(path=None) -> dict:
    """``{name: gains}`` from a :func:`save_tuned` file (default: the shipped preset)."""
    import json

    from fricjax.control import gains_from_dict
    from fricjax.errors import DataError

    path = TUNED_GAINS_PATH if path is None else path
    try:
        with open(path) as f:
            d = json.load(f)
    except (OSError, ValueError) as err:
        raise DataError(
            message(
                "tuned gains",
                "a readable JSON file",
                str(path),
                f"run `fricjax demo --retune` ({err})",
            )
        ) from err
    return {k: gains_from_dict(g) for k, g in d["gains"].items()}, d.get("settings", {})
