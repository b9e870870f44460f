"""Sweep statistics: quantiles, P(beats), Spearman influence of each parameter, ``summarize``."""

from __future__ import annotations

import math

import numpy as np

from fricjax.metrics import default_chatter_bound
from fricjax.plant import paper_joint
from fricjax.sweep.runner import DIVERGED, SATURATED, SweepResult

# --------------------------------------------------------------------------------------------
# Summary, files and plots
# --------------------------------------------------------------------------------------------


def _rankdata(x):
    from scipy.stats import rankdata

    return rankdata(x)


def spearman(x, y) -> float:
    """Spearman rank correlation of two 1-D arrays ``x``, ``y`` of shape ``(n,)`` (``nan`` if
    either is constant)."""
    rx, ry = _rankdata(np.asarray(x)), _rankdata(np.asarray(y))
    if np.std(rx) == 0 or np.std(ry) == 0:
        return math.nan
    return float(np.corrcoef(rx, ry)[0, 1])


def _quantile(x, q):
    x = np.asarray(x, dtype=float)
    return (
        float(np.quantile(x, q))
        if np.all(np.isfinite(x)) or np.mean(np.isinf(x)) < 1 - q
        else math.inf
    )


def p_beats(result: SweepResult, a: str, b: str) -> tuple[float, tuple[float, float]]:
    """Fraction of samples on which controller ``a`` has a lower RMS than ``b`` (a diverged run
    has infinite RMS, two diverged runs are no win), and its 95 % Wilson interval."""
    i, j = result.controllers.index(a), result.controllers.index(b)
    ra, rb = result.metrics.rms[:, i], result.metrics.rms[:, j]
    wins = int(np.sum(ra < rb))
    n = len(ra)
    p = wins / n
    z = 1.959963984540054
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return p, (max(0.0, centre - half), min(1.0, centre + half))


def summarize(result: SweepResult, *, chatter_bound: float | None = None, joint=None) -> dict:
    """The ``summary.json`` content: per controller the quantiles of RMS (and of max error, peak
    torque, chatter), the fractions diverged / saturated / over the chatter bound
    (``chatter_over_bound``), the rank correlation of RMS with each parameter;
    ``p_proposed_beats_dob`` (None unless both are in the set) and ``p_beats_dob``
    ``{name: P}`` (with ``p_beats_dob_ci95``, the Wilson intervals) for every controller against
    the one named ``"dob"``. ``chatter_bound`` [N m] defaults to
    :func:`fricjax.metrics.default_chatter_bound` of ``joint`` (default ``paper_joint()``)."""

    if chatter_bound is None:
        chatter_bound = default_chatter_bound(paper_joint() if joint is None else joint)
    chatter_bound = float(chatter_bound)
    m = result.metrics
    ctrls = {}
    for k, name in enumerate(result.controllers):
        rms = m.rms[:, k]
        entry = {
            "rms_median": _quantile(rms, 0.5),
            "rms_p05": _quantile(rms, 0.05),
            "rms_p95": _quantile(rms, 0.95),
            "rms_mean": float(np.mean(rms)) if np.all(np.isfinite(rms)) else math.inf,
            "max_error_median": _quantile(m.max_error[:, k], 0.5),
            "max_error_p95": _quantile(m.max_error[:, k], 0.95),
            "peak_torque_median": _quantile(m.peak_torque[:, k], 0.5),
            "peak_torque_p95": _quantile(m.peak_torque[:, k], 0.95),
            "chatter_median": _quantile(m.chatter[:, k], 0.5),
            "chatter_p95": _quantile(m.chatter[:, k], 0.95),
            "chatter_over_bound": float(np.mean(~(m.chatter[:, k] <= chatter_bound))),
            "diverged_fraction": float(np.mean(m.status[:, k] == DIVERGED)),
            "saturated_fraction": float(np.mean(m.status[:, k] == SATURATED)),
        }
        ok = np.isfinite(rms)
        entry["rank_correlation"] = {
            n: (spearman(result.params[ok, p], rms[ok]) if ok.sum() > 2 else math.nan)
            for p, n in enumerate(result.names)
        }
        ctrls[name] = entry
    out = {
        "controllers": ctrls,
        "p_proposed_beats_dob": None,
        "p_proposed_beats_dob_ci95": None,
        "n_samples": int(len(result.params)),
        "seed": result.seed,
        "spec": result.spec,
    }
    out["chatter_bound"] = chatter_bound
    if "proposed" in result.controllers and "dob" in result.controllers:
        p, ci = p_beats(result, "proposed", "dob")
        out["p_proposed_beats_dob"], out["p_proposed_beats_dob_ci95"] = p, list(ci)
    out["p_beats_dob"], out["p_beats_dob_ci95"] = {}, {}
    if "dob" in result.controllers:
        for a in result.controllers:
            if a != "dob":
                p, ci = p_beats(result, a, "dob")
                out["p_beats_dob"][a], out["p_beats_dob_ci95"][a] = p, list(ci)
    wins = {}
    for a in result.controllers:
        for b in result.controllers:
            if a != b:
                wins[f"{a}<{b}"] = p_beats(result, a, b)[0]
    out["p_lower_rms"] = wins
    return out


def influential(result: SweepResult, controller: str, n: int = 3) -> list[str]:
    """The ``n`` parameters with the largest |Spearman correlation| with ``controller``'s RMS."""
    k = result.controllers.index(controller)
    rms = result.metrics.rms[:, k]
    ok = np.isfinite(rms)
    if ok.sum() < 3:
        return []
    scores = [
        (abs(c) if math.isfinite(c := spearman(result.params[ok, p], rms[ok])) else -1, name)
        for p, name in enumerate(result.names)
    ]
    scores.sort(reverse=True)
    return [name for s, name in scores[:n] if s >= 0]
