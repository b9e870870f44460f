"""The params file of one identification: the dict ``fricjax identify`` writes
(``"format": "fricjax.params/1"``, docs/formats.md), its uncertainty block and its quality
figures, from the steps of :func:`fricjax.identify.pipeline.identify`."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from fricjax.fuzzy import Triangular, fuzzy_steady_state
from fricjax.params import FORMAT

from .dynamic import DynamicFit, profile_halfwidth
from .log import Log
from .prepare import Prepared, StribeckData
from .static import StaticFit, _stribeck_np


def _quality(y, yhat):
    r = y - yhat
    return {
        "rmse": float(np.sqrt(np.mean(r**2))),
        "r2": float(1 - np.sum(r**2) / max(np.sum((y - np.mean(y)) ** 2), 1e-300)),
        "samples": int(len(y)),
    }


def uncertainty_box(sigma0, sigma0_curve, n_eff_sigma0, d0, d0_halfwidth):
    """The mismatch box ``(dsigma0, dd0)`` for the LMI: 95% confidence half-widths.

    ``dsigma0`` [N m/rad]: profile-likelihood interval of ``sigma0`` from its error curve on
    the reversals (:func:`profile_halfwidth`, with ``n_eff_sigma0`` independent samples), the
    larger side; ``dd0`` [N m s/rad]: the Gauss-Newton half-width of ``d0`` from the dynamic
    fit (``d0_halfwidth``). Both absolute (not divided by ``J``), as
    :func:`fricjax.design.loop_model.loop_vertices` and ``fricjax synthesize`` take them, and
    bounded
    by the estimate itself (``sigma0 - dsigma0 >= 0``, ``d0 - dd0 >= 0``: the box keeps the
    model physical); a curve that stays flat to the grid's end (``sigma0`` not identifiable)
    gives the bound. Returns a dict with ``dsigma0``, ``dd0`` (``dsigma0`` absent when
    ``sigma0`` was given, not fitted), the interval, the flags and the method.
    """
    out = {}
    if sigma0_curve:
        lo, hi, bounded = profile_halfwidth(sigma0_curve, n_eff_sigma0)
        ds = max(sigma0 - lo, hi - sigma0)
        out["dsigma0"] = float(min(ds, sigma0)) if bounded else float(sigma0)
        out["sigma0_interval"] = [float(lo), float(hi)]
        out["sigma0_identifiable"] = bool(bounded)
        out["n_eff_reversals"] = float(n_eff_sigma0)
    dd = float(d0_halfwidth)
    out["dd0"] = float(min(dd, d0)) if np.isfinite(dd) else float(d0)
    out["d0_halfwidth"] = dd if np.isfinite(dd) else None
    out["method"] = (
        "95% confidence half-widths, absolute (not divided by J): sigma0 by profile "
        "likelihood on the reversals, d0 by Gauss-Newton on the dynamic fit, both with the "
        "effective sample count of the correlated residual; each bounded by its estimate"
    )
    return out


def fuzzy_steady_np(p, v):
    """Steady state of eq. 9 (:func:`fricjax.fuzzy.fuzzy_steady_state`) in numpy for
    triangular memberships: ``alpha(v)`` is the linear interpolation of ``alpha_i`` over the
    sorted nodes, flat outside; ``F_ss = -sigma0 v / alpha(v) + d0 v``, 0 where ``alpha = 0``.
    ``v`` ``(m,)`` [rad/s]; returns ``(m,)`` [N m]."""

    if not isinstance(p.membership, Triangular):
        return np.asarray(fuzzy_steady_state(p, v))
    v = np.asarray(v, float)
    a = np.interp(v, np.asarray(p.nodes, float), np.asarray(p.alpha, float))
    nz = a < 0
    return np.where(nz, -float(p.sigma0) * v / np.where(nz, a, -1.0), 0.0) + float(p.d0) * v


class Assembly(NamedTuple):
    """What :func:`assemble` writes into the params dict: the log and its prepared signals,
    segments, reversals, the static fit, the Stribeck data, ``sigma0`` (and its RMS on the
    reversals), the fuzzy fit, measured and modelled friction ``(n,)``, the node range
    ``(v_lo, v_hi)``, the reversal windows, the dynamic fit's method, the uncertainty box and
    the load torque ``(n,)``."""

    log: Log
    prep: Prepared
    segs: list
    revs: list
    static: StaticFit
    sdata: StribeckData
    s0: float
    s0_rmse: float
    dyn: DynamicFit
    f_meas: np.ndarray
    f_model: np.ndarray
    v_lo: float
    v_hi: float
    windows: list
    method: str
    unc: dict
    tau_load: np.ndarray


def assemble(a: Assembly) -> dict:
    """The params dict (``"format": "fricjax.params/1"``) of one identification."""
    log, prep, segs, revs, static, sdata = a.log, a.prep, a.segs, a.revs, a.static, a.sdata
    s0, s0_rmse, dyn, f_meas, f_model = a.s0, a.s0_rmse, a.dyn, a.f_meas, a.f_model
    v_lo, v_hi, method, unc, tau_load = a.v_lo, a.v_hi, a.method, a.unc, a.tau_load
    u = log.info["units"]
    J, b, st = static.inertia, static.bias, static.stribeck
    p = dyn.fuzzy
    vv = np.geomspace(v_lo, v_hi, 100)
    vel = np.concatenate([-vv[::-1], [0.0], vv])
    ss = fuzzy_steady_np(p, vel)

    tau_pred = J * prep.qdd + f_model + b
    seg_q = []
    for s, vk, fk, sp in zip(segs, sdata.velocity, sdata.friction, sdata.spread):
        fm = float(np.mean(f_model[s.start : s.stop]))
        seg_q.append(
            {
                "t0": float(prep.t[s.start]),
                "t1": float(prep.t[s.stop - 1]),
                "velocity": vk,
                "friction": fk,
                "spread": sp,
                "static_map": float(_stribeck_np(st, vk)),
                "fuzzy_model": fm,
                "error": fm - fk,
            }
        )
    nodes = np.asarray(p.nodes)
    return {
        "format": FORMAT,
        "kind": log.kind,
        "units": {
            "position": u["q"],
            "velocity": u["qd"],
            "effort": u["tau"],
            "inertia": u["inertia"],
            "sigma0": u["sigma0"],
            "viscous": u["viscous"],
            "alpha": "1/s",
            "time": "s",
        },
        "inertia": J,
        "bias": b,
        "stribeck": {k: float(v) for k, v in st._asdict().items()},
        "sigma0": float(s0),
        "fuzzy": {
            "nodes": nodes.tolist(),
            "alpha": np.asarray(p.alpha).tolist(),
            "levels": [None if not np.isfinite(x) else float(x) for x in dyn.levels],
            "sigma0": float(p.sigma0),
            "d0": float(p.d0),
            "membership": "triangular",
        },
        "uncertainty": unc,
        "steady_state": {"velocity": vel.tolist(), "friction": ss.tolist()},
        "quality": {
            "effort_static": {
                "rmse": static.rmse,
                "r2": static.r2,
                "rows": int(len(static.rows.v)),
            },
            "effort_dynamic": _quality(prep.tau + tau_load, tau_pred + tau_load),
            "friction_dynamic": _quality(f_meas, f_model),
            "sigma0_rmse_on_reversals": s0_rmse,
            "dynamic_loss_start": dyn.loss_start,
            "dynamic_loss": dyn.loss,
            "segments": seg_q,
        },
        "fit": {
            "method": method,
            "iterations": {"static": static.iterations, "dynamic": dyn.iterations},
            "cutoff_hz": prep.cutoff,
            "velocity_source": prep.velocity_source,
            "segments": len(segs),
            "reversals": len(revs),
        },
        "source": {
            k: log.info[k]
            for k in (
                "file",
                "rows_read",
                "rows_used",
                "dropped_rows",
                "dropped",
                "samples",
                "grid_points",
                "segments",
                "dt",
                "rate_hz",
                "duration",
                "resampled",
                "declared_units",
                "notes",
            )
        },
    }
