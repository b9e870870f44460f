"""The nearest request the sampled synthesis answers, when a request has no answer.

:func:`nearest_feasible` (printed by ``fricjax synthesize`` and written as ``nearest_feasible``
in controller.json, docs/lmi.md): the smallest chatter bound a gain stable at every vertex of
the box commands, the largest box width certified at the requested bound, and the nodes left
out with their reasons; searched from the outer candidate (``k_z``, the DOB cut-off) that
:func:`fricjax.design.lmi_sampled.synthesize_best` would rank first.
"""

from __future__ import annotations

import math

from fricjax.design.lmi_sampled import chatter_or_inf, outer_grid, synthesize_search
from fricjax.design.sampled_model import default_box


def _quietest_candidate(kind, gains, joint, box, dt):
    """``(candidate, loose, quiet)``: the outer candidate of ``gains`` (:func:`outer_grid`) with
    the least predicted chatter among those that leave out the fewest nodes no gain stabilizes
    alone and have a certified gain at all, as :func:`synthesize_best` ranks them, with its two
    searches: ``loose`` at no chatter bound, ``quiet`` at a bound of 0 (it fails, reporting
    the least predicted chatter; None when ``loose`` has no answer)."""
    best = None
    for g in outer_grid(kind, gains):
        loose = synthesize_search(kind, g, joint, box, dt=dt, chatter_bound=math.inf)
        quiet = None
        if loose.status == "optimal":
            quiet = synthesize_search(kind, g, joint, box, dt=dt, chatter_bound=1e-300)
        key = (
            (len(loose.info.get("unstabilizable_alone", ())), chatter_or_inf(quiet))
            if quiet is not None
            else (math.inf, math.inf)
        )
        if best is None or key < best[0]:
            best = (key, g, loose, quiet)
    return best[1:]


def nearest_feasible(
    kind, gains, joint, box, *, dt=1e-3, chatter_bound=None, steps=4, binding=""
) -> dict:
    """The nearest request :func:`synthesize_search` answers when ``(box, chatter_bound)`` has
    no answer: ``{"chatter_bound": the least predicted chatter of a gain stable at every vertex
    of ``box`` [N m], ``"box_width": the largest relative half-width (bisection, ``steps``
    halvings) certified at ``chatter_bound``, ``"left_out": {node: why}``}`` (None where
    none was found; no box width when ``binding`` is not the box corners: the chatter bound and
    the nominal nodes' stability bind on the nominal models, which no narrower box changes).
    The outer candidate (``k_z``, the DOB cut-off: :func:`outer_grid`) is the one whose least
    predicted chatter is lowest among those leaving out the fewest nodes, as
    :func:`synthesize_best` ranks them. Each figure costs a synthesis or a few; called on a
    failure only."""

    out = {"chatter_bound": None, "box_width": None, "left_out": {}}
    gains, loose, quiet = _quietest_candidate(kind, gains, joint, box, dt)
    out["left_out"] = loose.info.get("left_out", {})
    if quiet is not None:
        # the least chatter of a gain stable at every vertex: raise the bound from the least
        # predicted on the nominal nodes until a synthesis is certified
        b = chatter_or_inf(quiet)
        b = b if math.isfinite(b) else None
        for _ in range(steps if b else 0):
            if synthesize_search(kind, gains, joint, box, dt=dt, chatter_bound=b).status == (
                "optimal"
            ):
                out["chatter_bound"] = float(b)
                break
            b *= 1.25
        if out["chatter_bound"] is None:
            out["chatter_bound"] = float(loose.predicted_chatter)
    width = max((float(w) for w in (box or {}).values()), default=0.0)
    if binding and "box corners" not in binding:  # the nominal models bind: no box helps
        return out
    lo_w, hi_w = 0.0, width
    ok = None
    for _ in range(steps if width > 0 else 0):
        mid = 0.5 * (lo_w + hi_w) if ok is not None or lo_w > 0 else 0.5 * width
        r = synthesize_search(
            kind,
            gains,
            joint,
            default_box(mid, joint=joint) if mid > 0 else {},
            dt=dt,
            chatter_bound=chatter_bound,
        )
        if r.status == "optimal":
            lo_w, ok = mid, mid
        else:
            hi_w = mid
    if ok is None and width > 0:
        r0 = synthesize_search(kind, gains, joint, {}, dt=dt, chatter_bound=chatter_bound)
        ok = 0.0 if r0.status == "optimal" else None
    out["box_width"] = ok
    return out
