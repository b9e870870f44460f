"""The nearest request the sampled synthesis answers, when a request has no answer.

:func:`nearest_feasible` (printed by ``fricjax synthesize`` and written as ``nearest_feasible``
in controller.json, docs/lmi.md): the smallest chatter bound a gain stable at every vertex of
the box commands, the largest box width certified at the requested bound, and the nodes left
out with their reasons; searched from the outer candidate (``k_z``, the DOB cut-off) that
:func:`fricjax.design.lmi_sampled.synthesize_best` would rank first.
"""

from __future__ import annotations

import math

from fricjax.design.common_lyapunov import largest_width
from fricjax.design.lmi_sampled import chatter_or_inf, outer_grid, synthesize_search
from fricjax.design.sampled_model import box_sides, default_box


def _quietest_candidate(kind, gains, joint, box, dt, nodes=None):
    """``(candidate, loose, quiet)``: the outer candidate of ``gains`` (:func:`outer_grid`) with
    the least predicted chatter among those that leave out the fewest nodes no gain stabilizes
    alone and have a certified gain at all, as :func:`synthesize_best` ranks them, with its two
    searches: ``loose`` at no chatter bound, ``quiet`` at a bound of 0 (it fails, reporting
    the least predicted chatter; None when ``loose`` has no answer)."""
    best = None
    for g in outer_grid(kind, gains):
        loose = synthesize_search(kind, g, joint, box, dt=dt, nodes=nodes, chatter_bound=math.inf)
        quiet = None
        if loose.status == "optimal":
            quiet = synthesize_search(kind, g, joint, box, dt=dt, nodes=nodes, chatter_bound=1e-300)
        key = (
            (len(loose.info.get("unstabilizable_alone", ())), chatter_or_inf(quiet))
            if quiet is not None
            else (math.inf, math.inf)
        )
        if best is None or key < best[0]:
            best = (key, g, loose, quiet)
    return best[1:]


def nearest_feasible(
    kind,
    gains,
    joint,
    box,
    *,
    dt=1e-3,
    chatter_bound=None,
    steps=4,
    binding="",
    width=None,
    box_of=None,
    nodes=None,
) -> dict:
    """The nearest request :func:`synthesize_search` answers when ``(box, chatter_bound)`` has
    no answer: ``{"chatter_bound", "box_width", "left_out"}``.

    * ``chatter_bound`` [N m]: the least predicted chatter of a gain stable at every vertex of
      ``box``;
    * ``box_width`` [-]: the largest stated half-width ``w`` in ``[0, width)`` (bisection to
      ``width / 2**steps``) whose box ``box_of(w)`` is certified at ``chatter_bound``.
      ``width`` is the request's (default the largest of ``box``), ``box_of`` the box that
      ``--box-width w`` gives on this joint (default :func:`default_box`; ``w = 0``: the nominal
      models alone). None where none was found, or when ``binding`` is not the box corners (the
      chatter bound and the nominal nodes' stability bind on the nominal models, which no
      narrower box changes);
    * ``left_out``: ``{node: why}``.

    ``nodes`` the operating nodes [rad/s] (default the gains' fuzzy nodes, else the paper's).

    The outer candidate (``k_z``, the DOB cut-off: :func:`outer_grid`) is the one whose least
    predicted chatter is lowest among those leaving out the fewest nodes, as
    :func:`synthesize_best` ranks them. Each figure costs a synthesis or a few; called on a
    failure only."""

    out = {"chatter_bound": None, "box_width": None, "left_out": {}}
    gains, loose, quiet = _quietest_candidate(kind, gains, joint, box, dt, nodes)

    def certified(bx, bound):
        r = synthesize_search(kind, gains, joint, bx, dt=dt, nodes=nodes, chatter_bound=bound)
        return r.status == "optimal"

    out["left_out"] = loose.info.get("left_out", {})
    if quiet is not None:
        # the least chatter of a gain stable at every vertex: raise the bound from the least
        # predicted on the nominal nodes until a synthesis is certified
        b = chatter_or_inf(quiet)
        b = b if math.isfinite(b) else None
        for _ in range(steps if b else 0):
            if certified(box, b):
                out["chatter_bound"] = float(b)
                break
            b *= 1.25
        if out["chatter_bound"] is None:
            out["chatter_bound"] = float(loose.predicted_chatter)
    if width is None:
        width = max((max(box_sides(w)) for w in (box or {}).values()), default=0.0)
    if width <= 0 or (binding and "box corners" not in binding):
        return out
    box_of = box_of or (lambda w: default_box(w, joint=joint) if w > 0 else {})

    # the full width is the request that failed: not solved again
    ok = lambda w: w < width and certified(box_of(w), chatter_bound)  # noqa: E731
    out["box_width"], _ = largest_width(ok, width, tol=width / 2**steps)
    return out
