"""The choice among :func:`fricjax.identify.inertia.fit_inertia`'s candidates (issues 17, 27).

Each candidate (a cutoff [Hz] x friction model x load order) is a dict with ``cutoff``,
``model``, ``load_order``, ``validation_rmse`` (the held-out criterion [N m]) and ``inertia``
(its full-data ``J``). The load order is the simplest the data support (:func:`choose_order`);
the cutoffs where ``J`` leaves its plateau are not chosen (:func:`off_plateau`), or mark a
compliance (:func:`find_compliance`); among the candidates the criterion cannot tell apart, the one
that determines ``J`` best (:func:`prefer_identified`).
"""

from __future__ import annotations

import numpy as np


def choose_order(cands, orders):
    """The chosen candidate: the simplest load the data supports (the lowest order whose best
    held-out criterion is within 1% of the best of all), then its lowest criterion. Returns
    ``(order, candidate, {order: best criterion})``."""
    overall = min(d["validation_rmse"] for d in cands)
    scores = {}
    for o in orders:
        sc = [d["validation_rmse"] for d in cands if d["load_order"] == o]
        scores[o] = min(sc, default=np.inf)
    order = next(o for o in sorted(orders) if scores[o] <= 1.01 * overall)
    best = min((d for d in cands if d["load_order"] == order), key=lambda d: d["validation_rmse"])
    return order, best, scores


def order_name(order: int) -> str:
    """The ``--load`` name of a load ``order``: ``"none"``, ``"gravity"`` or ``"fourier:N"``."""
    return "none" if order == 0 else "gravity" if order == 1 else f"fourier:{order}"


def paired_noise(res, res_best, effective_samples, trim: float = 0.01) -> float:
    """The criterion's own noise between two candidates: the standard error of their held-out
    RMS difference relative to the best's RMS, ``se(mean(r^2 - r_b^2)) / (2 mean(r_b^2))``
    over the held-out rows both keep (each one's largest ``trim`` residuals dropped, as the
    criterion does), with the effective sample count of the correlated differences. ``inf``
    where the rows differ or the residuals overflow."""
    r, rb = np.asarray(res, float), np.asarray(res_best, float)
    if len(r) != len(rb) or len(r) < 10:
        return float("inf")
    with np.errstate(over="ignore", invalid="ignore"):
        keep = (np.abs(r) <= np.quantile(np.abs(r), 1 - trim)) & (
            np.abs(rb) <= np.quantile(np.abs(rb), 1 - trim)
        )
        d = r[keep] ** 2 - rb[keep] ** 2
        if not np.all(np.isfinite(d)):
            return float("inf")
        se = float(np.std(d)) / np.sqrt(max(effective_samples(d), 1.0))
        out = se / (2.0 * float(np.mean(rb[keep] ** 2)) + 1e-300)
    return out if np.isfinite(out) else float("inf")


def prefer_identified(
    cands, order, best, tie_rel, ident, noise, excluded, hw_max=None, tie_max: float = 0.05
) -> int:
    """Index of the chosen candidate among the ties of ``best``: load ``order``, cutoff not in
    ``excluded``, criterion above ``best``'s by at most ``tie_rel`` or twice the criterion's own
    noise (``noise(i)``: :func:`paired_noise`), never more than ``tie_max``. Each tie's relative
    95% half-width of ``J`` (``ident(i)["relative"]``) is stored as
    ``inertia_relative_halfwidth``; chosen: the tie with the smallest half-width (equal: the
    lower criterion), or with ``hw_max`` (a compliant joint) the lowest-cutoff tie whose
    half-width is at most ``hw_max``, if any.

    Why: the criterion ranks how well a candidate predicts held-out torque, mostly friction
    and bias; a difference within its own noise says nothing (on issue 27's unseen compliant
    log the 2 Hz and 7.5 Hz candidates differed by 0.5% with J 15% apart, and the paired
    noise of such differences was 1 to 4%). The half-width says how well the rows determine
    ``J``: a low cutoff keeps fewer rows (``5 c`` a second) and less of the acceleration (66%
    at 2 Hz against 3% at 7.5 Hz there). On a rigid joint ``J`` has no bias that grows with
    the cutoff, so the best-determined ``J`` is the best one. On a compliant joint it has:
    the inertia seen at the motor is ``J_m + J_l / (1 - (w / w_a)^2)`` (``w_a`` the
    antiresonance), above the total by about ``J_l (w / w_a)^2`` at the frequencies ``w`` the
    filter passes, so the lowest cutoff that still determines ``J`` to within the plateau
    tolerance is preferred to the best-determined one (at the cap, biased the most)."""
    base = best["validation_rmse"]
    ties = []
    for i, d in enumerate(cands):
        if d["load_order"] != order or d["cutoff"] in excluded:
            continue
        rel = d["validation_rmse"] / base - 1 if base > 0 else np.inf
        if d is best or rel <= tie_rel or (rel <= tie_max and rel <= 2.0 * noise(i)):
            ties.append(i)
    if not ties:  # a NaN criterion
        return next(i for i, d in enumerate(cands) if d is best)
    for i in ties:
        rel = ident(i)["relative"]
        cands[i]["inertia_relative_halfwidth"] = float(rel) if np.isfinite(rel) else np.inf
    hw = {i: cands[i]["inertia_relative_halfwidth"] for i in ties}
    fine = [i for i in ties if hw_max is not None and hw[i] <= hw_max]
    if fine:
        return min(fine, key=lambda i: (cands[i]["cutoff"], hw[i]))
    return min(ties, key=lambda i: (hw[i], cands[i]["validation_rmse"]))


def plateau(cands, best):
    """``(c, J, p, ref)``: ``J`` of ``best``'s friction model and load over the cutoffs ``c``
    (ascending), the index ``p`` of the adjacent pair where it changes least and their mean
    ``ref``; None with fewer than 3 cutoffs or a ``J <= 0``."""
    ser = sorted(
        (d["cutoff"], d["inertia"])
        for d in cands
        if d["model"] == best["model"] and d["load_order"] == best["load_order"]
    )
    if len(ser) < 3:
        return None
    c = np.array([x[0] for x in ser])
    J = np.array([x[1] for x in ser])
    if np.any(J <= 0):
        return None
    p = int(np.argmin(np.abs(J[1:] / J[:-1] - 1)))
    return c, J, p, 0.5 * (J[p] + J[p + 1])


def off_plateau(cands, best, tol) -> set:
    """The cutoffs off ``best``'s plateau: below it, from the first (going down) where ``J``
    leaves it by more than ``tol`` (the filter attenuates the motion), and above it, from the
    first where it does (a compliance; see :func:`fit_inertia`)."""
    pl = plateau(cands, best)
    if pl is None:
        return set()
    c, J, p, ref = pl
    off = np.abs(J / ref - 1) > tol
    lo = next((k for k in range(p - 1, -1, -1) if off[k]), -1)
    hi = next((k for k in range(p + 2, len(J)) if off[k]), len(J))
    return {float(x) for x in c[: lo + 1]} | {float(x) for x in c[hi:]}


def find_compliance(cands, best, tol):
    """The J-versus-cutoff drift of the chosen model and load (see :func:`fit_inertia`): a dict
    (``plateau_hz``, ``plateau_inertia``, ``drift_hz``, ``drift_inertia``, ``cap_hz``,
    ``resonance_above_hz`` (the lower bound the drift gives), ``series`` (``[cutoff, J]``),
    ``method``) where ``J`` leaves its plateau by more than ``tol`` above it, else None."""
    pl = plateau(cands, best)
    if pl is None:
        return None
    c, J, p, ref = pl
    for k in range(p + 2, len(J)):
        if abs(J[k] / ref - 1) > tol:
            return {
                "plateau_hz": [float(c[p]), float(c[p + 1])],
                "plateau_inertia": float(ref),
                "drift_hz": float(c[k]),
                "drift_inertia": float(J[k]),
                "cap_hz": float(c[k - 1]),
                "resonance_above_hz": float(c[k - 1]),
                "series": [[float(a), float(b)] for a, b in zip(c, J)],
                "method": f"J of the chosen model over the filter cutoffs: it leaves its "
                f"plateau by more than {tol:.0%} at {c[k]:.3g} Hz (a rigid joint's J does not "
                "depend on the cutoff; a compliant one's moves towards its antiresonance), "
                f"so the first resonance lies above about {c[k - 1]:.3g} Hz and the fit is "
                f"redone with the cutoffs capped at {c[k - 1]:.3g} Hz (the held-out "
                "criterion at the cap)",
            }
    return None
