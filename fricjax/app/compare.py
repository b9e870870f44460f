"""The fair comparison: every controller tuned by one procedure, one budget, one chatter bound.

Procedure (:func:`fricjax.tune.nelder_mead.nelder_mead`, the same for PD, DOB and the proposed
controller):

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

from fricjax.metrics import default_chatter_bound
from fricjax.tune.nelder_mead import fair_starts, nelder_mead

#: Where the demo's cached tuned gains live (shipped as package data).
#: The shipped preset (package data, read through importlib.resources).
TUNED_GAINS_PATH = (
    __import__("importlib.resources").resources.files("fricjax") / "data" / "tuned_gains.json"
)


def fair_comparison(
    joint,
    reference,
    *,
    budget: int = 120,
    chatter_bound: float | None = None,
    key=None,
    progress=None,
) -> dict:
    """Tune PD, DOB and the proposed controller alike (:func:`nelder_mead`, :func:`fair_starts`).

    Returns ``{"gains": {name: gains}, "score": {name: Score}, "settings": {...}}``.
    """
    from fricjax.controllers.serialize import controller_for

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
        res = nelder_mead(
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
    """Write :func:`fair_comparison`'s gains and settings (:func:`fricjax.formats.write`, kind
    ``tuned_gains``)."""
    from fricjax import formats
    from fricjax.controllers.serialize import gains_to_dict

    formats.write(
        "tuned_gains",
        path,
        {
            "about": "gains tuned by fricjax.app.compare.fair_comparison on paper_joint() "
            "and paper_reference(); regenerate with `fricjax demo --retune`",
            "settings": result["settings"],
            "gains": {k: gains_to_dict(g) for k, g in result["gains"].items()},
            "score": {k: s._asdict() for k, s in result["score"].items()},
        },
    )


def load_tuned(path=None) -> dict:
    """``({name: gains}, settings)`` from a :func:`save_tuned` file (default: the shipped
    preset), read through :func:`fricjax.formats.read` (kind ``tuned_gains``)."""
    from fricjax import formats
    from fricjax.controllers.serialize import gains_from_dict

    d = formats.read("tuned_gains", TUNED_GAINS_PATH if path is None else path)
    return {k: gains_from_dict(g) for k, g in d["gains"].items()}, d.get("settings", {})
